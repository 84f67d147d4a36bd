"""A fixed policy as a table: each of the 18 states -> the robot action, with reachability.

The table is what the deployment embeds in the LLM's system prompt (paper: "the fixed policy
embedded in the system prompt maps the inferred patient states to supportive actions") and
what code-enforced mode looks actions up in. It holds the six robot actions only: GiveChoice
is the safety rule's, not the policy's.

A state is *reachable* when a session that starts in ``[NR, Neu, No]`` can show it with
probability above ``tol`` while the robot follows the table and the GiveChoice rule fires as in
the env. The search runs over (state, Neg streak, confused streak), so it knows when the rule
replaces the table's action (then only GiveChoice's outcomes follow: the same state on
"continue", ``[NR, Neu, No]`` on "new picture", nothing on "stop"). The 50-round cap is not
applied. On the calibrated default persona every transition has a positive probability, so
every state is reachable under every policy; unreachable states appear with sparse tables (a
user's empirical table, a severe persona with hard zeros).

File format (JSON, written atomically):

    {"schema": 1, "kind": "crl_sb3.policy_table", "source": "QLearning", "method": "crl_dynamic",
     "actions": {"NR_Neg_No": "Comfort", ...all 18 states...},
     "reachable": {"NR_Neg_No": true, ...}}

``reachable`` may be left out of a hand-written file: it is then computed on the default
persona. ``load`` also takes a saved SB3 model (``.zip`` of ``QLearning`` or ``CRLDQN``).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3._io import (
    DuplicateKeyError,
    atomic_write_text,
    json_kind,
    parse_json,
    read_saved_model_data,
    read_text_file,
)
from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, PatientModel, make_patient
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, next_streaks
from crl_sb3.envs.safety import give_choice_rule_of
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_FACTORS,
    STATE_LABELS,
)

POLICY_TABLE_SCHEMA = 1
POLICY_TABLE_KIND = "crl_sb3.policy_table"
#: the six actions a policy table may hold (GiveChoice belongs to the safety rule)
ROBOT_ACTIONS: tuple[str, ...] = ACTION_NAMES[:N_ROBOT_ACTIONS]
#: probabilities at or below this count as impossible in the reachability search
DEFAULT_TOL = 1e-12

PatientSpec = str | os.PathLike[str] | PatientModel


def _robot_action(value: Any, where: str) -> int:
    """A robot action index from a name or an int; a clear error for anything else."""
    if isinstance(value, str):
        if value in ROBOT_ACTIONS:
            return ROBOT_ACTIONS.index(value)
        hint = " (GiveChoice is the safety rule's action, not the policy's)" if value == "GiveChoice" else ""
        raise ValueError(f"{where}: unknown robot action {value!r}{hint}; expected one of {list(ROBOT_ACTIONS)}")
    if is_int(value):
        if 0 <= int(value) < N_ROBOT_ACTIONS:
            return int(value)
        raise ValueError(f"{where}: action index {int(value)} is not a robot action 0-{N_ROBOT_ACTIONS - 1}")
    raise ValueError(f"{where}: an action must be a name or an index 0-{N_ROBOT_ACTIONS - 1}, got {value!r}")


def reachable_states(
    actions: Sequence[int] | np.ndarray,
    patient: PatientSpec = "default",
    rule: GiveChoiceRule | None = DEFAULT_RULE,
    tol: float = DEFAULT_TOL,
) -> np.ndarray:
    """Which states a session can show under a fixed policy (see the module docstring).

    :param actions: 18 robot action indices, in state-index order.
    :param patient: the patient model (a persona name, a table file or a [`PatientModel`][]).
    :param rule: the GiveChoice rule (``None``: never fires).
    :param tol: probabilities at or below this are impossible.
    :return: a boolean array of 18.
    """
    policy = np.asarray(actions, dtype=np.int64).reshape(-1)
    if policy.shape != (N_STATES,) or policy.min() < 0 or policy.max() >= N_ROBOT_ACTIONS:
        raise ValueError(f"actions must be {N_STATES} robot action indices 0-{N_ROBOT_ACTIONS - 1}, got {actions!r}")
    model = make_patient(patient)
    k_neg = rule.k_neg if rule is not None and rule.k_neg is not None else None
    k_conf = rule.k_conf if rule is not None and rule.k_conf is not None else None

    def cap(count: int, k: int | None) -> int:
        # a streak only matters up to k (the rule fires there and resets it); without k, never
        return 0 if k is None else min(count, k)

    start = (START_STATE, 0, 0)
    seen = {start}
    queue = deque([start])
    while queue:
        s, neg, conf = queue.popleft()
        successors: list[tuple[int, int, int]] = []
        if rule is not None and rule.fires(neg, conf):
            # GiveChoice replaces the table's action; both streaks restart afterwards
            if model.give_choice[s, CONTINUE] > tol:
                successors.append((s, 0, 0))
            if model.give_choice[s, NEW_TRIGGER] > tol:
                successors.append((START_STATE, 0, 0))
        else:
            a = int(policy[s])
            for s1 in np.flatnonzero(model.transitions[s, a] > tol):
                n1, c1 = next_streaks(neg, conf, a, int(s1))
                successors.append((int(s1), cap(n1, k_neg), cap(c1, k_conf)))
        for node in successors:
            if node not in seen:
                seen.add(node)
                queue.append(node)
    out = np.zeros(N_STATES, dtype=bool)
    for s, _, _ in seen:
        out[s] = True
    return out


@dataclass(frozen=True)
class PolicyTable:
    """A fixed policy: every state label -> a robot action name, and whether the state is reachable.

    :param actions: all 18 state labels (``"NR_Neu_No"`` style) -> one of [`ROBOT_ACTIONS`][].
    :param reachable: all 18 state labels -> whether the policy can reach the state.
    :param source: where the policy came from (``"QLearning"``, ``"q_table"``, a file name).
    :param method: the CRL method it was trained with (``"crl_dynamic"``), if known.
    """

    actions: dict[str, str]
    reachable: dict[str, bool]
    source: str = "actions"
    method: str | None = None

    def __post_init__(self) -> None:
        actions = _state_mapping(self.actions, "actions")
        reachable = _state_mapping(self.reachable, "reachable")
        ordered_actions = {
            label: ROBOT_ACTIONS[_robot_action(actions[label], f"actions[{label!r}]")] for label in STATE_LABELS
        }
        ordered_reachable: dict[str, bool] = {}
        for label in STATE_LABELS:
            value = reachable[label]
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"reachable[{label!r}] must be true or false, got {value!r}")
            ordered_reachable[label] = bool(value)
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a string, got {self.source!r}")
        if self.method is not None and not isinstance(self.method, str):
            raise ValueError(f"method must be a string or None, got {self.method!r}")
        # own copies in state-index order: the caller's dicts can change, this table cannot
        object.__setattr__(self, "actions", ordered_actions)
        object.__setattr__(self, "reachable", ordered_reachable)

    # -- constructors -----------------------------------------------------------------------
    @classmethod
    def from_actions(
        cls,
        actions: Sequence[int | str] | Mapping[str, int | str] | np.ndarray,
        *,
        source: str = "actions",
        method: str | None = None,
        patient: PatientSpec = "default",
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        tol: float = DEFAULT_TOL,
    ) -> PolicyTable:
        """A table from 18 actions (indices or names, in state-index order, or a label -> action mapping).

        :param actions: the policy.
        :param source: provenance for the table and the prompt.
        :param method: the CRL method, if known.
        :param patient: the patient model reachability is computed on.
        :param rule: the GiveChoice rule reachability assumes.
        :param tol: probabilities at or below this are impossible.
        """
        if isinstance(actions, Mapping):
            mapping = _state_mapping(actions, "actions")
            indices = [_robot_action(mapping[label], f"actions[{label!r}]") for label in STATE_LABELS]
        else:
            items = list(np.asarray(actions).tolist()) if isinstance(actions, np.ndarray) else list(actions)
            if len(items) != N_STATES:
                raise ValueError(f"a policy needs one action per state ({N_STATES}), got {len(items)}")
            indices = [_robot_action(a, f"action of state {STATE_LABELS[i]}") for i, a in enumerate(items)]
        reach = reachable_states(indices, patient, rule, tol)
        return cls(
            actions={label: ROBOT_ACTIONS[a] for label, a in zip(STATE_LABELS, indices)},
            reachable={label: bool(r) for label, r in zip(STATE_LABELS, reach)},
            source=source,
            method=method,
        )

    @classmethod
    def from_q_table(
        cls,
        q: np.ndarray | Sequence[Sequence[float]],
        *,
        source: str = "q_table",
        method: str | None = None,
        patient: PatientSpec = "default",
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        tol: float = DEFAULT_TOL,
    ) -> PolicyTable:
        """The greedy policy of a Q-table ``(18, 7)`` or ``(18, 6)``, over the robot actions 0-5.

        Ties go to the lower action index (``argmax``). Other arguments as [`from_actions`][].

        :param q: the Q-table.
        """
        table = np.asarray(q, dtype=np.float64)
        if (
            table.ndim != 2
            or table.shape[0] != N_STATES
            or table.shape[1] not in (N_ROBOT_ACTIONS, N_ROBOT_ACTIONS + 1)
        ):
            raise ValueError(f"a Q-table must have shape (18, 7) or (18, 6), got {table.shape}")
        robot = table[:, :N_ROBOT_ACTIONS]
        if not np.isfinite(robot).all():
            raise ValueError("the Q-table has NaN or infinite values")
        return cls.from_actions(robot.argmax(axis=1), source=source, method=method, patient=patient, rule=rule, tol=tol)

    @classmethod
    def from_model(
        cls,
        model: Any,
        *,
        source: str | None = None,
        patient: PatientSpec = "default",
        rule: GiveChoiceRule | Literal["model"] | None = "model",
        tol: float = DEFAULT_TOL,
    ) -> PolicyTable:
        """The greedy policy of a trained ``QLearning`` / ``CRLDQN`` (anything with ``learner_actions``).

        The learner's own action in every state (RL-only execution, without the rule: the rule is
        applied at run time).

        :param model: the trained model.
        :param source: provenance (default: the model's class name).
        :param patient: the patient model reachability is computed on.
        :param rule: the rule reachability assumes; ``"model"`` (default) takes the model's ``crl_rule``.
        :param tol: probabilities at or below this are impossible.
        """
        learner = getattr(model, "learner_actions", None)
        if learner is None:
            raise TypeError(
                f"{type(model).__name__} has no learner_actions: pass a QLearning or CRLDQN model, "
                "a model from crl_sb3.wrap(...), or use PolicyTable.from_q_table"
            )
        actions = np.asarray(learner(_all_observations(model)), dtype=np.int64).reshape(-1)
        model_rule = getattr(model, "crl_rule", DEFAULT_RULE)
        # the model's GiveChoice rule ("auto" not yet resolved is the RT env's default)
        model_gc = DEFAULT_RULE if model_rule == "auto" else give_choice_rule_of(model_rule)
        used_rule: GiveChoiceRule | None = model_gc if isinstance(rule, str) else rule
        return cls.from_actions(
            actions,
            source=source or type(model).__name__,
            method=getattr(model, "crl_method", None),
            patient=patient,
            rule=used_rule,
            tol=tol,
        )

    # -- persistence --------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        """The file's content (see the module docstring)."""
        return {
            "schema": POLICY_TABLE_SCHEMA,
            "kind": POLICY_TABLE_KIND,
            "source": self.source,
            "method": self.method,
            "actions": dict(self.actions),
            "reachable": dict(self.reachable),
        }

    @classmethod
    def from_json_dict(
        cls, doc: Any, where: str = "policy table", *, patient: PatientSpec = "default", tol: float = DEFAULT_TOL
    ) -> PolicyTable:
        """Validate and build a table from [`to_json_dict`][]'s output.

        :param doc: the parsed JSON.
        :param where: names the input in error messages (a file path).
        :param patient: where ``reachable`` is left out: the patient model it is computed on.
        :param tol: as in [`reachable_states`][].
        :raises ValueError: for a malformed document.
        """
        if not isinstance(doc, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(doc).__name__}")
        schema = doc.get("schema")
        if schema != POLICY_TABLE_SCHEMA or isinstance(schema, bool):
            raise ValueError(f"{where}: unsupported schema {schema!r}; this version reads schema {POLICY_TABLE_SCHEMA}")
        if doc.get("kind", POLICY_TABLE_KIND) != POLICY_TABLE_KIND:
            raise ValueError(f"{where}: kind is {doc.get('kind')!r}, expected {POLICY_TABLE_KIND!r}")
        if "actions" not in doc:
            raise ValueError(f"{where}: missing 'actions' (state label -> robot action)")
        try:
            actions = _state_mapping(doc["actions"], "actions")
            source = doc.get("source", "file")
            method = doc.get("method")
            if not isinstance(source, str) or (method is not None and not isinstance(method, str)):
                raise ValueError(f"source must be a string and method a string or null, got {source!r}, {method!r}")
            if "reachable" not in doc:  # a hand-written table: compute it
                return cls.from_actions(actions, source=source, method=method, patient=patient, tol=tol)
            return cls(actions=actions, reachable=doc["reachable"], source=source, method=method)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the table as JSON, atomically.

        :param path: the ``.json`` file.
        """
        return atomic_write_text(path, json.dumps(self.to_json_dict(), indent=1) + "\n")

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, patient: PatientSpec = "default", tol: float = DEFAULT_TOL
    ) -> PolicyTable:
        """Read a table written by [`save`][], or build one from a saved SB3 ``.zip`` model.

        :param path: a ``.json`` table or a ``.zip`` of ``QLearning`` / ``CRLDQN`` (``CRLQRDQN``).
        :param patient: for a model (or a file without ``reachable``): the model reachability uses.
        :param tol: as in [`reachable_states`][].
        :raises ValueError: for a malformed file.
        """
        path = Path(path)
        expected = "a policy-table .json file or a saved model .zip"
        if path.is_dir():
            raise ValueError(f"{path}: is a folder, not a policy table (expected {expected})")
        if zipfile.is_zipfile(path):
            model = _load_model(path)
            return cls.from_model(model, source=f"{type(model).__name__}:{path.name}", patient=patient, tol=tol)
        if path.suffix == ".zip" and path.is_file():  # is_zipfile said no: binary, but not a readable archive
            raise ValueError(f"{path}: a damaged .zip, not a saved model (or not a .zip at all)")
        text = read_text_file(path, expected)  # names the file: missing, unreadable or not UTF-8 text
        try:
            # a state given twice would otherwise keep only its last action, silently
            doc = parse_json(text)
        except DuplicateKeyError as err:
            raise ValueError(f"{path}: not a policy table ({err})") from None
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not a policy table (invalid JSON: {err})") from None
        kind = json_kind(doc)
        if kind not in (None, "a policy table"):  # one of the package's other files
            raise ValueError(f"{path}: not a policy table but {kind}")
        return cls.from_json_dict(doc, str(path), patient=patient, tol=tol)

    # -- lookup ----------------------------------------------------------------------------
    def action(self, state: str | int) -> str:
        """The robot action for a state label (``"IR_Neu_Yes"``) or index."""
        return self.actions[_label(state)]

    def action_index(self, state: str | int) -> int:
        """The robot action's index for a state label or index."""
        return ROBOT_ACTIONS.index(self.action(state))

    def as_array(self) -> np.ndarray:
        """The 18 action indices in state-index order (what the env and the prior use)."""
        return np.array([ROBOT_ACTIONS.index(self.actions[label]) for label in STATE_LABELS], dtype=np.int64)

    @property
    def unreachable_states(self) -> tuple[str, ...]:
        """Labels of the states the policy never reaches."""
        return tuple(label for label in STATE_LABELS if not self.reachable[label])


def _label(state: str | int) -> str:
    if isinstance(state, str):
        if state not in STATE_LABELS:
            raise ValueError(f"unknown state label {state!r}; expected one of {list(STATE_LABELS)}")
        return state
    if is_int(state) and 0 <= int(state) < N_STATES:
        return STATE_LABELS[int(state)]
    raise ValueError(f"a state must be a label such as 'NR_Neu_No' or an index 0-{N_STATES - 1}, got {state!r}")


def _state_mapping(value: Any, what: str) -> dict[str, Any]:
    """A dict keyed by exactly the 18 state labels, or a clear error."""
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must map each state label to a value, got {type(value).__name__}")
    unknown = [k for k in value if k not in STATE_LABELS]
    if unknown:
        raise ValueError(f"{what}: unknown state label(s) {unknown}; expected labels such as 'NR_Neu_No'")
    missing = [label for label in STATE_LABELS if label not in value]
    if missing:
        raise ValueError(f"{what}: missing state(s) {missing}; a table covers all {N_STATES} states")
    return dict(value)


def _all_observations(model: Any) -> np.ndarray:
    """One observation per state, in the model's observation format (flat or factored)."""
    space = getattr(model, "observation_space", None)
    nvec = getattr(space, "nvec", None)
    if nvec is not None:  # MultiDiscrete([3, 3, 2]): [RP, E + 1, C]
        return STATE_FACTORS.copy()
    return np.arange(N_STATES, dtype=np.int64)


def _load_model(path: Path) -> Any:
    """Load a saved QLearning / CRLDQN / CRLQRDQN by what its ``data`` says it is."""
    data = read_saved_model_data(path)
    policy = data.get("policy_class") if data is not None else None
    if not isinstance(policy, dict) or "__module__" not in policy:
        raise ValueError(f"{path}: a .zip that is not a saved Stable-Baselines3 model (no policy class in its data)")
    module = str(policy["__module__"])
    # lazy imports: the policy table itself needs no torch
    if module.startswith("crl_sb3.qlearning"):
        from crl_sb3.qlearning import QLearning

        return QLearning.load(path, device="cpu")
    if module.startswith("stable_baselines3.dqn"):
        from crl_sb3.dqn import CRLDQN

        return CRLDQN.load(path, device="cpu")
    if module.startswith("sb3_contrib.qrdqn"):
        from crl_sb3.dqn.crl_qrdqn import CRLQRDQN

        return CRLQRDQN.load(path, device="cpu")
    raise ValueError(f"{path}: a saved {module} model; a policy table needs QLearning, CRLDQN or CRLQRDQN")
