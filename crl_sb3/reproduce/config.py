"""The experiment config: a YAML file, every value validated on load, before any work starts.

``load_config(path)`` returns a [`ReproduceConfig`][]; anything wrong -- a missing key, an
unknown key or method, a negative number, a size beyond its upper bound, a string where a number
belongs -- raises [`ConfigError`][] naming the file, every offending key and its line.

Every section but ``name``, ``causal``, ``tabular`` and ``evaluation`` may be left out:
``statistics`` and ``executor`` then take their defaults, ``dqn``, ``sweep``, ``ablations``,
``ensemble`` and ``world_model`` are not run (the generalization claim is still valued on the
default transfer personas, ``AblationSection().transfer``).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Hashable
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
    with_config,
)
from typing_extensions import TypedDict

from crl_sb3._checks import is_number
from crl_sb3._io import read_text_file
from crl_sb3.common.methods import DQN_DEFAULTS
from crl_sb3.envs.patient import PERSONAS, known_personas
from crl_sb3.envs.reward import RewardConfig

PositiveInt = Annotated[int, Field(strict=True, gt=0)]
NonNegativeInt = Annotated[int, Field(strict=True, ge=0)]
# Upper bounds on sizes: far above any real budget (the paper's is 20,000 steps, 100 seeds, 1,500
# epochs), low enough that a typo (10**12) is refused on load, not by a MemoryError deep in a run.
#: random-policy transitions of one dataset (the causal stage, a world-model size)
MAX_STEPS = 10_000_000
#: seeds of one section (a run's seed is ``seed x 1000 + k``: more than 1,000 would overlap the next seed's)
MAX_SEEDS = 1_000
#: epochs of one run
MAX_EPOCHS = 1_000_000
#: episodes of one epoch or one evaluation
MAX_EPISODES = 1_000_000
#: seeds x epochs of one section: the run arrays take about 400 bytes per seed and epoch
MAX_RUN_EPOCHS = 5_000_000
#: the largest ``seed``: every derived seed (``(seed + 1) x 1000 + k``) fits numpy's 32-bit seeding
MAX_SEED = (2**32 - 1) // 1000 - 2
Steps = Annotated[int, Field(strict=True, gt=0, le=MAX_STEPS)]
Seeds = Annotated[int, Field(strict=True, gt=0, le=MAX_SEEDS)]
Epochs = Annotated[int, Field(strict=True, gt=0, le=MAX_EPOCHS)]
Episodes = Annotated[int, Field(strict=True, gt=0, le=MAX_EPISODES)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
PositiveFloat = Annotated[float, Field(gt=0.0)]
MethodName = Literal["rl", "dag", "crl_static", "crl_dynamic"]
#: Configs that ship with the package (``--config quick`` works from an installed wheel).
BUILTIN_CONFIGS = ("paper", "quick")


class ConfigError(ValueError):
    """A config file that cannot be used, with every problem in the message."""


class _Section(BaseModel):
    # unknown keys are typos; strict types so that "10" or true is not read as a number
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class CausalSection(_Section):
    """The causal stage: data, discovery, CATE and prior (``crl_sb3.causal.run_discovery``)."""

    steps: Steps
    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    refute_simulations: Annotated[int, Field(strict=True, ge=0, le=1_000)] = 5
    identify_with: Literal["pc", "lingam"] = "pc"
    #: the DAG figure; the paper draws LiNGAM's graph
    figure_graph: Literal["pc", "lingam"] = "lingam"


class TabularSection(_Section):
    """Tabular Q-learning on the compiled engine (the paper's protocol)."""

    seeds: Seeds
    epochs: Epochs
    episodes_per_epoch: Episodes
    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    gamma: Probability = 0.95
    exploration: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1


def _gradient_steps(value: int) -> int:
    if value == 0 or value < -1:
        raise ValueError("gradient_steps is a number of gradient steps >= 1, or -1 (one per env step collected)")
    return value


# The YAML-expressible arguments of SB3's DQN and their domains, checked on load: a value SB3
# would refuse (or misuse) otherwise fails only when the DQN stage starts, after the causal and
# tabular stages have run. Plain typed dicts, so only the keys given are stored (and fingerprinted).
_STRICT_DICT = ConfigDict(extra="forbid", strict=True)


@with_config(_STRICT_DICT)
class _AdamKwargs(TypedDict, total=False):
    """``policy_kwargs.optimizer_kwargs``: the arguments of SB3's default optimizer, Adam."""

    #: ``[beta1, beta2]`` (a YAML list; torch reads it as the tuple)
    betas: Annotated[list[Annotated[float, Field(ge=0.0, lt=1.0)]], Field(min_length=2, max_length=2)]
    eps: Annotated[float, Field(gt=0.0)]
    weight_decay: Annotated[float, Field(ge=0.0)]
    amsgrad: bool


@with_config(_STRICT_DICT)
class _PolicyKwargs(TypedDict, total=False):
    """``hyperparameters.policy_kwargs`` (the Q-network; classes such as ``activation_fn`` need Python)."""

    net_arch: Annotated[list[Annotated[int, Field(strict=True, gt=0, le=65_536)]], Field(max_length=64)]
    normalize_images: bool
    optimizer_kwargs: _AdamKwargs


@with_config(_STRICT_DICT)
class DQNHyperparameters(TypedDict, total=False):
    """``dqn.hyperparameters``: overrides of ``crl_sb3.harness.DQN_DEFAULTS``, with SB3 DQN's meanings."""

    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)]
    gamma: Annotated[float, Field(gt=0.0, le=1.0)]
    #: transitions kept (each run allocates its buffer whole)
    buffer_size: Annotated[int, Field(strict=True, gt=0, le=10_000_000)]
    learning_starts: NonNegativeInt
    batch_size: Annotated[int, Field(strict=True, gt=0, le=1_000_000)]
    #: env steps between two updates (SB3's ``(n, "episode")`` form is not available in a config)
    train_freq: PositiveInt
    target_update_interval: PositiveInt
    gradient_steps: Annotated[int, Field(strict=True), AfterValidator(_gradient_steps)]
    tau: Annotated[float, Field(gt=0.0, le=1.0)]
    max_grad_norm: Annotated[float, Field(gt=0.0)]
    policy_kwargs: _PolicyKwargs


