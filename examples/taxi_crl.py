"""CRL on Gymnasium's Taxi-v4: tabular Q-learning vs CRL with a partial "head for the target" prior.

The prior is domain knowledge on a fifth of the states only (96 of 500): when the taxi stands in the row or
the column of its target (the passenger, or once aboard the destination) with no wall between,
move towards it; on the spot, pick up or drop off; elsewhere, no suggestion (-1). The safety rule
is the env's own mask (``info["action_mask"]``: no move into a wall, no pickup or dropoff where
it does nothing), which ``rule="auto"`` reads.

Every ``--eval-every`` training episodes the greedy policy (over the allowed actions) is
evaluated *exactly* on ``env.unwrapped.P``; the figure is the training episodes until its value
from Taxi's start distribution first reaches 90% of the optimal value (value iteration, same
discount).

    python examples/taxi_crl.py --seeds 5 --episodes 1500
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
from plugin_helpers import ToyTextMDP, greedy_policy, summary
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import crl_sb3
from crl_sb3.common.callbacks import EpisodeBudget
from crl_sb3.common.routing import BRANCHES

GAMMA = 0.99
TARGET = 0.9  # of the optimal value V*(start); V* > 0 on Taxi at this discount
SOUTH, NORTH, EAST, WEST, PICKUP, DROPOFF = range(6)


def taxi_prior(env: gym.Env[Any, Any]) -> np.ndarray:
    """A partial prior: one action per state (-1 = no suggestion), from ``decode`` and the four landmarks.

    :param env: a Taxi env (wrapped or not).
    """
    u: Any = env.unwrapped
    table = np.full(u.observation_space.n, -1, dtype=np.int64)
    for s in range(u.observation_space.n):
        row, col, passenger, destination = u.decode(s)
        if passenger == destination:  # delivered: the episode is over
            continue
        target_row, target_col = u.locs[destination] if passenger == 4 else u.locs[passenger]
        if (row, col) == (target_row, target_col):
            table[s] = DROPOFF if passenger == 4 else PICKUP
        elif col == target_col:  # no wall ever blocks a north/south move
            table[s] = SOUTH if target_row > row else NORTH
        elif row == target_row:
            # desc[1 + row, 2 * c + 2] is the gap east of column c: ":" is open, "|" a wall
            between = range(min(col, target_col), max(col, target_col))
            if all(u.desc[1 + row, 2 * c + 2] == b":" for c in between):
                table[s] = EAST if target_col > col else WEST
    return table


def env_masks(env: gym.Env[Any, Any]) -> np.ndarray:
    """Taxi's action mask of every state, ``(500, 6)`` booleans (what ``info["action_mask"]`` gives)."""
    u: Any = env.unwrapped
    return np.array([u.action_mask(s) for s in range(u.observation_space.n)], dtype=bool)


class ExactEvaluation(BaseCallback):
    """Every ``every`` training episodes, the exact value of the greedy policy from the start distribution.

    :param mdp: the env's model.
    :param masks: the allowed actions per state (the greedy policy is taken among them).
    :param gamma: the discount.
    :param every: training episodes between evaluations.
    :param target: stop training once the value reaches it (``None``: train the whole budget).
    """

    def __init__(self, mdp: ToyTextMDP, masks: np.ndarray, gamma: float, every: int, target: float | None) -> None:
        super().__init__()
        self.mdp, self.masks, self.gamma, self.every, self.target = mdp, masks, gamma, every, target
        self.curve: list[tuple[int, float]] = []  # (training episodes, exact value)

    def value(self) -> float:
        """The exact value of the model's greedy policy now."""
        policy = greedy_policy(self.model.q_table, self.masks)  # type: ignore[attr-defined]
        return float(self.mdp.start @ self.mdp.policy_values(policy, self.gamma))

    def _on_step(self) -> bool:
        done = self.model._episode_num  # type: ignore[attr-defined]
        while (len(self.curve) + 1) * self.every <= done:  # several envs may finish at once
            self.curve.append(((len(self.curve) + 1) * self.every, self.value()))
        return not (self.target is not None and self.curve and self.curve[-1][1] >= self.target)


