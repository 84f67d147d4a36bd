"""The batch engine: many independent tabular CRL runs at once, on all cores.

``run(specs)`` trains every [`RunSpec`][] (a method, a seed, hyperparameters, a persona) with
the paper's protocol -- epochs of episodes, then an evaluation of the epoch's final policy in
both modes -- inside one compiled (numba) loop, from the same compiled patient arrays as the
Gymnasium env. Deterministic for a given seed, whatever the number of threads.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3.common.methods import get_method, require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.engine.kernel_inputs import dyna_arrays, session_models, tabular_runs
from crl_sb3.engine.layout import TabularOutputs, TabularRuns
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, N_STATES
from crl_sb3.priors import Prior, prior_actions

if TYPE_CHECKING:
    from crl_sb3.world_model.dyna_counts import WorldModelSpec


@dataclass(frozen=True)
class RunSpec:
    """One training run.

    :param method: a preset (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``); ignored with ``schedule``.
    :param seed: the run's seed.
    :param prior: a [`Prior`][crl_sb3.priors.Prior] (18 action indices, -1 = none, or a
        ``CausalPrior``); needed when w_DAG > 0.
    :param learning_rate: alpha (paper 0.05).
    :param gamma: discount (paper 0.95).
    :param epochs: training epochs (paper 1500).
    :param episodes_per_epoch: episodes per epoch (paper 30).
    :param eval_episodes: evaluation episodes per epoch and mode (0: none).
    :param eval_epochs: evaluate only the first ``eval_epochs`` epochs (``None``: every epoch); the
        later epochs' evaluation is NaN. Training does not depend on it (the evaluation draws from
        its own stream), nor do the evaluated epochs' values; the final evaluation, drawn from the
        same stream after the last evaluated epoch, does (statistically the same).
    :param final_episodes: episodes per mode of a final evaluation after training (0: none).
    :param persona: the patient persona.
    :param reward: reward-term overrides.
    :param rule: the GiveChoice rule (``None``: off).
    :param bootstrap: ``"forced"`` or ``"max"`` (as ``QLearning``).
    :param planning_steps: Dyna's model updates per real step (``None``: the method's, 10 for
        ``dyna`` and 0 for the others); the engine's twin of [`DynaQ`][crl_sb3.dyna.DynaQ].
    :param world_model: what Dyna refits at the end of every epoch on the run's own transitions:
        ``"unfactored"``, a causal graph or a ``CausalWorldModel`` (its graph, ``alpha``, ``min_count``).
    """

    method: str = "rl"
    seed: int = 0
    prior: Prior = None
    learning_rate: float = 0.05
    gamma: float = 0.95
    epochs: int = 1500
    episodes_per_epoch: int = 30
    eval_episodes: int = 30
    eval_epochs: int | None = None
    final_episodes: int = 0
    persona: str = "default"
    reward: RewardConfig | None = None
    rule: GiveChoiceRule | None = DEFAULT_RULE
    bootstrap: Literal["forced", "max"] = "forced"
    schedule: WeightSchedule | None = None
    n_triggers: int = 15
    max_rounds: int = 50
    planning_steps: int | None = None
    world_model: WorldModelSpec = "unfactored"

    def resolved_schedule(self) -> WeightSchedule:
        return self.schedule if self.schedule is not None else get_method(self.method).schedule

    def resolved_planning_steps(self) -> int:
        """Dyna's planning updates per step: the spec's, else the method's (0 with an explicit schedule)."""
        if self.planning_steps is not None:
            return int(self.planning_steps)
        return 0 if self.schedule is not None else get_method(self.method).planning_steps


@dataclass
class BatchResult:
    """What [`run`][] returns.

    :param q_tables: final Q-tables, ``(runs, 18, 7)``.
    :param evaluation: ``(runs, epochs, 2 modes, 7 metrics)`` (see [`MODES`][crl_sb3.envs.metrics.MODES],
        [`METRICS`][crl_sb3.envs.metrics.METRICS]).
    :param steps: training steps per run.
    :param final: ``(runs, 2 modes, 7 metrics)``, the final evaluation (zeros without one).
    :param greedy: ``(runs, epochs, 18)``, the greedy robot action per state at the end of each
        epoch (the policy each epoch's evaluation runs); [`crl_sb3.engine.exact`][] values it exactly.
    """

    specs: list[RunSpec]
    q_tables: np.ndarray
    evaluation: np.ndarray
    steps: np.ndarray
    final: np.ndarray
    greedy: np.ndarray
    seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def metric(self, name: str, mode: str = "rl_only") -> np.ndarray:
        """``(runs, epochs)`` curve of one metric in one mode."""
        return self.evaluation[:, :, MODES.index(mode), METRICS.index(name)]