#: DQN arguments CRLDQN accepts and ignores: a config setting them would change nothing.
_IGNORED_DQN_ARGUMENTS = ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
#: the env's round cap: an episode takes at most this many steps
_MAX_EPISODE_STEPS = 50


class DQNSection(_Section):
    """The DQN track: the four methods on a Q-network, on the batched engine or through SB3.

    ``engine: batched`` (the default) trains every run of the track in lockstep in one process
    ([`crl_sb3.engine.dqn`][]: the same update as SB3's DQN, about 100x the throughput);
    ``engine: sb3`` runs [`CRLDQN`][crl_sb3.dqn.CRLDQN] through the harness, one run per worker
    (the reference path; ``crl-sb3 reproduce --dqn-engine sb3``).
    """

    enabled: bool = True
    engine: Literal["batched", "sb3"] = "batched"
    seeds: Seeds
    epochs: Epochs
    episodes_per_epoch: Episodes
    eval_episodes: Episodes
    final_episodes: Episodes
    #: overrides of ``crl_sb3.harness.DQN_DEFAULTS``
    hyperparameters: DQNHyperparameters = Field(default_factory=lambda: DQNHyperparameters())

    @field_validator("hyperparameters", mode="before")
    @classmethod
    def _known_hyperparameters(cls, value: Any) -> Any:
        # before the typed check: one message that lists what is allowed beats one per typo
        if not isinstance(value, dict):
            return value  # the typed check names the type
        ignored = sorted(set(value) & set(_IGNORED_DQN_ARGUMENTS))
        if ignored:
            raise ValueError(
                f"{ignored} would be ignored: CRLDQN explores with the router's random branch, "
                "not DQN's epsilon schedule"
            )
        allowed = DQNHyperparameters.__annotations__
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise ValueError(f"unknown DQN hyperparameters {unknown}; allowed: {sorted(allowed)}")
        return value

    @model_validator(mode="after")
    def _learns_at_all(self) -> DQNSection:
        if not self.enabled:
            return self
        if self.engine == "batched":  # what the batched engine does not implement fails here, by name
            from crl_sb3.engine.dqn.spec import DQNHyperparameters as EngineHyperparameters

            EngineHyperparameters.from_kwargs(dict(self.hyperparameters))
        starts = self.hyperparameters.get("learning_starts", DQN_DEFAULTS["learning_starts"])
        most = self.epochs * self.episodes_per_epoch * _MAX_EPISODE_STEPS
        if starts >= most:
            raise ValueError(
                f"hyperparameters.learning_starts ({starts}) is at least the most env steps of the budget "
                f"(epochs x episodes_per_epoch x {_MAX_EPISODE_STEPS} rounds = {most}): the network would never train"
            )
        return self


