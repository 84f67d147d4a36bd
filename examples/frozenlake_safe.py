"""A ten-line safety rule on FrozenLake-v1: never *aim* at a hole.

``AvoidHoles`` masks every move whose intended neighbour is a hole (``H`` in the map). On the
slippery lake (the default) the agent moves in the intended direction only a third of the time,
and slides to either side otherwise, so a masked-out move is not the only way into a hole: the
rule guarantees what the agent *chooses*, not where the ice takes it. With ``--no-slippery`` the
moves are deterministic and the rule keeps the agent out of every hole.

The script trains ``QLearning`` with and without the rule and reports, per run: the exact success
rate of the final greedy policy (from ``env.unwrapped.P``, within the env's time limit), the
training episodes that ended in a hole, and the audit of the rule -- every action stored in the
replay buffer checked against the rule's mask in its state (violations must be 0).

    python examples/frozenlake_safe.py --seeds 5 --episodes 2000 [--map 8x8] [--no-slippery]
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from plugin_helpers import ToyTextMDP, greedy_policy, summary
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import crl_sb3
from crl_sb3 import SafetyRule
from crl_sb3.common.callbacks import EpisodeBudget
from crl_sb3.common.schedules import WeightSchedule

MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))  # FrozenLake's actions: left, down, right, up
GAMMA = 0.99


class AvoidHoles(SafetyRule):
    """Masks the moves whose intended neighbour cell is a hole (a move off the map stays put)."""

    def __init__(self, desc: Any) -> None:
        desc = np.asarray(desc, dtype="U1")
        n, m = desc.shape
        row, col = np.divmod(np.arange(n * m), m)
        aims = [desc[np.clip(row + dr, 0, n - 1), np.clip(col + dc, 0, m - 1)] for dr, dc in MOVES]
        self.masks = np.stack(aims, axis=1) != "H"  # (states, 4): True = allowed
        self.masks[~self.masks.any(axis=1)] = True  # a cell walled in by holes: the rule cannot help there

    def action_mask(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        return self.masks[int(obs)]


class Outcomes(BaseCallback):
    """Counts the training episodes that ended in a hole (terminated without the goal's reward)."""

    def __init__(self) -> None:
        super().__init__()
        self.holes = self.goals = 0

    def _on_step(self) -> bool:
        for done, reward, info in zip(self.locals["dones"], self.locals["rewards"], self.locals["infos"]):
            if done and reward > 0:
                self.goals += 1
            elif done and not info.get("TimeLimit.truncated", False):
                self.holes += 1
        return True


def make_model(
    env_kwargs: dict[str, Any], rule: SafetyRule | None, seed: int, episodes: int, wrapper_class: Any = None
) -> crl_sb3.QLearning:
    """``QLearning`` on 8 lakes, exploring from all-random to 10% random over the episode budget.

    (The ``rl`` preset's constant 10% would rarely reach the goal: with an all-zero Q-table the
    greedy choice is the lowest action index everywhere until a first success.)
    """
    env = make_vec_env("FrozenLake-v1", n_envs=8, seed=seed, env_kwargs=env_kwargs, wrapper_class=wrapper_class)
    return crl_sb3.QLearning(
        "TabularPolicy",
        env,
        method=None,
        schedule=WeightSchedule(0.0, 0.0, 0.9, 0.0),  # w_RL 0 -> 0.9, no prior: the rest is the random branch
        rule=rule,
        learning_rate=0.1,
        gamma=GAMMA,
        seed=seed,
        horizon=episodes,
        horizon_unit="episodes",
    )


def violations(model: crl_sb3.QLearning, rule: AvoidHoles) -> tuple[int, int]:
    """(stored actions the rule masks in their state, stored actions): the audit of the replay buffer."""
    buffer = model.replay_buffer
    assert buffer is not None
    rows = buffer.buffer_size if buffer.full else buffer.pos
    obs = buffer.observations[:rows].reshape(-1).astype(np.int64)
    actions = buffer.actions[:rows].reshape(-1).astype(np.int64)
    return int((~rule.masks[obs, actions]).sum()), len(actions)


def run(env_kwargs: dict[str, Any], use_rule: bool, seed: int, episodes: int) -> dict[str, float]:
    """One training run with (or without) the rule: success rate, hole falls, audit."""
    env = gym.make("FrozenLake-v1", **env_kwargs)
    rule = AvoidHoles(env.unwrapped.desc)  # type: ignore[attr-defined]
    model = make_model(env_kwargs, rule if use_rule else None, seed, episodes)
    outcomes = Outcomes()
    model.learn(10**9, callback=[EpisodeBudget(episodes), outcomes])
    horizon = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else 100
    policy = greedy_policy(model.q_table, rule.masks if use_rule else None)
    success = ToyTextMDP(env).success_probabilities(horizon, policy)[0]
    masked, stored = violations(model, rule)
    return {
        "success": float(success),
        "holes": outcomes.holes,
        "episodes": model._episode_num,
        "masked": masked,
        "stored": stored,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=2000, help="training episode budget per run")
    parser.add_argument("--map", default="4x4", choices=["4x4", "8x8"])
    parser.add_argument("--no-slippery", action="store_true", help="deterministic moves")
    args = parser.parse_args(argv)
    env_kwargs = {"map_name": args.map, "is_slippery": not args.no_slippery}
    env = gym.make("FrozenLake-v1", **env_kwargs)
    rule = AvoidHoles(env.unwrapped.desc)  # type: ignore[attr-defined]
    mdp, horizon = ToyTextMDP(env), env.spec.max_episode_steps if env.spec else 100
    best = {
        "none": mdp.success_probabilities(horizon)[0],
        "rule": mdp.success_probabilities(horizon, masks=rule.masks)[0],
    }
    print(f"FrozenLake-v1 {env_kwargs}: the rule masks {int((~rule.masks).sum())} (state, move) pairs")
    print(f"best success rate any policy reaches: {best['none']:.3f} without the rule, {best['rule']:.3f} within it")
    results = {
        name: [run(env_kwargs, name == "rule", seed, args.episodes) for seed in range(args.seeds)]
        for name in ("none", "rule")
    }
    print(
        summary(
            {k: [r["success"] for r in v] for k, v in results.items()}, "success rate", 3, "none", lower_is_better=False
        )
    )
    print(
        summary(
            {k: [r["holes"] / r["episodes"] for r in v] for k, v in results.items()}, "hole falls / episode", 3, "none"
        )
    )
    for name, runs in results.items():
        masked = sum(int(r["masked"]) for r in runs)
        print(f"{name}: stored actions the rule masks: {masked}" + (" (violations)" if name == "rule" else ""))
    assert sum(int(r["masked"]) for r in results["rule"]) == 0, "the rule was violated"
    print("rule never violated: OK")


if __name__ == "__main__":
    main()
