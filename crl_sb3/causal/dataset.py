"""Transition datasets: collect random-policy records from the env, save, load, validate.

One row per step, the paper's record ``RP_t, E_t, C_t, A_t, RP_t1, E_t1, C_t1, A_t1, Reward``
plus ``episode``, ``step`` and ``forced`` (the GiveChoice rule chose the action). ``A_t1`` is
the action taken at the next step of the same episode and is missing (``<NA>``) on an
episode's last step. E is coded -1 Neg, 0 Neu, 1 Pos as in the paper.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3._io import atomic_write, existing_file, read_text_file
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rollout import rollout
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, next_streaks
from crl_sb3.envs.spaces import ACTION_NAMES, GIVE_CHOICE, N_ROBOT_ACTIONS, STATE_C, STATE_E, STATE_RP, encode_array

STATE_COLUMNS_T = ("RP_t", "E_t", "C_t")
STATE_COLUMNS_T1 = ("RP_t1", "E_t1", "C_t1")
#: A dataset schema: column -> allowed values (``None``: any finite number, checked by name).
Schema: TypeAlias = Mapping[str, tuple[int, ...] | None]
#: Column -> allowed values (``None``: any finite number).
SCHEMA: dict[str, tuple[int, ...] | None] = {
    "RP_t": (0, 1, 2),
    "E_t": (-1, 0, 1),
    "C_t": (0, 1),
    "A_t": tuple(range(7)),
    "RP_t1": (0, 1, 2),
    "E_t1": (-1, 0, 1),
    "C_t1": (0, 1),
    "A_t1": tuple(range(7)),
    "Reward": None,
    "episode": None,
    "step": None,
    "forced": (0, 1),
}
COLUMNS: tuple[str, ...] = tuple(SCHEMA)
#: Largest reward magnitude a dataset may hold. The paper's rewards lie in [-207.5, 22.5]; values
#: far beyond any reward config overflow the estimators' sums of squares (1e308 became "Input y
#: contains NaN" deep inside the CATE fit), so they are refused at the door.
REWARD_LIMIT = 1e6
#: Columns that count (episodes, steps within one) or hold a bitmask (the factored datasets'
#: ``allowed`` actions): whole numbers >= 0.
COUNT_COLUMNS = ("episode", "step", "allowed")


#: The fewest rows where the GiveChoice rule must fire that [`check_forced`][] reads a contradiction
#: from: on fewer, a policy free to choose GiveChoice may have chosen it there by itself.
MIN_RULE_ROWS = 5


class DatasetError(ValueError):
    """A dataset that does not follow [`SCHEMA`][]."""


def collect_transitions(
    steps: int,
    seed: int,
    rule: GiveChoiceRule | None = DEFAULT_RULE,
    **env_kwargs: Any,
) -> pd.DataFrame:
    """Run the uniform-random policy over actions 0-5 (with the safety rule) and record it.

    :param steps: number of transitions (rows) to record, >= 1; the last episode may be cut.
    :param seed: seeds the env (first reset) and, as a separate stream, the policy.
    :param rule: the GiveChoice rule (``None``: never forced).
    :param env_kwargs: passed to [`ReminiscenceTherapyEnv`][] (persona, reward, ...).
    """
    if not is_int(steps) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    env = ReminiscenceTherapyEnv(**env_kwargs)
    rng = np.random.default_rng([seed, 1])  # not the env's own stream
    s = np.empty(steps, dtype=np.int64)
    a = np.empty(steps, dtype=np.int64)
    s1 = np.empty(steps, dtype=np.int64)
    reward = np.empty(steps)
    episode = np.empty(steps, dtype=np.int64)
    step = np.empty(steps, dtype=np.int64)
    forced = np.zeros(steps, dtype=bool)
    last = np.zeros(steps, dtype=bool)

    def act(obs: Any, info: Any, is_forced: bool) -> int:
        return GIVE_CHOICE if is_forced else int(rng.integers(0, N_ROBOT_ACTIONS))  # no draw where the rule decides

    for i, tr in enumerate(rollout(env, act, rule, seed=seed, steps=int(steps))):
        s[i], a[i], s1[i], reward[i] = tr.obs, tr.action, tr.next_obs, tr.reward
        episode[i], step[i], forced[i], last[i] = tr.episode, tr.step, tr.forced, tr.done
    a_next = pd.array(np.append(a[1:], 0), dtype="Int64")
    a_next[last | (np.arange(steps) == steps - 1)] = pd.NA
    return pd.DataFrame(
        {
            "RP_t": STATE_RP[s],
            "E_t": STATE_E[s],
            "C_t": STATE_C[s],
            "A_t": a,
            "RP_t1": STATE_RP[s1],
            "E_t1": STATE_E[s1],
            "C_t1": STATE_C[s1],
            "A_t1": a_next,
            "Reward": reward,
            "episode": episode,
            "step": step,
            "forced": forced,
        }
    )


def validate_dataset(df: Any, schema: Schema | None = None) -> pd.DataFrame:
    """Check a frame against [`SCHEMA`][] (or another schema) and return it with canonical dtypes.

    :param df: the frame.
    :param schema: column -> allowed values, in column order (default: [`SCHEMA`][], the RT
        record; a factored env's comes from
        [`factored_schema`][crl_sb3.causal.factored.factored_schema]). ``Reward`` is a float,
        ``forced`` a bool, ``A_t1`` a nullable integer, every other column an int64.
    :raises DatasetError: naming the first problem (missing / extra columns, NaN, values
        outside their domain, an empty frame).
    """
    if schema is None:
        schema = SCHEMA
    columns = tuple(schema)
    if not isinstance(df, pd.DataFrame):
        raise DatasetError(f"expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    extra = [c for c in df.columns if c not in schema]
    if missing or extra:
        raise DatasetError(f"dataset columns do not match the schema: missing {missing}, extra {extra}")
    if len(df) == 0:
        raise DatasetError("dataset is empty (0 rows)")
    out = pd.DataFrame(index=pd.RangeIndex(len(df)))
    for col in columns:
        raw = df[col].reset_index(drop=True)
        values = pd.to_numeric(raw, errors="coerce")
        problems = (("missing (NaN)", raw.isna()), ("non-numeric", values.isna() & raw.notna()))
        for what, mask in problems:
            if col == "A_t1" and what.startswith("missing"):
                continue  # no next action after an episode's last step
            if mask.any():
                row = int(np.flatnonzero(mask.to_numpy())[0])
                raise DatasetError(f"column {col!r} has a {what} value at row {row}")
        allowed = schema[col]
        if allowed is not None:
            present = values.dropna()
            outside = ~present.isin(allowed)
            if outside.any():
                row = int(present.index[outside.to_numpy()][0])
                value = present[row].item()
                raise DatasetError(f"column {col!r} has value {value!r} at row {row}; allowed: {list(allowed)}")
        else:
            _check_numbers(col, values.to_numpy(dtype=float))
        if col == "Reward":
            out[col] = values.astype(float)
        elif col == "forced":
            out[col] = values.astype(bool)
        elif col == "A_t1":
            out[col] = values.astype("Int64")
        else:
            out[col] = values.astype(np.int64)
    return out


def _check_numbers(col: str, x: np.ndarray) -> None:
    """A free numeric column: finite, the reward not absurdly large, the counters whole and >= 0.

    :param col: the column's name, for the message.
    :param x: its values as floats.
    :raises DatasetError: naming the column, how many rows fail and the first of them.
    """
    checks = [("non-finite (inf or NaN)", ~np.isfinite(x))]
    with np.errstate(invalid="ignore"):
        if col == "Reward":
            checks.append((f"absurdly large (|value| > {REWARD_LIMIT:g})", np.abs(x) > REWARD_LIMIT))
        elif col in COUNT_COLUMNS:
            # beyond 2**53 a float is no longer an exact whole number: the int64 cast would invent one
            checks.append(("not a whole number in [0, 2**53]", (x < 0) | (x > 2.0**53) | (x != np.round(x))))
    for what, mask in checks:
        if mask.any():
            rows = np.flatnonzero(mask)
            raise DatasetError(
                f"column {col!r} has {len(rows)} {what} value(s) in {len(x)} rows "
                f"(first at row {int(rows[0])}: {float(x[rows[0]])!r})"
            )


def rule_must_fire(df: pd.DataFrame, rule: GiveChoiceRule = DEFAULT_RULE) -> np.ndarray:
    """Where ``rule`` must fire, per row of a transition record: its streaks replayed along each episode
    as the collector counts them (from 0 at an episode's start; a turn counts on the state shown after
    a robot action; GiveChoice resets them). A row whose predecessor in its episode is missing (a gap
    in ``step``) starts the count afresh, so a row is marked only where the record itself shows the
    streak.

    :param df: a validated record (``episode``, ``step``, ``A_t`` and the t+1 state).
    :param rule: the rule to replay (the default: two Neg or two confused turns in a row).
    :return: a boolean array, one entry per row of ``df`` in its order.
    """
    order = np.lexsort((df["step"].to_numpy(), df["episode"].to_numpy()))
    episode, step = df["episode"].to_numpy()[order], df["step"].to_numpy()[order]
    action, reached = df["A_t"].to_numpy()[order], state_index(df, "t1")[order]
    fires = np.zeros(len(df), dtype=bool)
    neg = conf = 0
    for i in range(len(order)):
        if i == 0 or episode[i] != episode[i - 1] or step[i] != step[i - 1] + 1:
            neg = conf = 0
        fires[i] = rule.fires(neg, conf)
        neg, conf = next_streaks(neg, conf, int(action[i]), int(reached[i]))
    out = np.zeros(len(df), dtype=bool)
    out[order] = fires
    return out


def check_forced(df: pd.DataFrame) -> None:
    """Refuse an RT record whose ``forced`` column contradicts the GiveChoice rule.

    ``forced`` tells discovery and the effects which rows to leave out: the rule's steps, whose action
    was not randomised. Two contradictions are refused, each naming its first row:

    * a row marked forced whose action is not GiveChoice (the rule only ever forces GiveChoice);
    * data logged with the rule on but without its marks: at every one of the (at least
      [`MIN_RULE_ROWS`][]) rows where the default rule must fire -- after two Neg or two confused turns
      in a row, replayed along each episode ([`rule_must_fire`][]) -- the action is GiveChoice, and
      none of them is marked forced. (Data logged with the rule off has random actions there; data
      logged with another rule, ``k = 3`` say, marks its own steps: neither is refused.)

    :param df: a validated record ([`validate_dataset`][]).
    :raises DatasetError: naming the contradiction, its first row (episode, step) and the fix.
    """
    forced = df["forced"].to_numpy(dtype=bool)
    action = df["A_t"].to_numpy()

    def at(rows: np.ndarray) -> str:
        r = int(rows[0])
        return f"row {r} (episode {int(df['episode'].iloc[r])}, step {int(df['step'].iloc[r])})"

    wrong = np.flatnonzero(forced & (action != GIVE_CHOICE))
    if len(wrong):
        raise DatasetError(
            f"{len(wrong)} row(s) are marked forced but their action is not GiveChoice (first: {at(wrong)}, "
            f"{ACTION_NAMES[int(action[wrong[0]])]}): 'forced' marks the steps where the GiveChoice rule chose "
            "the action, and it only ever chooses GiveChoice"
        )
    must = rule_must_fire(df)
    rows = np.flatnonzero(must)
    if len(rows) >= MIN_RULE_ROWS and (action[rows] == GIVE_CHOICE).all() and not forced[rows].any():
        raise DatasetError(
            f"the 'forced' column contradicts the GiveChoice rule: at all {len(rows)} rows where the rule must "
            f"fire (two Neg or two confused turns in a row; first: {at(rows)}) the action is GiveChoice, yet "
            "none is marked forced. The data was logged with the rule on without its marks, so the rule's steps "
            "would be read as randomised actions: set forced = True on the rule's steps (the rows where it "
            "fires; collect_transitions marks them) and run again"
        )


def state_index(df: pd.DataFrame, suffix: str = "t") -> np.ndarray:
    """Flat state index ``6*RP + 2*(E+1) + C`` of the rows (``suffix`` ``"t"`` or ``"t1"``)."""
    return encode_array(*(df[f"{v}_{suffix}"].to_numpy() for v in ("RP", "E", "C")))


def dataset_hash(df: pd.DataFrame, schema: Schema | None = None) -> str:
    """SHA-256 of the dataset's canonical CSV text (for provenance).

    :param schema: as in [`validate_dataset`][] (default: the RT record).
    """
    canonical = validate_dataset(df, schema).to_csv(index=False, lineterminator="\n").encode()
    return hashlib.sha256(canonical).hexdigest()


def save_dataset(df: pd.DataFrame, path: str | os.PathLike[str], schema: Schema | None = None) -> Path:
    """Validate and write a dataset as ``.parquet`` or ``.csv``, atomically.

    :param schema: as in [`validate_dataset`][] (default: the RT record).
    """
    path = Path(path)
    clean = validate_dataset(df, schema)
    if path.suffix == ".parquet":
        return atomic_write(path, lambda tmp: clean.to_parquet(tmp, index=False))
    if path.suffix == ".csv":
        return atomic_write(path, lambda tmp: clean.to_csv(tmp, index=False))
    raise DatasetError(f"datasets are .parquet or .csv files, got {path.name!r}")


def load_dataset(path: str | os.PathLike[str], schema: Schema | None = None) -> pd.DataFrame:
    """Read and validate a dataset written by [`save_dataset`][] (or by hand).

    :param schema: as in [`validate_dataset`][] (default: the RT record).
    """
    expected = "a dataset file (.parquet or .csv)"
    path = existing_file(path, expected, "dataset", DatasetError)
    try:
        if path.suffix == ".parquet":
            df = pd.read_parquet(path)
        elif path.suffix == ".csv":
            # decoded first, so that a non-UTF-8 file gets a message that says so
            df = pd.read_csv(io.StringIO(read_text_file(path, expected, DatasetError)))
        else:
            raise DatasetError(f"datasets are .parquet or .csv files, got {path.name!r}")
    except DatasetError:
        raise
    except Exception as exc:  # pyarrow / the CSV parser raise many types
        raise DatasetError(f"{path}: cannot be read as {path.suffix[1:]} ({exc})") from None
    try:
        return validate_dataset(df, schema)
    except DatasetError as exc:
        raise DatasetError(f"{path}: {exc}") from None