class EvaluationSection(_Section):
    """Per-epoch evaluation of the epoch's final policy, and a final evaluation.

    ``episodes_per_epoch`` and ``final_episodes`` are the paper's Monte-Carlo evaluation; with
    ``exact`` every epoch's policy is also valued exactly from the session model
    ([`crl_sb3.engine.exact`][]), and the verdicts use those values. The exact return shares of
    a final policy cost about a second each: ``exact_share_seeds`` limits them to the leading
    seeds of each method (``null``: all).
    """

    modes: list[Literal["rl_only", "strategy"]] = ["rl_only", "strategy"]
    episodes_per_epoch: Episodes
    final_episodes: Episodes
    exact: bool = True
    exact_share_seeds: NonNegativeInt | None = None

    @field_validator("modes")
    @classmethod
    def _both_modes(cls, value: list[str]) -> list[str]:
        if sorted(set(value)) != ["rl_only", "strategy"]:
            raise ValueError("the paper's claims need both modes: [rl_only, strategy]")
        return value


class StatisticsSection(_Section):
    """IQM and stratified-bootstrap intervals over seeds (after rliable) and the sample-efficiency figures."""

    bootstrap_reps: Annotated[int, Field(strict=True, gt=0, le=1_000_000)] = 2000
    confidence: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.95
    smoothing_window: PositiveInt = 30
    early_epochs: PositiveInt = 200
    jumpstart_epochs: PositiveInt = 10
    threshold_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9
    final_epochs: PositiveInt = 100
    #: seed counts that also get verdicts, from the leading seeds of the tabular runs (the
    #: paper's 10 beside our 100): the runs share their seeds, so 10 is a subset of 100
    verdict_seeds: list[PositiveInt] = []


class SweepSection(_Section):
    """The robustness sweep: one factor at a time around the paper's settings, every method and seed.

    Reward factors are [`RewardConfig`][crl_sb3.envs.reward.RewardConfig] fields; ``dynamic_start`` and
    ``dynamic_end`` are CRL-Dynamic's ``[w_rl, w_dag]`` endpoints.
    """

    enabled: bool = True
    seeds: Seeds
    epochs: Epochs
    factors: dict[str, list[Any]]

    @field_validator("factors")
    @classmethod
    def _known_factors(cls, value: dict[str, list[Any]]) -> dict[str, list[Any]]:
        reward_fields = set(RewardConfig.__dataclass_fields__)
        known = reward_fields | {"learning_rate", "gamma", "exploration", "dynamic_start", "dynamic_end"}
        if not value:
            raise ValueError("give at least one factor")
        for name, values in value.items():
            if name not in known:
                raise ValueError(f"unknown sweep factor {name!r}; known: {sorted(known)}")
            if not values:
                raise ValueError(f"factor {name!r} has no values")
            for v in values:
                _check_factor_value(name, v)
        return value


