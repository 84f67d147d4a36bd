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
from typing import Any, Literal

import numpy as np

from crl_sb3.common.methods import get_method
from crl_sb3.common.prior import Prior, prior_actions, require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, IS_CONFUSED, IS_NEG, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES


@dataclass(frozen=True)
class RunSpec:
    """One training run.

    :param method: a preset (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``); ignored with ``schedule``.
    :param seed: the run's seed.
    :param prior: a [`Prior`][crl_sb3.common.prior.Prior] (18 action indices, -1 = none, or a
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
    world_model: Any = "unfactored"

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
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
                bound = "a positive integer" if minimum == 1 else "an integer >= 0"
                raise ValueError(f"{where}: {name} must be {bound}, got {v!r}")


ModelArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def compile_models(specs: Sequence[Any]) -> tuple[dict[tuple[str, RewardConfig], int], ModelArrays]:
    """One compiled session model per distinct (persona, reward) of ``specs``: the index of each and
    the kernels' arrays ``cum (models, 18, 6, 18)``, ``choice_cum (models, 18, 3)``, ``reward
    (models, 18, 7)`` and ``events (models, 3)`` (delta, lambda_stop, lambda_goal)."""
    models: dict[tuple[str, RewardConfig], int] = {}
    for s in specs:
        models.setdefault((s.persona, s.reward or RewardConfig()), len(models))
    cum = np.zeros((len(models), N_STATES, N_ROBOT_ACTIONS, N_STATES))
    choice_cum = np.zeros((len(models), N_STATES, 3))
    reward = np.zeros((len(models), N_STATES, N_ACTIONS))
    events = np.zeros((len(models), 3))
    for (persona, rc), k in models.items():
        cum[k], choice_cum[k] = make_patient(persona).cumulative_tables()
        reward[k] = rc.state_table()
        events[k] = (rc.delta, rc.lambda_stop, rc.lambda_goal)
    return models, (cum, choice_cum, reward, events)


def prior_tables(specs: Sequence[Any]) -> np.ndarray:
    """``(runs, 18)``: each run's prior action per state (-1: no suggestion, in every state without a prior)."""
    no_prior = np.full(N_STATES, -1, dtype=np.int64)
    return np.stack([no_prior if s.prior is None else prior_actions(s.prior) for s in specs])


