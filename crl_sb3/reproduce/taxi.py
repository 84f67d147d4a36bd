"""The Taxi-v4 experiment of the factored world model: fit on random-policy data, plan, score in the true MDP.

[`taxi_graph`][] is Taxi's true factor graph, [`true_arrays`][] reads a toy-text env's true MDP
from ``env.unwrapped.P``, and [`taxi_experiment`][] puts them together with
[`FactoredWorldModel`][crl_sb3.world_model.factored_model.FactoredWorldModel] and
``crl_sb3.mdp``: how much of the optimum a plan on a model fitted from random-policy data
recovers, with the true factor graph and without one (``experiments/taxi_world_model.py`` prints
the table of ``docs/world-model.md``).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from crl_sb3.causal.factored import taxi_factors
from crl_sb3.causal.factored_collection import collect_factored_transitions
from crl_sb3.mdp import MDPArrays, optimal_value, random_value, value_in
from crl_sb3.world_model.factored_model import REWARD, FactoredWorldModel, Graph

#: Taxi's time limit (``gym.make("Taxi-v4").spec.max_episode_steps``).
TAXI_HORIZON = 200


def taxi_graph(rainy: bool = False) -> dict[str, tuple[str, ...]]:
    """Taxi's true factor graph, read from ``gymnasium/envs/toy_text/taxi.py``, as ``child -> parents``.

    Dry (the default, ``is_rainy=False``):

    * ``taxi_row_t1 <- A_t, taxi_row_t``: south and north clamp at the grid's edge, no wall
      stops them;
    * ``taxi_col_t1 <- A_t, taxi_col_t, taxi_row_t``: east and west stop at the walls, which
      depend on the row;
    * ``passenger_location_t1 <- A_t, passenger_location_t, taxi_row_t, taxi_col_t``: a pickup
      succeeds where the taxi is at the waiting passenger; a drop-off with the passenger aboard at
      one of the four locations leaves them at that location's index -- the destination's when it
      is the destination, so the destination is not a parent;
    * ``destination_t1 <- destination_t``: it never changes;
    * ``Reward <- A_t, passenger_location_t, destination_t, passenger_location_t1``: +20 for a
      drop-off that moves the passenger from the taxi (4) to the destination, -10 for a pickup or
      a drop-off that leaves the passenger where they were (an illegal one), -1 otherwise. The
      same configuration decides the termination (the delivery).

    :param rainy: ``gym.make("Taxi-v4", is_rainy=True)``: a possible move goes ahead with
        probability 0.8 and slips sideways with 0.1 each (stopped by walls, so the row's outcome
        depends on the column too). The row and the column then move together -- a slip changes
        the other coordinate than the intended move -- so ``taxi_col_t1`` also depends on
        ``taxi_row_t1``: ``taxi_row_t1 <- A_t, taxi_row_t, taxi_col_t`` and ``taxi_col_t1 <- A_t,
        taxi_col_t, taxi_row_t, taxi_row_t1``; the rest as dry. (``fickle_passenger``, which
        changes the destination, is not covered.)
    """
    graph = {
        "taxi_row_t1": ("A_t", "taxi_row_t"),
        "taxi_col_t1": ("A_t", "taxi_col_t", "taxi_row_t"),
        "passenger_location_t1": ("A_t", "passenger_location_t", "taxi_row_t", "taxi_col_t"),
        "destination_t1": ("destination_t",),
        REWARD: ("A_t", "passenger_location_t", "destination_t", "passenger_location_t1"),
    }
    if rainy:
        graph["taxi_row_t1"] = ("A_t", "taxi_row_t", "taxi_col_t")
        graph["taxi_col_t1"] = ("A_t", "taxi_col_t", "taxi_row_t", "taxi_row_t1")
    return graph


def true_arrays(env: Any) -> MDPArrays:  # a toy-text env: P and n are not in gym.Env's type
    """A toy-text env's true MDP from ``env.unwrapped.P`` (per state and action, a list of
    ``(prob, next_state, reward, terminated)``) and ``env.unwrapped.initial_state_distrib``.

    Outcomes that reach the same next state are merged: their probabilities add, the reward and
    the termination are their probability-weighted means.

    :param env: a Gymnasium toy-text env (Taxi, FrozenLake, CliffWalking), wrapped or not.
    :raises ValueError: an env without a tabular model.
    """
    inner = getattr(env, "unwrapped", env)
    table = getattr(inner, "P", None)
    if not isinstance(table, Mapping):
        raise ValueError(f"{type(inner).__name__} has no tabular model env.unwrapped.P")
    S, A = int(env.observation_space.n), int(env.action_space.n)
    P, R, T = np.zeros((S, A, S)), np.zeros((S, A, S)), np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            for prob, nxt, reward, done in table[s][a]:
                P[s, a, nxt] += prob
                R[s, a, nxt] += prob * reward
                T[s, a, nxt] += prob * float(done)
    reached = P > 0
    R[reached] /= P[reached]
    T[reached] /= P[reached]
    initial = np.asarray(getattr(inner, "initial_state_distrib", np.full(S, 1.0 / S)), dtype=float)
    return MDPArrays(P, R, T, initial)


def taxi_action_mask(env: Any) -> np.ndarray:  # Taxi: action_mask is not in gym.Env's type
    """Taxi's own action mask of every state (``env.unwrapped.action_mask``), ``(S, 6)`` booleans."""
    inner = env.unwrapped
    return np.array([inner.action_mask(s) for s in range(int(env.observation_space.n))], dtype=bool)


