"""The config's sections: one pydantic model per section, each value typed and bounded.

Every section but ``name``, ``causal``, ``tabular`` and ``evaluation`` may be left out:
``statistics`` and ``executor`` then take their defaults, ``dqn``, ``sweep``, ``ablations``,
``ensemble`` and ``world_model`` are not run (the generalization claim is still valued on the
default transfer personas, ``AblationSection().transfer``). The ``dqn`` section is
[`crl_sb3.reproduce.config.dqn_section`][].
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from crl_sb3._checks import is_number
from crl_sb3.envs.patient import PERSONAS, known_personas
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.reproduce.config.messages import known_text, short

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


class Section(BaseModel):
    """The base of every section: unknown keys refused, strict types, frozen."""

    # unknown keys are typos; strict types so that "10" or true is not read as a number
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class CausalSection(Section):
    """The causal stage: data, discovery, CATE and prior (``crl_sb3.causal.run_discovery``)."""

    steps: Steps
    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    refute_simulations: Annotated[int, Field(strict=True, ge=0, le=1_000)] = 5
    identify_with: Literal["pc", "lingam"] = "pc"
    #: the DAG figure; the paper draws LiNGAM's graph
    figure_graph: Literal["pc", "lingam"] = "lingam"


class TabularSection(Section):
    """Tabular Q-learning on the compiled engine (the paper's protocol)."""

    seeds: Seeds
    epochs: Epochs
    episodes_per_epoch: Episodes
    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    gamma: Probability = 0.95
    exploration: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1


class EvaluationSection(Section):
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


class StatisticsSection(Section):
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


class SweepSection(Section):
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
        field: dict[str, Any] = {name: v}
        RewardConfig(**field)  # its own range check, now rather than when the sweep reaches it
    bounds = {"learning_rate": (0.0, 1.0), "gamma": (0.0, 1.0), "exploration": (0.0, 1.0)}
    if name in bounds:
        lo, hi = bounds[name]
        if not lo < v <= hi or (name == "exploration" and v >= 1):
            raise ValueError(f"factor {name!r}: {v!r} is outside ({lo}, {hi}]")


AblationPrior = Literal["reported", "random", "adversarial", "permuted_dag", "world_model"]


class AblationSection(Section):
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
            raise ValueError(f"unknown persona(s) {short(unknown)}; known: {known_text(known)}")
        return value


class EnsembleSection(Section):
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
            raise ValueError(f"unknown persona(s) {short(unknown)}; known: {known_text(list(known_personas()))}")
        return value


#: Logged transitions per fit in the world-model experiment: 250 ... 20,000 (about 10 ... 800 sessions).
WORLD_MODEL_SIZES: tuple[int, ...] = (250, 500, 1_000, 2_000, 3_500, 5_000, 10_000, 20_000)


class WorldModelSection(Section):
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
    #: the comparison charged in full (``stages.planning_charged``): its data seeds (0: not run) ...
    charged_seeds: Annotated[int, Field(strict=True, ge=0, le=MAX_SEEDS)] = 10
    #: ... every model's alpha chosen from this grid by held-out likelihood (one session in ``holdout_every``) ...
    alpha_grid: list[PositiveFloat] = [0.03, 0.1, 0.3, 1.0, 3.0]
    holdout_every: Annotated[int, Field(strict=True, ge=2, le=100)] = 5
    #: ... RL with both bootstraps (``forced``, ``max``) for this many epochs (0: not run) ...
    rl_epochs: Annotated[int, Field(strict=True, ge=0, le=MAX_EPOCHS)] = 1500
    #: ... and the persona with a cross-factor effect it is repeated on (null: not run)
    cross_persona: str | None = "confusion-mood"

    @field_validator("sizes")
    @classmethod
    def _sizes(cls, value: list[int]) -> list[int]:
        if not value or sorted(set(value)) != value:
            raise ValueError("sizes must be a non-empty increasing list of row counts")
        return value

    @field_validator("cross_persona")
    @classmethod
    def _cross_persona(cls, value: str | None) -> str | None:
        if value is not None and value not in known_personas():
            raise ValueError(f"unknown persona {short(value)}; known: {known_text(list(known_personas()))}")
        return value


class ExecutorSection(Section):
    """Where the sweep's tasks run: local processes, or a Ray cluster (``address``; null starts a local one)."""

    kind: Literal["local", "ray"] = "local"
    workers: Annotated[int, Field(strict=True, gt=0, le=4096)] = 2
    address: str | None = None