def dyna_arrays(specs: Sequence[RunSpec]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' form of each Dyna run's world model (zeros for the others): ``graphs (runs, 5, 6)``,
    ``settings (runs, 3)``, and the cells' codes, the variables' sizes and the GiveChoice fallback."""
    from crl_sb3.engine import dyna_kernels as dk

    n = len(specs)
    graphs = np.full((n, 5, dk.MAX_PARENTS), -1, dtype=np.int64)
    settings = np.zeros((n, 3))
    codes: np.ndarray = np.zeros((len(dk.VARIABLES), N_STATES * N_ROBOT_ACTIONS * N_STATES), dtype=np.int64)
    fallback = np.full((N_STATES, 3), 1.0 / 3.0)
    planners = [i for i, s in enumerate(specs) if s.resolved_planning_steps() > 0]
    if planners:  # the causal extra: only when a run plans
        from crl_sb3.causal.dyna_model import UNIFORM_GIVE_CHOICE, template
        from crl_sb3.causal.world_model import cell_codes

        cells = cell_codes()
        codes = np.stack([cells[v] for v in dk.VARIABLES])
        fallback = UNIFORM_GIVE_CHOICE.copy()
        for i in planners:
            model = template(specs[i].world_model, specs[i].reward or RewardConfig())
            parents = model.parents_of()
            graphs[i, 4, :] = 0
            for j, (child, ps) in enumerate(parents.items()):
                graphs[i, 0, j] = dk.VARIABLES.index(child)
                graphs[i, 1 + j, : len(ps)] = [dk.VARIABLES.index(p) for p in ps]
                graphs[i, 4, j] = len(ps)
            settings[i] = (float(model.alpha), float(model.min_count), len(parents))
    return graphs, settings, codes, dk.SIZES.copy(), fallback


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
            if isinstance(e, bool) or not isinstance(e, (int, np.integer)) or e < 0:
                raise ValueError(f"{where}: eval_epochs must be None or an integer >= 0, got {e!r}")
        if not (0 < spec.learning_rate <= 1) or not math.isfinite(spec.learning_rate):
            raise ValueError(f"{where}: learning_rate must be in (0, 1], got {spec.learning_rate!r}")
        if not (0 <= spec.gamma <= 1):
            raise ValueError(f"{where}: gamma must be in [0, 1], got {spec.gamma!r}")
        if spec.bootstrap not in ("forced", "max"):
            raise ValueError(f"{where}: bootstrap must be 'forced' or 'max', got {spec.bootstrap!r}")
        k = spec.planning_steps
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0):
            raise ValueError(f"{where}: planning_steps must be None or an integer >= 0, got {k!r}")
        require_prior(schedule, spec.prior, where)
        prior_actions(spec.prior)  # validates it


def run(specs: Sequence[RunSpec], n_threads: int | None = None) -> BatchResult:
    """Train and evaluate every run (validated before any work starts).

    :param specs: the runs.
    :param n_threads: numba threads (default: all cores); results do not depend on it.
    """
    import numba  # the engine extra: imported when a batch runs, not with crl_sb3.engine

    from crl_sb3.engine import kernels

    specs = list(specs)
    _validate(specs)
    epochs = {s.epochs for s in specs}
    if len(epochs) != 1:
        raise ValueError(f"all runs of a batch need the same number of epochs, got {sorted(epochs)}")
    n_epochs = epochs.pop()
    models, (cum, choice_cum, reward, events) = compile_models(specs)
    n = len(specs)
    priors = prior_tables(specs)
    schedules = np.array(
        [[sc.w_rl_start, sc.w_dag_start, sc.w_rl_end, sc.w_dag_end] for sc in (s.resolved_schedule() for s in specs)],
        dtype=float,
    )
    hyper = np.array([[s.learning_rate, s.gamma] for s in specs], dtype=float)
    ints = np.array(
        [
            [
                s.epochs,
                s.episodes_per_epoch,
                s.eval_episodes,
                0 if s.rule is None or s.rule.k_neg is None else s.rule.k_neg,
                0 if s.rule is None or s.rule.k_conf is None else s.rule.k_conf,
                s.max_rounds,
                s.n_triggers,
                1 if s.bootstrap == "forced" else 0,
                models[(s.persona, s.reward or RewardConfig())],
                s.final_episodes,
                s.epochs if s.eval_epochs is None else min(s.eval_epochs, s.epochs),
                s.resolved_planning_steps(),
            ]
            for s in specs
        ],
        dtype=np.int64,
    )
    dyna_graphs, dyna_settings, codes, sizes, fallback = dyna_arrays(specs)
    seeds = np.stack([np.random.SeedSequence(int(s.seed)).generate_state(2, dtype=np.uint64) for s in specs])
    q_out = np.zeros((n, N_STATES, N_ACTIONS))
    eval_out = np.zeros((n, n_epochs, len(MODES), len(METRICS)))
    steps_out = np.zeros(n, dtype=np.int64)
    final_out = np.zeros((n, len(MODES), len(METRICS)))
    greedy_out = np.zeros((n, n_epochs, N_STATES), dtype=np.int8)
    is_neg = IS_NEG.astype(np.bool_)  # the rule's conditions, for the kernels' twin of next_streaks
    is_conf = IS_CONFUSED.astype(np.bool_)
    previous = numba.get_num_threads()
    available = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009  (not in numba's stubs)
    numba.set_num_threads(min(n_threads or available, available))
    start = time.perf_counter()
    try:
        kernels.run_batch(
            cum,
            choice_cum,
            reward,
            is_neg,
            is_conf,
            events,
            priors,
            schedules,
            hyper,
            ints,
            seeds,
            q_out,
            eval_out,
            steps_out,
            final_out,
            greedy_out,
            dyna_graphs,
            dyna_settings,
            codes,
            sizes,
            fallback,
        )
    finally:
        numba.set_num_threads(previous)
    seconds = time.perf_counter() - start
    for i, s in enumerate(specs):
        if s.eval_episodes > 0 and s.eval_epochs is not None and s.eval_epochs < n_epochs:
            eval_out[i, s.eval_epochs :] = np.nan  # not evaluated
    return BatchResult(specs, q_out, eval_out, steps_out, final_out, greedy_out, seconds, {"threads": n_threads})