def taxi_experiment(
    sizes: Sequence[int] = (2_000, 5_000, 10_000, 20_000, 50_000),
    seeds: Iterable[int] = range(5),
    graphs: Sequence[str] | Mapping[str, Graph] = ("truth", "unfactored"),
    alpha: float | Sequence[float] = 1.0,
    min_count: int = 5,
    env_mask: bool = True,
    rainy: bool = False,
    env_id: str = "Taxi-v4",
) -> pd.DataFrame:
    """Fit and plan on Taxi from random-policy data: the plan's exact value in the true Taxi against J*.

    For each seed, ``collect_factored_transitions(env, taxi_factors(env), steps=max(sizes),
    seed=seed, env_mask=env_mask)``; each size fits a [`FactoredWorldModel`][] on the first
    ``size`` rows per graph and alpha, plans over the time limit and scores the plan in the true
    MDP ([`true_arrays`][], ``crl_sb3.mdp.value_in``) from the env's initial distribution.

    :param sizes: dataset sizes (rows, prefixes of one collection per seed).
    :param seeds: collection seeds.
    :param graphs: ``"truth"`` ([`taxi_graph`][]) and ``"unfactored"`` by name, or a mapping
        name -> graph.
    :param alpha: the models' smoothing, or several (one row each).
    :param min_count: the models' backoff threshold.
    :param env_mask: collect with Taxi's action mask (the default of
        [`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]):
        the uniform policy draws among the actions that change the state, so the data never shows
        an illegal pickup or drop-off or a move into a wall, and the plans choose among the
        masked actions too (the mask Taxi gives in ``info["action_mask"]``; a plan over all six
        would take the actions the model has never seen). ``J_random`` is then the masked random
        policy's value. ``False``: all six actions, in the data and the plans.
    :param rainy: ``is_rainy=True`` (stochastic moves; "truth" is ``taxi_graph(rainy=True)``).
    :param env_id: the Taxi version Gymnasium registers.
    :return: one row per graph, alpha, size and seed: ``graph, alpha, size, seed, J`` (the plan's
        exact value in the true Taxi), ``J_model`` (its value in the model), ``J_star, J_random,
        score`` (``(J - J_random) / (J_star - J_random)``), ``terminations`` (deliveries in the
        data), ``backoffs`` (transition cells backed off), ``fit_seconds, plan_seconds,
        collect_seconds``.
    """
    kwargs: dict[str, bool] = {"is_rainy": True} if rainy else {}
    env = gym.make(env_id, **kwargs)
    factors = taxi_factors(env)
    horizon = int(env.spec.max_episode_steps) if env.spec and env.spec.max_episode_steps else TAXI_HORIZON
    true = true_arrays(env)
    allowed = taxi_action_mask(env) if env_mask else None
    j_star = optimal_value(true.transitions, true.rewards, true.terminal, true.initial, horizon)
    j_random = random_value(true.transitions, true.rewards, true.terminal, true.initial, horizon, allowed)
    named: dict[str, Graph] = {}
    if isinstance(graphs, Mapping):
        named.update(graphs)
    else:
        for name in graphs:
            named[name] = taxi_graph(rainy) if name == "truth" else name
    alphas = [float(alpha)] if isinstance(alpha, (int, float)) else [float(a) for a in alpha]
    steps = sorted(int(n) for n in sizes)
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        data = collect_factored_transitions(
            gym.make(env_id, **kwargs), factors, steps=steps[-1], seed=int(seed), env_mask=env_mask
        )
        collect = time.perf_counter() - t0
        for size in steps:
            part = data.iloc[:size]
            for name, graph in named.items():
                for a in alphas:
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():  # thin cells back off: the row counts them
                        warnings.simplefilter("ignore", UserWarning)
                        model = FactoredWorldModel(factors, graph, a, min_count, horizon).fit(part)
                    t1 = time.perf_counter()
                    plan = model.plan(horizon, true.initial, allowed)
                    t2 = time.perf_counter()
                    j = value_in(true.transitions, true.rewards, true.terminal, plan.policy, true.initial)
                    rows.append({
                        "graph": name, "alpha": a, "size": size, "seed": int(seed), "J": j, "J_model": plan.value,
                        "J_star": j_star, "J_random": j_random, "score": (j - j_random) / (j_star - j_random),
                        "terminations": model.n_terminations_, "backoffs": len(model.backoffs_),
                        "fit_seconds": t1 - t0, "plan_seconds": t2 - t1, "collect_seconds": collect,
                    })  # fmt: skip
    return pd.DataFrame(rows)


def summarize_experiment(results: pd.DataFrame) -> pd.DataFrame:
    """Per graph, alpha and size of a [`taxi_experiment`][]: the normalized score's mean, min, max
    and IQM (the mean of the middle half) over the seeds, the mean J, and the mean fit + plan seconds."""

    from scipy import stats  # the causal extra

    def iqm(x: pd.Series) -> float:  # rliable's (and crl_sb3.reproduce.stats'): the 25% trimmed mean
        return float(stats.trim_mean(x.to_numpy(), 0.25))

    keys = [k for k in ("graph", "alpha", "size") if k in results]
    grouped = results.assign(seconds=results["fit_seconds"] + results["plan_seconds"]).groupby(keys)
    return grouped.agg(
        seeds=("seed", "count"),
        score_mean=("score", "mean"),
        score_min=("score", "min"),
        score_max=("score", "max"),
        score_iqm=("score", iqm),
        J_mean=("J", "mean"),
        seconds=("seconds", "mean"),
    ).reset_index()


__all__ = [
    "TAXI_HORIZON",
    "summarize_experiment",
    "taxi_action_mask",
    "taxi_experiment",
    "taxi_graph",
    "true_arrays",
]
