"""Exact evaluation of the policies a training run produces, from the session model.

The engine's evaluation plays 30 episodes per epoch and mode (the paper's protocol); the returns
are bimodal (the -200 stop penalty), so one evaluation's standard error is about 10. But every
policy the engine produces is known -- each epoch's greedy action per state, and in the
strategy-consistent mode the routing weights of that epoch -- and the session model is ours, so
its value can be computed with no sampling at all:

* [`ExactEvaluator.values`][]: expected return and length, stop probability, the share of
  sessions of at least 40 rounds and the rule's override rate, for any stationary policy;
* [`ExactEvaluator.shares`][]: the shares of returns > 150 and < 50, from the exact return
  distribution on the reward lattice (about a second per policy: used for final policies);
* [`exact_curves`][] / [`exact_final`][]: the per-epoch curves and the final values of a
  [`BatchResult`][crl_sb3.engine.BatchResult], in the [`METRICS`][crl_sb3.envs.metrics.METRICS]
  layout of its Monte-Carlo evaluation.

The compiled propagation is [`crl_sb3.mdp.compiled`][]; what is the engine's here is the policies
of a run, their caching and the metrics layout. Most epochs repeat an earlier policy (the greedy
table flips between a few near-ties), so values are cached per distinct policy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from crl_sb3.envs.metrics import HIGH_RETURN, LONG_EPISODE, LOW_RETURN, METRICS, MODES
from crl_sb3.envs.patient import PatientModel, make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, IS_CONFUSED, IS_NEG, GiveChoiceRule
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES
from crl_sb3.mdp import compiled_layout as cols
from crl_sb3.mdp.compiled_layout import compiled_episode, share_layout

if TYPE_CHECKING:
    from crl_sb3.engine.dqn.spec import DQNBatchResult, DQNRunSpec
    from crl_sb3.engine.tabular_run import BatchResult, RunSpec

#: a run of either engine, as the exact evaluation reads it (its session model, prior and schedule)
EngineSpec: TypeAlias = "RunSpec | DQNRunSpec"
#: a batch of either engine (its ``specs`` and ``greedy`` actions)
EngineBatch: TypeAlias = "BatchResult | DQNBatchResult"
#: what fixes a run's session model: persona, reward, rule, triggers, round cap
ModelKey: TypeAlias = tuple[str, RewardConfig, GiveChoiceRule | None, int, int]

#: The metrics [`exact_curves`][] fills per epoch; the return shares are left NaN there (their
#: exact distribution costs about a second per policy) and filled for final policies.
CURVE_METRICS: tuple[str, ...] = (
    "mean_return",
    "mean_length",
    "share_length_ge_40",
    "override_rate",
    "early_stop_rate",
)
SHARE_METRICS: tuple[str, ...] = ("share_return_gt_150", "share_return_lt_50")
#: Lattice units tried for the rewards, coarsest first (the paper's rewards sit on 0.05).
LATTICE_UNITS: tuple[float, ...] = (1.0, 0.5, 0.25, 0.05, 0.01, 0.005, 0.001)
#: Largest error allowed for the shares' trigger-free shortcut (see [`crl_sb3.mdp.compiled`][]).
SHARE_TOLERANCE = 1e-9


def greedy_policies(actions: np.ndarray) -> np.ndarray:
    """One-hot action probabilities ``(..., 18, 7)`` of greedy actions ``(..., 18)``."""
    actions = np.asarray(actions)
    if actions.shape[-1:] != (N_STATES,) or actions.min(initial=0) < 0 or actions.max(initial=0) >= N_ACTIONS:
        raise ValueError(f"greedy actions must have shape (..., 18) with entries in 0..6, got {actions.shape}")
    return np.eye(N_ACTIONS)[actions]


def strategy_policy(greedy: np.ndarray, prior: np.ndarray, w_rl: float, w_dag: float) -> np.ndarray:
    """The routed policy of the strategy-consistent mode as probabilities ``(18, 7)``.

    The router's branches: the learner's greedy action with ``w_rl``; the prior's action with
    ``w_dag`` (the greedy action where the prior is silent, -1); a uniform robot action otherwise.
    """
    greedy = np.asarray(greedy, dtype=np.int64)
    prior = np.asarray(prior, dtype=np.int64)
    if not (0 <= w_rl <= 1 and 0 <= w_dag <= 1 and w_rl + w_dag <= 1 + 1e-12):
        raise ValueError(f"routing weights must be in [0, 1] with w_rl + w_dag <= 1, got {w_rl}, {w_dag}")
    rows = np.arange(N_STATES)
    pi = np.zeros((N_STATES, N_ACTIONS))
    pi[:, :N_ROBOT_ACTIONS] = max(0.0, 1.0 - w_rl - w_dag) / N_ROBOT_ACTIONS
    pi[rows, greedy] += w_rl
    guided = np.where(prior >= 0, prior, greedy)
    pi[rows, guided] += w_dag
    return pi


def lattice_unit(values: np.ndarray) -> float | None:
    """The coarsest of [`LATTICE_UNITS`][] every value is a multiple of (``None``: none is)."""
    values = np.asarray(values, dtype=float)
    for unit in LATTICE_UNITS:
        scaled = values / unit
        if np.all(np.abs(scaled - np.round(scaled)) < 1e-9):
            return unit
    return None


@dataclass
class ExactValues:
    """Exact values of ``P`` policies.

    :param metrics: ``(P, 7)`` in [`METRICS`][crl_sb3.envs.metrics.METRICS] order (the return
        shares NaN unless asked for).
    :param p_goal: probability that the session completes.
    :param p_exhausted: probability that the patient asks for a trigger after the last one.
    :param visits: expected visits per state at decision time, ``(P, 18)``.
    :param share_error: bound on the shares' error (0 where computed with the trigger count).
    :param length_var: variance of the session length.
    :param return_var: variance of the return (NaN unless the shares were computed).
    """

    metrics: np.ndarray
    p_goal: np.ndarray
    p_exhausted: np.ndarray
    visits: np.ndarray
    share_error: np.ndarray
    length_var: np.ndarray
    return_var: np.ndarray


class ExactEvaluator:
    """Values stationary policies exactly on one session model, caching each distinct policy.

    :param persona: a persona name or anything ``make_patient`` takes.
    :param reward: reward terms (default: the paper's).
    :param rule: the GiveChoice rule (``None``: off).
    :param n_triggers: memory triggers per session.
    :param max_rounds: the round cap.
    """

    def __init__(
        self,
        persona: str | PatientModel = "default",
        reward: RewardConfig | None = None,
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        n_triggers: int = 15,
        max_rounds: int = 50,
    ) -> None:
        self.model = SessionModel(make_patient(persona), reward, SessionRules(n_triggers, max_rounds, rule))
        self._episode = compiled_episode(self.model.arrays)
        self._layout = share_layout(self._episode)
        self._values: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._shares: dict[bytes, tuple[float, float, float, float, float]] = {}
        everything = np.concatenate([self.model.table.ravel(), self._episode.events, [HIGH_RETURN, LOW_RETURN]])
        self.unit = lattice_unit(everything)

    @staticmethod
    def _check(policies: np.ndarray) -> np.ndarray:
        pis = np.ascontiguousarray(policies, dtype=float)
        if pis.ndim != 3 or pis.shape[1:] != (N_STATES, N_ACTIONS):
            raise ValueError(f"policies must have shape (P, 18, 7), got {pis.shape}")
        if not np.all(np.isfinite(pis)) or np.any(pis < 0) or np.any(np.abs(pis.sum(axis=-1) - 1) > 1e-9):
            raise ValueError("policy rows must be probability distributions over the 7 actions")
        return pis

    def values(self, policies: np.ndarray, shares: bool = False) -> ExactValues:
        """Exact values of ``policies`` ``(P, 18, 7)``; ``shares`` adds the return shares.

        :param policies: action probabilities per state; the rule overrides them where it fires.
        :param shares: also compute the shares of returns > 150 and < 50 (slow: ~1 s per policy).
        """
        from crl_sb3.mdp import compiled as k  # numba: the engine extra

        pis = self._check(policies)
        keys = [p.tobytes() for p in pis]
        missing = [key for key in dict.fromkeys(keys) if key not in self._values]
        if missing:
            batch = np.stack([np.frombuffer(key).reshape(N_STATES, N_ACTIONS) for key in missing])
            out = np.zeros((len(batch), cols.N_VALUES))
            visits = np.zeros((len(batch), N_STATES))
            k.session_values(self._episode, batch, self.model.rules.n_triggers, LONG_EPISODE, out, visits)
            for key, row, v in zip(missing, out, visits):
                self._values[key] = (row, v)
        rows = np.stack([self._values[key][0] for key in keys])
        metrics = np.full((len(keys), len(METRICS)), np.nan)
        metrics[:, METRICS.index("mean_return")] = rows[:, cols.V_RETURN]
        metrics[:, METRICS.index("mean_length")] = rows[:, cols.V_LENGTH]
        metrics[:, METRICS.index("share_length_ge_40")] = rows[:, cols.V_LONG]
        metrics[:, METRICS.index("override_rate")] = rows[:, cols.V_FORCED]
        metrics[:, METRICS.index("early_stop_rate")] = rows[:, cols.V_STOP]
        error: np.ndarray = np.zeros(len(keys))
        return_var: np.ndarray = np.full(len(keys), np.nan)
        if shares:
            share_rows = self.shares(pis, exhausted=rows[:, cols.V_EXHAUSTED])
            metrics[:, METRICS.index("share_return_gt_150")] = share_rows[:, 0]
            metrics[:, METRICS.index("share_return_lt_50")] = share_rows[:, 1]
            error, return_var = share_rows[:, 2], share_rows[:, 4]
        return ExactValues(
            metrics,
            rows[:, cols.V_GOAL],
            rows[:, cols.V_EXHAUSTED],
            np.stack([self._values[key][1] for key in keys]),
            error,
            rows[:, cols.V_LENGTH2] - rows[:, cols.V_LENGTH] ** 2,
            return_var,
        )

    def shares(self, policies: np.ndarray, exhausted: np.ndarray | None = None) -> np.ndarray:
        """``(P, 5)``: P(return > 150), P(return < 50), a bound on their error, E[return] and
        Var[return] (from the same distribution), per policy.

        Exact on the reward lattice. Where the probability of asking for a trigger after the
        last one is at most [`SHARE_TOLERANCE`][], the trigger count is dropped (the bound is
        that probability); otherwise the count is kept and the bound is 0.
        """
        from crl_sb3.mdp import compiled as k

        if self.unit is None:
            raise ValueError(
                "the return shares need rewards on a lattice (multiples of one of "
                f"{LATTICE_UNITS}); these reward terms are not"
            )
        pis = self._check(policies)
        if exhausted is None:
            exhausted = self.values(pis).p_exhausted
        keys = [p.tobytes() for p in pis]
        unique = {key: i for i, key in enumerate(keys)}
        missing = [key for key in unique if key not in self._shares]
        if missing:
            idx = [unique[key] for key in missing]
            count = np.where(np.asarray(exhausted)[idx] > SHARE_TOLERANCE, self.model.rules.n_triggers, 0)
            unit = self.unit
            episode = self._episode._replace(  # the rewards in lattice units
                table=np.round(self._episode.table / unit).astype(np.int64),
                events=np.round(self._episode.events / unit).astype(np.int64),
            )
            thresholds = np.zeros(2, dtype=np.int64)
            thresholds[cols.HIGH], thresholds[cols.LOW] = round(HIGH_RETURN / unit), round(LOW_RETURN / unit)
            out = np.zeros((len(idx), cols.N_SHARES))
            k.return_shares_many(episode, self._layout, pis[idx], count.astype(np.int64), thresholds, out)
            for key, row, c, i in zip(missing, out, count, idx):
                mean, second = row[cols.S_MEAN] * unit, row[cols.S_SECOND] * unit**2
                bound = 0.0 if c else float(np.asarray(exhausted)[i])
                above, below = float(row[cols.S_ABOVE]), float(row[cols.S_BELOW])
                self._shares[key] = (above, below, bound, float(mean), float(second - mean**2))
        return np.array([self._shares[key] for key in keys])


def _spec_model_key(spec: EngineSpec) -> ModelKey:
    return (spec.persona, spec.reward or RewardConfig(), spec.rule, spec.n_triggers, spec.max_rounds)


def epoch_weights(spec: EngineSpec, epochs: int) -> np.ndarray:
    """``(epochs, 2)``: the routing weights (w_RL, w_DAG) each epoch's evaluation ran with.

    The engine evaluates after each epoch's training, at the schedule's progress then.
    """
    sc = spec.resolved_schedule()
    assert sc.w_rl_end is not None and sc.w_dag_end is not None  # set by WeightSchedule
    progress = (np.arange(1, epochs + 1) * spec.episodes_per_epoch) / (epochs * spec.episodes_per_epoch)
    w_rl = sc.w_rl_start + progress * (sc.w_rl_end - sc.w_rl_start)
    w_dag = sc.w_dag_start + progress * (sc.w_dag_end - sc.w_dag_start)
    return np.stack([w_rl, w_dag], axis=1)


def _evaluators(specs: Sequence[EngineSpec], cache: dict[ModelKey, ExactEvaluator] | None) -> list[ExactEvaluator]:
    cache = {} if cache is None else cache
    out = []
    for spec in specs:
        key = _spec_model_key(spec)
        if key not in cache:
            cache[key] = ExactEvaluator(spec.persona, spec.reward, spec.rule, spec.n_triggers, spec.max_rounds)
        out.append(cache[key])
    return out


def _prior_of(spec: EngineSpec) -> np.ndarray:
    from crl_sb3.priors import prior_actions

    return np.full(N_STATES, -1, dtype=np.int64) if spec.prior is None else prior_actions(spec.prior)


#: The occupancy shares [`ExactCurves.occupancy`][] holds: the expected share of a session's
#: rounds spent in a Neg state and in a confused state (the abstract's "desirable patient states").
OCCUPANCY: tuple[str, ...] = ("occupancy_neg", "occupancy_confused")


def occupancy(visits: np.ndarray) -> np.ndarray:
    """``(..., 2)``: the share of rounds in Neg and in confused states from visits ``(..., 18)``."""
    visits = np.asarray(visits, dtype=float)
    total = visits.sum(axis=-1)
    return np.stack([visits[..., IS_NEG].sum(axis=-1) / total, visits[..., IS_CONFUSED].sum(axis=-1) / total], axis=-1)


@dataclass
class ExactCurves:
    """Exact values of every epoch's policy of a batch, both modes.

    :param metrics: ``(runs, epochs, 2 modes, 7 metrics)``, the layout of ``BatchResult.evaluation``
        (the return shares NaN: see [`CURVE_METRICS`][]).
    :param occupancy: ``(runs, epochs, 2 modes, 2)``, see [`OCCUPANCY`][].
    """

    metrics: np.ndarray
    occupancy: np.ndarray


@dataclass
class ExactFinal:
    """Exact values of each run's final policy, both modes.

    :param metrics: ``(runs, 2 modes, 7 metrics)``; the return shares where asked for (NaN elsewhere).
    :param occupancy: ``(runs, 2 modes, 2)``.
    :param share_error: ``(runs, 2 modes)`` bound on the shares' error (NaN where not computed).
    """

    metrics: np.ndarray
    occupancy: np.ndarray
    share_error: np.ndarray


def run_policies(spec: EngineSpec, greedy: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """``(epochs, 2 modes, 18, 7)``: the policies a run's evaluations ran, per epoch and mode.

    :param spec: the run's [`RunSpec`][crl_sb3.engine.RunSpec] (method, prior, schedule).
    :param greedy: ``(epochs, 18)`` greedy actions.
    :param weights: ``(epochs, 2)`` routing weights (default: [`epoch_weights`][]).
    """
    greedy = np.asarray(greedy)
    weights = epoch_weights(spec, greedy.shape[0]) if weights is None else np.asarray(weights)
    return policy_series(greedy, _prior_of(spec), weights)


def policy_series(greedy: np.ndarray, prior: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``(epochs, 2 modes, 18, 7)``: per epoch, the greedy policy and its routed (strategy) policy.

    :param greedy: ``(epochs, 18)`` greedy actions.
    :param prior: 18 prior actions (-1: none).
    :param weights: ``(epochs, 2)`` routing weights (w_RL, w_DAG) of each epoch's evaluation.
    """
    greedy = np.asarray(greedy)
    epochs = greedy.shape[0]
    out = np.empty((epochs, len(MODES), N_STATES, N_ACTIONS))
    out[:, MODES.index("rl_only")] = greedy_policies(greedy)
    for e in range(epochs):
        out[e, MODES.index("strategy")] = strategy_policy(greedy[e], prior, *weights[e])
    return out


def exact_curves(result: EngineBatch, cache: dict[ModelKey, ExactEvaluator] | None = None) -> ExactCurves:
    """Every epoch's policy of ``result`` (a [`BatchResult`][crl_sb3.engine.BatchResult]) valued exactly.

    :param result: the batch (its ``greedy`` actions and ``specs``).
    :param cache: evaluators to reuse across calls (keyed by the session model).
    """
    greedy = np.asarray(result.greedy)
    runs, epochs = greedy.shape[:2]
    metrics = np.full((runs, epochs, len(MODES), len(METRICS)), np.nan)
    occ = np.zeros((runs, epochs, len(MODES), len(OCCUPANCY)))
    specs: Sequence[EngineSpec] = result.specs
    evaluators = _evaluators(specs, cache)
    for i, spec in enumerate(specs):
        policies = run_policies(spec, greedy[i]).reshape(-1, N_STATES, N_ACTIONS)
        values = evaluators[i].values(policies)
        metrics[i] = values.metrics.reshape(epochs, len(MODES), len(METRICS))
        occ[i] = occupancy(values.visits).reshape(epochs, len(MODES), len(OCCUPANCY))
    return ExactCurves(metrics, occ)


def exact_final(
    result: EngineBatch,
    cache: dict[ModelKey, ExactEvaluator] | None = None,
    shares: bool | np.ndarray = True,
) -> ExactFinal:
    """Exact values of each run's final policy: the last epoch's greedy table (a DQN batch's
    ``final_greedy``), routed in the strategy mode with the schedule's end weights (as the
    engine's final evaluation).

    :param result: the batch (a tabular or a DQN one).
    :param cache: evaluators to reuse.
    :param shares: compute the return shares (about a second per distinct policy) for every run,
        none, or the runs where this boolean array ``(runs,)`` is true.
    """
    # the last epoch's table, or the trained network's where a DQN run took a gradient step after it
    final_greedy = getattr(result, "final_greedy", None)
    greedy = np.asarray(result.greedy)[:, -1:] if final_greedy is None else np.asarray(final_greedy)[:, None]
    runs = greedy.shape[0]
    want = np.broadcast_to(np.asarray(shares, dtype=bool), (runs,))
    metrics = np.full((runs, len(MODES), len(METRICS)), np.nan)
    occ = np.zeros((runs, len(MODES), len(OCCUPANCY)))
    error = np.full((runs, len(MODES)), np.nan)
    specs: Sequence[EngineSpec] = result.specs
    evaluators = _evaluators(specs, cache)
    for i, spec in enumerate(specs):
        sc = spec.resolved_schedule()
        policies = run_policies(spec, greedy[i], np.array([[sc.w_rl_end, sc.w_dag_end]]))[0]
        values = evaluators[i].values(policies, shares=bool(want[i]))
        metrics[i] = values.metrics
        occ[i] = occupancy(values.visits)
        if want[i]:
            error[i] = values.share_error
    return ExactFinal(metrics, occ, error)


__all__ = [
    "CURVE_METRICS",
    "OCCUPANCY",
    "SHARE_METRICS",
    "ExactCurves",
    "ExactEvaluator",
    "ExactFinal",
    "ExactValues",
    "epoch_weights",
    "exact_curves",
    "exact_final",
    "greedy_policies",
    "lattice_unit",
    "occupancy",
    "policy_series",
    "run_policies",
    "strategy_policy",
]
