"""Steps per second of CRLDQN vs plain DQN (same env and hyperparameters), and of QLearning.

Runs are interleaved over several rounds so that load from other processes hits both alike;
prints the medians and the CRLDQN / DQN ratio (target >= 0.95).

    python benchmarks/agents_speed.py [--steps 3000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import gymnasium as gym
from stable_baselines3 import DQN

import crl_sb3  # noqa: F401  (registers the env)
from crl_sb3.dqn import CRLDQN
from crl_sb3.harness import DQN_DEFAULTS
from crl_sb3.qlearning import QLearning

warnings.filterwarnings("ignore")


def speed(cls: type, steps: int, seed: int) -> float:
    env = gym.make("ReminiscenceTherapy-v0")
    if cls is QLearning:
        model = QLearning("TabularPolicy", env, seed=seed)
    else:
        model = cls("MlpPolicy", env, seed=seed, device="cpu", **DQN_DEFAULTS)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    runs: dict[str, list[float]] = {"DQN": [], "CRLDQN": [], "QLearning": []}
    for r in range(args.rounds):
        runs["DQN"].append(speed(DQN, args.steps, r))
        runs["CRLDQN"].append(speed(CRLDQN, args.steps, r))
        runs["QLearning"].append(speed(QLearning, args.steps * 3, r))
    med = {k: statistics.median(v) for k, v in runs.items()}
    ratios = [c / d for c, d in zip(runs["CRLDQN"], runs["DQN"])]
    for name, value in med.items():
        print(f"{name:<10} {value:8,.0f} steps/s (median of {args.rounds})")
    print(
        f"CRLDQN / DQN: {statistics.median(ratios):.3f} (per round: {', '.join(f'{x:.2f}' for x in ratios)}; "
        "target >= 0.95)"
    )


if __name__ == "__main__":
    main()