def _check_factor_value(name: str, v: Any) -> None:
    if name in ("dynamic_start", "dynamic_end"):
        ok = isinstance(v, list) and len(v) == 2 and all(is_number(x) and x >= 0 for x in v) and sum(v) <= 1
        if not ok:
            raise ValueError(f"{name} values are [w_rl, w_dag] pairs, each >= 0, summing to <= 1; got {v!r}")
        return
    if not is_number(v):
        raise ValueError(f"factor {name!r}: values must be numbers, got {v!r}")
    if name in RewardConfig.__dataclass_fields__:
        RewardConfig(**{name: float(v)})  # its own range check, now rather than when the sweep reaches it
    bounds = {"learning_rate": (0.0, 1.0), "gamma": (0.0, 1.0), "exploration": (0.0, 1.0)}
    if name in bounds:
        lo, hi = bounds[name]
        if not lo < v <= hi or (name == "exploration" and v >= 1):
            raise ValueError(f"factor {name!r}: {v!r} is outside ({lo}, {hi}]")


AblationPrior = Literal["reported", "random", "adversarial", "permuted_dag", "world_model"]


class AblationSection(_Section):
    """The ablations the paper never ran (``crl_sb3.reproduce.stages.ablations``).

    ``priors``: the prior misspecified -- restricted to the actions the paper's CATE table
    reports, uniformly random, adversarial (the worst immediate action), or learned on a DAG
    with permuted labels, or ``world_model``: the multi-step prior, the plan of the causal world
    model fitted on the causal stage's data and graph (``docs/world-model.md``); ``rule_off``: the
    GiveChoice rule off in training and evaluation;
    ``transfer``: personas (and ``ensemble`` for every ensemble fit) the trained policies are
    valued on exactly; the occupancy of Neg and confused states comes with every variant.
    """

    enabled: bool = True
    seeds: Seeds = 20
    priors: list[AblationPrior] = ["reported", "random", "adversarial", "permuted_dag"]
    rule_off: bool = True
    transfer: list[str] = ["mild", "moderate", "severe", "ensemble"]

    @field_validator("transfer")
    @classmethod
    def _known_transfer(cls, value: list[str]) -> list[str]:
        # checked on load: the ablations stage would meet a typo only after the causal and tabular stages
        known = [*PERSONAS, "ensemble", *(p for p in known_personas() if p not in PERSONAS)]
        unknown = [name for name in value if name not in known]
        if unknown:
            raise ValueError(f"unknown persona(s) {_short(unknown)}; known: {_known_text(known)}")
        return value


class EnsembleSection(_Section):
    """The simulator ensemble (``crl_sb3.calibration``): every claim re-judged on each admissible fit.

    Each fit gets its own random-policy data and its own prior (the per-state difference in
    means of the causal stage's data, which the random policy makes an unbiased CATE
    estimate), then the tabular protocol at ``seeds`` seeds.
    """

    enabled: bool = True
    seeds: Seeds = 20
    #: the fits to use (default: every shipped one)
    personas: list[str] | None = None

    @field_validator("personas")
    @classmethod
    def _known_fits(cls, value: list[str] | None) -> list[str] | None:
        # checked on load: a fit that does not exist would fail only when the ensemble stage reaches it
        if value is None:
            return value
        if not value:
            raise ValueError("give at least one persona, or null for every shipped fit")
        unknown = [name for name in value if name not in known_personas()]
        if unknown:
            raise ValueError(f"unknown persona(s) {_short(unknown)}; known: {_known_text(list(known_personas()))}")
        return value


#: Logged transitions per fit in the world-model experiment: 250 ... 20,000 (about 10 ... 800 sessions).
WORLD_MODEL_SIZES: tuple[int, ...] = (250, 500, 1_000, 2_000, 3_500, 5_000, 10_000, 20_000)


class WorldModelSection(_Section):
    """The causal world model's data-size experiment (``crl_sb3.reproduce.stages.planning``,
    ``docs/world-model.md``): per seed, graph and data size, the exact value in the true simulator
    of the plan of a model fitted on that much random-policy data."""

    enabled: bool = True
    seeds: Seeds = 20
    sizes: list[Steps] = list(WORLD_MODEL_SIZES)
    alpha: PositiveFloat = 1.0
    min_count: NonNegativeInt = 5
    #: the learners that plan (``crl_model``, ``dyna``): epochs per run (0: not run) ...
    learner_epochs: Annotated[int, Field(strict=True, ge=0, le=MAX_EPOCHS)] = 1500
    #: ... the logged rows ``crl_model``'s world model is fitted on (counted in its episodes) ...
    logged_rows: Steps = 1000
    #: ... and Dyna's planning updates per real step
    planning_steps: Annotated[int, Field(strict=True, ge=0, le=10_000)] = 10
    #: the failure claim with the multi-step prior on every fit of the simulator ensemble
    ensemble: bool = True

    @field_validator("sizes")
    @classmethod
    def _sizes(cls, value: list[int]) -> list[int]:
        if not value or sorted(set(value)) != value:
            raise ValueError("sizes must be a non-empty increasing list of row counts")
        return value