def check_counts(
    spec: Any,
    where: str,
    positive: Sequence[str] = ("epochs", "episodes_per_epoch", "n_triggers", "max_rounds"),
    non_negative: Sequence[str] = ("eval_episodes", "final_episodes"),
) -> None:
    """The integer fields of a run spec (the tabular engine's or the DQN engine's), or a clear error."""
    for names, minimum in ((positive, 1), (non_negative, 0)):
        for name in names:
            v = getattr(spec, name)
            if not is_int(v) or v < minimum:
                bound = "a positive integer" if minimum == 1 else "an integer >= 0"
                raise ValueError(f"{where}: {name} must be {bound}, got {v!r}")


def _validate(specs: Sequence[RunSpec]) -> None:
    if len(specs) == 0:
        raise ValueError("no runs given")
    for i, spec in enumerate(specs):
        where = f"run {i} ({spec.method}, seed {spec.seed})"
        if not isinstance(spec, RunSpec):
            raise TypeError(f"run {i}: expected a RunSpec, got {type(spec).__name__}")
        schedule = spec.resolved_schedule()  # raises on an unknown method
        check_counts(spec, where)
        if spec.eval_epochs is not None:
            e = spec.eval_epochs
            if not is_int(e) or e < 0:
                raise ValueError(f"{where}: eval_epochs must be None or an integer >= 0, got {e!r}")
        if not (0 < spec.learning_rate <= 1) or not math.isfinite(spec.learning_rate):
            raise ValueError(f"{where}: learning_rate must be in (0, 1], got {spec.learning_rate!r}")
        if not (0 <= spec.gamma <= 1):
            raise ValueError(f"{where}: gamma must be in [0, 1], got {spec.gamma!r}")
        if spec.bootstrap not in ("forced", "max"):
            raise ValueError(f"{where}: bootstrap must be 'forced' or 'max', got {spec.bootstrap!r}")
        k = spec.planning_steps
        if k is not None and (not is_int(k) or k < 0):
            raise ValueError(f"{where}: planning_steps must be None or an integer >= 0, got {k!r}")
        require_prior(schedule, spec.prior, where)
        prior_actions(spec.prior)  # validates it


def run(specs: Sequence[RunSpec], n_threads: int | None = None) -> BatchResult:
    """Train and evaluate every run (validated before any work starts).

    :param specs: the runs.
    :param n_threads: numba threads (default: all cores); results do not depend on it.
    """
    import numba  # the engine extra: imported when a batch runs, not with crl_sb3.engine

    from crl_sb3.engine import tabular_kernels as kernels

    specs = list(specs)
    _validate(specs)
    epochs = {s.epochs for s in specs}
    if len(epochs) != 1:
        raise ValueError(f"all runs of a batch need the same number of epochs, got {sorted(epochs)}")
    n_epochs = epochs.pop()
    models, sessions = session_models(specs)
    runs = tabular_runs(specs, models)
    n = len(specs)
    out = TabularOutputs(
        q=np.zeros((n, N_STATES, N_ACTIONS)),
        evaluation=np.zeros((n, n_epochs, len(MODES), len(METRICS))),
        steps=np.zeros(n, dtype=np.int64),
        final=np.zeros((n, len(MODES), len(METRICS))),
        greedy=np.zeros((n, n_epochs, N_STATES), dtype=np.int8),
    )
    # runs that plan and runs that do not run through separate compiled variants (a run's results
    # depend on its own row only): the runs without Dyna do not pay for its branches
    plans = np.array([s.resolved_planning_steps() > 0 for s in specs])
    planners = np.flatnonzero(plans)
    others = np.flatnonzero(~plans)
    previous = numba.get_num_threads()
    available = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009  (not in numba's stubs)
    numba.set_num_threads(min(n_threads or available, available))
    start = time.perf_counter()
    try:
        if len(others) == n:
            kernels.run_batch(sessions, runs, out)
        elif len(planners) == n:
            kernels.run_batch_dyna(sessions, runs, dyna_arrays(specs), out)
        else:
            part = _rows(out, others)
            kernels.run_batch(sessions, _rows(runs, others), part)
            _scatter(out, others, part)
            part = _rows(out, planners)
            kernels.run_batch_dyna(sessions, _rows(runs, planners), dyna_arrays([specs[i] for i in planners]), part)
            _scatter(out, planners, part)
    finally:
        numba.set_num_threads(previous)
    seconds = time.perf_counter() - start
    for i, s in enumerate(specs):
        if s.eval_episodes > 0 and s.eval_epochs is not None and s.eval_epochs < n_epochs:
            out.evaluation[i, s.eval_epochs :] = np.nan  # not evaluated
    return BatchResult(specs, out.q, out.evaluation, out.steps, out.final, out.greedy, seconds, {"threads": n_threads})


Rows = TypeVar("Rows", TabularRuns, TabularOutputs)


def _rows(bundle: Rows, rows: np.ndarray) -> Rows:
    """The bundle's runs ``rows`` (contiguous copies)."""
    return type(bundle)(*(np.ascontiguousarray(a[rows]) for a in bundle))


def _scatter(out: TabularOutputs, rows: np.ndarray, part: TabularOutputs) -> None:
    """Write the results of the runs ``rows`` (``part``) into ``out``."""
    for whole, some in zip(out, part):
        whole[rows] = some