def make_model(
    method: str, seed: int, episodes: int, prior: Any = None, n_envs: int = 8, wrapper_class: Any = None
) -> crl_sb3.QLearning:
    """The learner of one run: ``QLearning`` on ``n_envs`` Taxis, the env's mask as the safety rule.

    :param method: ``rl``, ``crl_static``, ``crl_dynamic``, ...
    :param seed: seeds the envs, SB3 and the router.
    :param episodes: the episode budget (the dynamic schedule's horizon).
    :param prior: the prior (``None`` for ``rl``).
    :param n_envs: parallel Taxis (the TD updates stay one per transition, in step order).
    :param wrapper_class: a ``gym.Wrapper`` around each env (the tests record the executed actions).
    """
    env = make_vec_env("Taxi-v4", n_envs=n_envs, seed=seed, wrapper_class=wrapper_class)
    return crl_sb3.QLearning(
        "TabularPolicy",
        env,
        method=method,
        prior=prior,
        rule="auto",  # EnvMaskRule(): reads info["action_mask"]
        learning_rate=0.5,
        gamma=GAMMA,
        seed=seed,
        horizon=episodes,  # the dynamic schedule spans the budget, early stop or not
        horizon_unit="episodes",
    )


def run(method: str, seed: int, episodes: int, prior: Any, every: int = 20, stop: bool = True) -> dict[str, Any]:
    """One training run: its exact learning curve and the episodes it took to reach the target.

    :param stop: stop at the target (the figure needs no more; saves time).
    """
    env = gym.make("Taxi-v4")
    mdp = ToyTextMDP(env)
    optimal = float(mdp.start @ mdp.optimal_values(GAMMA))
    model = make_model(method, seed, episodes, prior)
    evaluation = ExactEvaluation(mdp, env_masks(env), GAMMA, every, TARGET * optimal if stop else None)
    model.learn(10**9, callback=[EpisodeBudget(episodes), evaluation])
    reached = [e for e, v in evaluation.curve if v >= TARGET * optimal]
    return {
        "curve": evaluation.curve,
        "episodes_to_target": float(reached[0]) if reached else float("inf"),
        "optimal": optimal,
        "branches": dict(zip(BRANCHES, model._crl_router.counts.tolist())),
    }


def causal_prior(seed: int = 0, steps: int = 20_000) -> Any:
    """The prior the causal pipeline discovers on Taxi's four factors (random-policy data, PC, per-state effects).

    See docs/causal.md, "Factored environments". Its effects are on the immediate reward, so it
    speaks where an action's reward differs (pickup and dropoff), and is silent on equal step costs.
    """
    from crl_sb3.priors.discover import discover_prior

    return discover_prior(gym.make("Taxi-v4"), steps=steps, seed=seed).prior


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method")
    parser.add_argument("--episodes", type=int, default=1500, help="training episode budget per run")
    parser.add_argument("--eval-every", type=int, default=20, help="training episodes between exact evaluations")
    parser.add_argument("--methods", nargs="+", default=["rl", "crl_static", "crl_dynamic"])
    parser.add_argument("--causal", action="store_true", help="also crl_dynamic with the causal pipeline's prior")
    args = parser.parse_args(argv)
    env = gym.make("Taxi-v4")
    priors: dict[str, Any] = {m: None if m == "rl" else taxi_prior(env) for m in args.methods}
    if args.causal:
        priors["crl_dynamic+causal"] = causal_prior()
        given = int((np.asarray(priors["crl_dynamic+causal"].as_array()) >= 0).sum())
        print(f"the causal pipeline's prior suggests an action in {given} of 500 states")
    coverage = int((taxi_prior(env) >= 0).sum())
    print(f"Taxi-v4, gamma {GAMMA}; the hand-written prior suggests an action in {coverage} of 500 states")
    scores: dict[str, list[float]] = {}
    start = time.perf_counter()
    for name, prior in priors.items():
        method = name.split("+")[0]
        runs = [run(method, seed, args.episodes, prior, args.eval_every) for seed in range(args.seeds)]
        scores[name] = [r["episodes_to_target"] for r in runs]
    print(f"V*(start) = {runs[0]['optimal']:.3f}; target {TARGET:.0%} of it; budget {args.episodes} episodes")
    print(summary(scores, f"episodes to {TARGET:.0%} of V*", baseline="rl" if "rl" in scores else None))
    print(f"wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