class ExecutorSection(_Section):
    """Where the sweep's tasks run: local processes, or a Ray cluster (``address``; null starts a local one)."""

    kind: Literal["local", "ray"] = "local"
    workers: Annotated[int, Field(strict=True, gt=0, le=4096)] = 2
    address: str | None = None


class ReproduceConfig(_Section):
    """The whole experiment (see ``experiments/configs/paper.yaml`` for every key, commented)."""

    #: the run's name: the default output folder is ``results/<name>``
    name: str
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    persona: str = "default"
    prior: Literal["learned", "oracle"] = "learned"
    methods: list[MethodName] = ["rl", "dag", "crl_static", "crl_dynamic"]
    causal: CausalSection
    tabular: TabularSection
    evaluation: EvaluationSection
    statistics: StatisticsSection = Field(default_factory=StatisticsSection)
    dqn: DQNSection | None = None
    sweep: SweepSection | None = None
    ablations: AblationSection | None = None
    ensemble: EnsembleSection | None = None
    world_model: WorldModelSection | None = None
    executor: ExecutorSection = Field(default_factory=ExecutorSection)
    tensorboard: bool = True
    #: draw the figures (off: statistics and report only, for quick checks)
    figures: bool = True

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        # the default --out is results/<name>: a path (../escape, /tmp/x, a/b) would write elsewhere
        if not _NAME.fullmatch(value):
            raise ValueError(
                "not a plain name: use letters, digits, '.', '_' and '-' (at most 100, "
                "not starting with '.'), no '/' or '..': the default output folder is results/<name>"
            )
        return value

    @field_validator("seed")
    @classmethod
    def _seed_fits(cls, value: int) -> int:
        if value > MAX_SEED:
            raise ValueError(f"at most {MAX_SEED}: the runs' seeds, seed x 1000 + k, must fit numpy's 32-bit seeds")
        return value

    @field_validator("persona")
    @classmethod
    def _known_persona(cls, value: str) -> str:
        if value not in known_personas():
            raise ValueError(f"unknown persona {_short(value)}; known: {list(known_personas())}")
        return value

    @field_validator("methods")
    @classmethod
    def _methods(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("methods are listed twice")
        if "rl" not in value:
            raise ValueError("the statistics compare every method with 'rl': list it")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> ReproduceConfig:
        # a window longer than the tabular curves: the statistics would quietly average fewer
        # epochs than the config says (the DQN track is shorter by design; the analysis clips
        # these windows to its epochs)
        epochs = self.tabular.epochs
        s = self.statistics
        windows = {
            "early_epochs": s.early_epochs,
            "jumpstart_epochs": s.jumpstart_epochs,
            "final_epochs": s.final_epochs,
            "smoothing_window": s.smoothing_window,
        }
        problems = [f"statistics.{k} ({v}) exceeds tabular.epochs ({epochs})" for k, v in windows.items() if v > epochs]
        problems += [
            f"statistics.verdict_seeds: {n} exceeds tabular.seeds ({self.tabular.seeds})"
            for n in s.verdict_seeds
            if n > self.tabular.seeds
        ]
        # the run arrays of one section are held whole: seeds x epochs bounds their memory
        budgets = {"tabular": (self.tabular.seeds, epochs)}
        if self.dqn is not None and self.dqn.enabled:
            budgets["dqn"] = (self.dqn.seeds, self.dqn.epochs)
        if self.sweep is not None and self.sweep.enabled:
            budgets["sweep"] = (self.sweep.seeds, self.sweep.epochs)
        for section in ("ablations", "ensemble"):
            part = getattr(self, section)
            if part is not None and part.enabled:
                budgets[section] = (part.seeds, epochs)
        problems += [
            f"{k}: seeds x epochs = {n:,} x {e:,} = {n * e:,} run-epochs exceeds {MAX_RUN_EPOCHS:,} "
            "(about 400 bytes of results each, held in memory)"
            for k, (n, e) in budgets.items()
            if n * e > MAX_RUN_EPOCHS
        ]
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def with_dqn_engine(self, engine: str) -> ReproduceConfig:
        """This config with ``dqn.engine`` set (validated again: the batched engine refuses what it
        does not implement)."""
        doc = self.model_dump(mode="json")
        if doc.get("dqn") is not None:
            doc["dqn"]["engine"] = engine
        return type(self).model_validate(doc)

    def unit_fingerprints(self) -> dict[str, str]:
        """The fingerprint of each kind of saved unit: the sections its results depend on."""
        causal = self.fingerprint("seed", "persona", "causal")
        base = self.fingerprint("seed", "persona", "prior") + (causal if self.prior == "learned" else "")
        return {
            "causal": causal,
            "tabular": base + self.fingerprint("tabular", "evaluation", "tensorboard"),
            "dqn": base + self.fingerprint("dqn", "tensorboard"),
            "sweep": base + self.fingerprint("tabular", "evaluation", "sweep"),
            "ablations": base + self.fingerprint("tabular", "evaluation", "ablations"),
            "ensemble": self.fingerprint("seed", "causal", "tabular", "evaluation", "ensemble"),
            "world_model": causal + self.fingerprint("world_model"),
            "world_model_ensemble": self.fingerprint(
                "seed", "causal", "tabular", "evaluation", "ensemble", "world_model"
            )
            + f":early{self.statistics.early_epochs}",
        }

    def fingerprint(self, *sections: str) -> str:
        """A hash of the named sections (all when none): results computed under another hash are stale."""
        doc = self.model_dump(mode="json")
        part = {k: doc[k] for k in sections} if sections else doc
        return hashlib.sha256(json.dumps(part, sort_keys=True).encode()).hexdigest()[:16]


#: a config name: one plain path component (the default output folder is ``results/<name>``)
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")
#: the longest echoed value in a message; a longer one is cut, with its length
_ECHO = 120


def _short(value: Any, limit: int = _ECHO) -> str:
    """``repr(value)``, cut to ``limit`` characters with its full length said (a 5 MB value is not echoed).

    :param value: what to show.
    :param limit: the most characters shown.
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[: limit - 20]}... ({len(text):,} characters)"


def _known_text(names: list[str]) -> str:
    """The known names, with a run of ensemble fits shown as its first and last."""
    fits = [n for n in names if n.startswith("fit-")]
    if len(fits) > 3:
        rest = [n for n in names if not n.startswith("fit-")]
        return f"{rest} and the ensemble's {fits[0]!r} ... {fits[-1]!r}"
    return str(names)


def _format_errors(where: str, err: ValidationError, lines_of: dict[tuple[Any, ...], int] | None = None) -> str:
    """Every problem on a line of its own, naming the key (and its line of the file, when known).

    :param where: the file.
    :param err: pydantic's errors.
    :param lines_of: the line of each key path (``_key_lines``), for a config read from a file.
    """
    lines = [f"{where}: {err.error_count()} problem(s) in the config:"]
    for e in err.errors():
        loc = tuple(e["loc"])
        key = ".".join(str(p) for p in loc) or "(top level)"
        msg = _short_message(e["msg"].removeprefix("Value error, "))
        if e["type"] == "missing":
            msg = "missing (required)"
        elif e["type"] == "value_error" and isinstance(e.get("input"), (dict, list)):
            pass  # our own checks name the values; a whole section echoed back would bury them
        elif "input" in e and e["type"] != "extra_forbidden":
            msg = f"{msg} (got {_short(e['input'])})"
        elif e["type"] == "extra_forbidden":
            msg = "unknown key (a typo?)"
        line = _line_of(loc, lines_of or {})
        lines.append(f"  - {key}: {msg}" + (f" (line {line})" if line is not None else ""))
    return "\n".join(lines)


def _short_message(msg: str, limit: int = 600) -> str:
    """A message cut to ``limit`` characters (pydantic's own messages may quote the input)."""
    return msg if len(msg) <= limit else f"{msg[: limit - 30]}... ({len(msg):,} characters)"


def _line_of(loc: tuple[Any, ...], lines_of: dict[tuple[Any, ...], int]) -> int | None:
    """The line of the deepest key of ``loc`` the file has (a missing key: its section's line)."""
    for n in range(len(loc), 0, -1):
        if loc[:n] in lines_of:
            return lines_of[loc[:n]]
    return None


def _key_lines(text: str) -> dict[tuple[Any, ...], int]:
    """The 1-based line of every key path of a YAML document (``("causal", "steps") -> 11``); ``{}`` if
    it does not compose (its parse error is reported instead).

    :param text: the YAML text.
    """
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    out: dict[tuple[Any, ...], int] = {}

    def walk(node: Any, path: tuple[Any, ...]) -> None:
        if isinstance(node, yaml.MappingNode):
            for key_node, value_node in node.value:
                if isinstance(key_node, yaml.ScalarNode):
                    sub = (*path, key_node.value)
                    out[sub] = key_node.start_mark.line + 1
                    walk(value_node, sub)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                sub = (*path, i)
                out[sub] = item.start_mark.line + 1
                walk(item, sub)

    walk(root, ())
    return out


def parse_config(doc: Any, where: str = "config", text: str | None = None) -> ReproduceConfig:
    """Validate a config already read into Python objects.

    :param doc: the parsed config.
    :param where: names the config in errors (its file).
    :param text: the YAML text ``doc`` was read from: errors then give each key's line.
    """
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: the config must be a mapping of keys to values, got {type(doc).__name__}")
    try:
        return ReproduceConfig.model_validate(doc)
    except ValidationError as err:
        raise ConfigError(_format_errors(where, err, _key_lines(text) if text is not None else None)) from None


def resolve_config_path(path: str | os.PathLike[str]) -> Path:
    """A file path, or the name of a built-in config (``paper``, ``quick``)."""
    p = Path(path)
    if not p.exists() and str(path) in BUILTIN_CONFIGS:
        return Path(str(resources.files("crl_sb3.reproduce") / "configs" / f"{path}.yaml"))
    return p


def load_config(path: str | os.PathLike[str]) -> ReproduceConfig:
    """Read and validate a YAML config (or a built-in one by name)."""
    p = resolve_config_path(path)
    try:
        text = read_text_file(p, "a YAML config file", ConfigError)
    except FileNotFoundError:
        raise ConfigError(f"{p}: cannot read the config (no such file; built-in configs: {BUILTIN_CONFIGS})") from None
    try:
        doc = yaml.load(text, Loader=_unique_key_loader())  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: not valid YAML{_yaml_problem(err)}") from None
    return parse_config(doc, str(p), text)


@lru_cache(maxsize=1)
def _unique_key_loader() -> Any:
    """PyYAML's ``SafeLoader``, refusing a key given twice in one mapping (it keeps the last silently:
    a second ``tabular:`` section would replace the first one whole). Merge keys (``<<``) may still
    be overridden, as YAML intends."""

    class UniqueKeyLoader(yaml.SafeLoader):  # type: ignore[misc]  # PyYAML ships no stubs here
        def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=deep)
                if isinstance(key, Hashable) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {key!r} appears twice in one mapping (remove one)", key_node.start_mark
                    )
                if isinstance(key, Hashable):
                    seen.add(key)
            mapping: dict[Any, Any] = super().construct_mapping(node, deep=deep)
            return mapping

    return UniqueKeyLoader


def _yaml_problem(err: Exception) -> str:
    """PyYAML's several-line message, on one line: where, what, and while doing what.

    :param err: the ``yaml.YAMLError``.
    """
    mark, problem = getattr(err, "problem_mark", None), getattr(err, "problem", None)
    if mark is None or problem is None:
        return f": {err}"
    context = getattr(err, "context", None)
    return f" at line {mark.line + 1}, column {mark.column + 1}: {problem}" + (f" ({context})" if context else "")
