"""What a stage is: a name, when it runs, and ``run`` -> its typed result; and the results of a run.

The driver ([`crl_sb3.reproduce.driver`][]) loops over the stages in order, times each, and stores
each result in [`Results`][] under the stage's name, where the later stages, the claims and the
report read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypedDict, TypeVar

import numpy as np

from crl_sb3.reproduce.workspace import Arrays, Executor, Log, Workspace

if TYPE_CHECKING:
    import pandas as pd

    from crl_sb3.reproduce.analysis import Analysis
    from crl_sb3.reproduce.config import ReproduceConfig

#: a track's runs: method -> its arrays, ``(seeds, ...)``
TrackRuns = dict[str, Arrays]

R_co = TypeVar("R_co", covariant=True)

#: an IQM or a probability with its interval: ``(point, lo, hi)``
Interval = tuple[float, float, float]
#: a sweep factor's value as the config gives it: a number, or a ``[w_rl, w_dag]`` pair
SweepValue = float | list[float]


class SweepVariant(TypedDict):
    """One sweep variant: its factor and value (``None`` for the baseline) and its runs' arrays
    (``returns`` ``(methods, seeds, epochs, 2)``, ``final`` ``(methods, seeds, 2, 7)``, ``seconds``)."""

    factor: str | None
    value: SweepValue | None
    returns: np.ndarray
    final: np.ndarray
    seconds: np.ndarray


class TransferValues(TypedDict):
    """The main runs' final policies valued exactly on each persona: ``optimal`` (persona -> its
    optimal return), ``metrics`` (persona -> method -> ``(seeds, 2 modes, 7)``), ``occupancy``
    (persona -> method -> ``(seeds, 2 modes, 2)``)."""

    personas: list[str]
    optimal: dict[str, float]
    metrics: dict[str, dict[str, np.ndarray]]
    occupancy: dict[str, dict[str, np.ndarray]]


class AblationSettings(TypedDict):
    """The settings the ablations ran with (their tables' notes)."""

    seeds: int
    main_seeds: int
    epochs: int
    persona: str
    prior: str
    early_epochs: int
    final_epochs: int
    jumpstart_epochs: int
    methods: list[str]


class AblationUnits(TypedDict, total=False):
    """What [`run_ablations`][crl_sb3.reproduce.stages.ablations.run_ablations] returns (empty
    without an enabled ``ablations`` section): ``variants`` (name -> its unit's arrays), ``main``
    (method -> the main runs' exact arrays), ``priors`` (name -> 18 actions), the permuted DAG's
    ``permutation`` and ``census``, ``transfer``, ``optimal`` (``rule_on`` / ``rule_off``), ``settings``."""

    variants: dict[str, Arrays]
    main: dict[str, Arrays]
    priors: dict[str, np.ndarray]
    permutation: np.ndarray | None
    census: dict[str, int] | None
    transfer: TransferValues
    optimal: dict[str, float]
    settings: AblationSettings


#: Per claim, on how many simulator fits it holds (``not``, a keyword, needs this spelling).
ClaimHolds = TypedDict(
    "ClaimHolds",
    {"key": str, "title": str, "per_fit": dict[str, str], "fits": int, "reproduced": int, "partly": int, "not": int},
)


class EpisodesTo90(TypedDict):
    """Per seed, the training episodes to 90% of J*: ``smoothed`` (as the analysis smooths) and ``raw``."""

    smoothed: np.ndarray
    raw: np.ndarray


class LearnerEpisodes(TypedDict):
    """The learners that plan (``crl_model``, ``dyna``): their exact curves ``(learners, seeds, epochs)``
    and their episodes to 90% of J*."""

    curves: np.ndarray
    crl_model: EpisodesTo90
    dyna: EpisodesTo90


class FailureRevisited(TypedDict, total=False):
    """The failure claim with the multi-step prior (empty without the ``world_model`` ablation variant):
    the early share of returns < 50 per arm (``intervals``) and P(RL's share > CRL's) with the
    multi-step (``p_multi``) and the one-step prior (``p_one``)."""

    seeds: int
    early_epochs: int
    intervals: dict[str, Interval]
    p_multi: Interval
    p_one: Interval
    verdict: str


class FitFailure(TypedDict):
    """The failure claim on one ensemble fit: P(RL's share > CRL's), each arm's share, the verdict."""

    p: Interval
    rl: Interval
    crl: Interval
    verdict: str


class FailureAcrossEnsemble(TypedDict, total=False):
    """The failure claim on every ensemble fit (empty without an ensemble): per fit, how many held."""

    fits: dict[str, FitFailure]
    held: int
    seeds: int
    early_epochs: int


class _PlanningFindings(TypedDict):
    frame: pd.DataFrame
    table: pd.DataFrame
    j_star: float
    seeds: int
    rows_to_target: dict[str, float]
    verdict: str
    why: str


class PlanningFindings(_PlanningFindings, total=False):
    """What the planning stage found: the long table (``frame``) and its summary (``table``), J*, the
    rows each graph needs (``rows_to_target``) and the claim's ``verdict`` and ``why``; with the
    learners that plan (``learners``), the paper's learners (``paper_learners``), the failure claim
    revisited (``failure``, ``failure_ensemble``) and, after the figures stage, its ``figures``."""

    learners: LearnerEpisodes
    paper_learners: dict[str, EpisodesTo90]
    failure: FailureRevisited
    failure_ensemble: FailureAcrossEnsemble
    charged: dict[str, Any]
    figures: list[Path]


@dataclass(frozen=True)
class Context:
    """What every stage runs with.

    :param ws: the output folder (its config is the run's).
    :param pool: the executor of the stages that run tasks.
    :param workers: its workers.
    :param progress: progress bars on stderr.
    :param log: stage messages.
    """

    ws: Workspace
    pool: Executor
    workers: int
    progress: bool
    log: Log

    @property
    def cfg(self) -> ReproduceConfig:
        """The run's config."""
        return self.ws.config


@dataclass(frozen=True)
class CausalResult:
    """The causal stage: its summary (``causal/summary.json``) and the prior the runs train with."""

    summary: dict[str, Any]  # JSON: the file run_discovery writes and a resumed run reads back
    prior: np.ndarray


@dataclass(frozen=True)
class SweepResult:
    """The robustness sweep: variant -> ``factor``, ``value`` and its arrays."""

    variants: dict[str, SweepVariant]


@dataclass
class AblationsResult:
    """The ablations: what [`run_ablations`][crl_sb3.reproduce.stages.ablations.run_ablations] returned,
    then its tables and figures (filled by the figures stage)."""

    units: AblationUnits
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class EnsembleResult:
    """The simulator ensemble: per claim, on how many fits it holds."""

    holds: list[ClaimHolds]


@dataclass(frozen=True)
class PlanningResult:
    """The planning stage ([`run_stage`][crl_sb3.reproduce.stages.planning.run_stage] and the failure
    claim revisited; ``figures`` is added by the figures stage)."""

    stage: PlanningFindings


@dataclass(frozen=True)
class ReplicationsResult:
    """The full replications ([`crl_sb3.reproduce.stages.replications`][]): each replication's seed,
    its discovery's arrays (key ``r<k>``: ``prior``, ``effects``, ``edges``, ``shd``, ...) and every
    method's runs as a track's (method -> ``(replications, ...)``)."""

    seeds: list[int]
    discoveries: dict[str, Arrays]
    runs: TrackRuns


@dataclass(frozen=True)
class StatisticsResult:
    """The main track's statistics and the final policies' exact returns on other personas."""

    analysis: Analysis
    transfer: dict[str, dict[str, np.ndarray]]


@dataclass
class Results:
    """Every stage's result, under the stage's name (``None``: the stage did not run), and the timings."""

    causal: CausalResult | None = None
    tabular: TrackRuns | None = None
    dqn: TrackRuns | None = None
    #: the other learners' tracks, by track name (``tabular[paper]``, ``dqn[paper]``)
    learners: dict[str, TrackRuns] | None = None
    sweep: SweepResult | None = None
    ablations: AblationsResult | None = None
    ensemble: EnsembleResult | None = None
    world_model: PlanningResult | None = None
    replications: ReplicationsResult | None = None
    statistics: StatisticsResult | None = None
    figures: list[Path] | None = None
    timings: dict[str, float] = field(default_factory=dict)


class Stage(Protocol[R_co]):
    """One stage: ``name`` (its key in [`Results`][] and the timings), whether the config runs it, and
    ``run``, which returns its typed result and saves its units in the workspace."""

    @property
    def name(self) -> str: ...

    def enabled(self, cfg: ReproduceConfig) -> bool: ...

    def run(self, ctx: Context, done: Results) -> R_co: ...


__all__ = [
    "AblationSettings",
    "AblationUnits",
    "AblationsResult",
    "CausalResult",
    "ClaimHolds",
    "Context",
    "EnsembleResult",
    "EpisodesTo90",
    "FailureAcrossEnsemble",
    "FailureRevisited",
    "FitFailure",
    "Interval",
    "LearnerEpisodes",
    "PlanningFindings",
    "PlanningResult",
    "ReplicationsResult",
    "Results",
    "Stage",
    "StatisticsResult",
    "SweepResult",
    "SweepValue",
    "SweepVariant",
    "TrackRuns",
    "TransferValues",
]
