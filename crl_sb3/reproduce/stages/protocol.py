"""What a stage is: a name, when it runs, and ``run`` -> its typed result; and the results of a run.

The driver ([`crl_sb3.reproduce.driver`][]) loops over the stages in order, times each, and stores
each result in [`Results`][] under the stage's name, where the later stages, the claims and the
report read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from crl_sb3.reproduce.workspace import Arrays, Executor, Log, Workspace

if TYPE_CHECKING:
    import pandas as pd

    from crl_sb3.reproduce.analysis import Analysis
    from crl_sb3.reproduce.config import ReproduceConfig

#: a track's runs: method -> its arrays, ``(seeds, ...)``
TrackRuns = dict[str, Arrays]

R_co = TypeVar("R_co", covariant=True)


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

    summary: dict[str, Any]
    prior: np.ndarray


@dataclass(frozen=True)
class SweepResult:
    """The robustness sweep: variant -> ``factor``, ``value`` and its arrays."""

    variants: dict[str, dict[str, Any]]


@dataclass
class AblationsResult:
    """The ablations: what [`run_ablations`][crl_sb3.reproduce.stages.ablations.run_ablations] returned,
    then its tables and figures (filled by the figures stage)."""

    units: dict[str, Any]
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class EnsembleResult:
    """The simulator ensemble: per claim, on how many fits it holds."""

    holds: list[dict[str, Any]]


@dataclass(frozen=True)
class PlanningResult:
    """The planning stage ([`run_stage`][crl_sb3.reproduce.stages.planning.run_stage] and the failure
    claim revisited; ``figures`` is added by the figures stage)."""

    stage: dict[str, Any]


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
    sweep: SweepResult | None = None
    ablations: AblationsResult | None = None
    ensemble: EnsembleResult | None = None
    world_model: PlanningResult | None = None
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
    "AblationsResult",
    "CausalResult",
    "Context",
    "EnsembleResult",
    "PlanningResult",
    "Results",
    "Stage",
    "StatisticsResult",
    "SweepResult",
    "TrackRuns",
]
