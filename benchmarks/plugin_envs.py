"""Env steps per second of CRL-routed DQN vs plain SB3 DQN on Taxi-v4, CartPole-v1 and FrozenLake-v1.

As ``benchmarks/agents_speed.py`` measures the RT env, with the same hyperparameters
(``harness.DQN_DEFAULTS``) for every variant, and interleaved more finely: in each round every
variant trains ``--steps`` steps from scratch (same seed), the variants taking turns every
``--chunk`` steps (``learn(chunk, reset_num_timesteps=False)``; the order rotated each round), so
that load from other processes hits all alike. Prints, per variant, the median steps/s and the
median per-round ratio to plain DQN (target >= 0.95) in CPU time of this process (what the other
processes of a shared machine disturb least), the ratio of the best rounds, and the wall-clock
figures. Variants: ``CRLDQN`` with ``method="rl"`` (the default rule, ``EnvMaskRule``);
``method="rl", rule=None`` (the routing alone); ``method="crl_dynamic"`` with the example's prior
(Taxi: its table; CartPole: the heuristic callable; FrozenLake: a "head for the goal" table); on
FrozenLake also the ``AvoidHoles`` rule. ``--profile ENV:VARIANT`` prints where a variant's time
goes (cProfile) instead.

    python benchmarks/plugin_envs.py [--steps 3000] [--rounds 7] [--chunk 500] [--profile Taxi-v4:rl]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import gymnasium as gym
import numpy as np
import torch as th
from cartpole_crl import heuristic
from frozenlake_safe import AvoidHoles
from stable_baselines3 import DQN
from taxi_crl import taxi_prior

from crl_sb3.dqn import CRLDQN
from crl_sb3.harness import DQN_DEFAULTS

warnings.filterwarnings("ignore")


def frozenlake_prior(env: gym.Env[Any, Any]) -> np.ndarray:
    """Down until the last row, then right; no suggestion where that move aims at a hole."""
    desc = np.asarray(env.unwrapped.desc, dtype="U1")  # type: ignore[attr-defined]
    n, m = desc.shape
    row, col = np.divmod(np.arange(n * m), m)
    table = np.where(row < n - 1, 1, 2)  # 1 = down, 2 = right
    aimed = desc[np.minimum(row + (table == 1), n - 1), np.minimum(col + (table == 2), m - 1)]
    return np.where(aimed == "H", -1, table)


def variants(env_id: str) -> dict[str, Callable[[gym.Env[Any, Any]], dict[str, Any]] | None]:
    """Variant name -> the CRL arguments it adds to ``CRLDQN`` (``None``: plain SB3 DQN)."""
    out: dict[str, Callable[[gym.Env[Any, Any]], dict[str, Any]] | None] = {
        "DQN": None,
        "rl": lambda env: {"method": "rl"},
        "rl, rule=None": lambda env: {"method": "rl", "rule": None},  # the routing alone, no rule
    }
    if env_id.startswith("Taxi"):
        out["crl_dynamic"] = lambda env: {"method": "crl_dynamic", "prior": taxi_prior(env)}
    elif env_id.startswith("CartPole"):
        out["crl_dynamic"] = lambda env: {"method": "crl_dynamic", "prior": heuristic}
    else:
        out["crl_dynamic"] = lambda env: {"method": "crl_dynamic", "prior": frozenlake_prior(env)}
        out["rl+AvoidHoles"] = lambda env: {"method": "rl", "rule": AvoidHoles(env.unwrapped.desc)}
    return out


def build(env_id: str, variant: str, seed: int, horizon: int) -> Any:
    env = gym.make(env_id)
    crl = variants(env_id)[variant]
    if crl is None:
        return DQN("MlpPolicy", env, seed=seed, device="cpu", **DQN_DEFAULTS)
    # the whole round is the dynamic schedule's horizon, trained in chunks
    return CRLDQN("MlpPolicy", env, seed=seed, device="cpu", horizon=horizon, **DQN_DEFAULTS, **crl(env))


def round_speeds(env_id: str, order: list[str], steps: int, chunk: int, seed: int) -> dict[str, tuple[float, float]]:
    """One round: every variant trains ``steps`` steps, the variants taking turns every ``chunk`` steps.

    Taking turns this often spreads the load of other processes over all variants alike (a whole
    run each, one after the other, sees different loads). Returns, per variant, (steps per CPU
    second of this process, steps per wall-clock second).
    """
    models = {name: build(env_id, name, seed, steps) for name in order}
    cpu = dict.fromkeys(order, 0.0)
    wall = dict.fromkeys(order, 0.0)
    for done in range(0, steps, chunk):
        for name in order:
            c, w = time.process_time(), time.perf_counter()
            models[name].learn(min(chunk, steps - done), reset_num_timesteps=done == 0)
            cpu[name] += time.process_time() - c
            wall[name] += time.perf_counter() - w
    return {name: (steps / cpu[name], steps / wall[name]) for name in order}


def profile(env_id: str, variant: str, steps: int) -> None:
    model = build(env_id, variant, 0, steps)
    profiler = cProfile.Profile()
    profiler.runcall(model.learn, steps)
    pstats.Stats(profiler).sort_stats("cumulative").print_stats(30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--chunk", type=int, default=500, help="steps per turn (a multiple of train_freq, 4)")
    parser.add_argument("--envs", nargs="+", default=["Taxi-v4", "CartPole-v1", "FrozenLake-v1"])
    parser.add_argument("--profile", help="ENV:VARIANT, e.g. Taxi-v4:crl_dynamic: profile it instead")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.profile:
        env_id, variant = args.profile.split(":")
        profile(env_id, variant, args.steps)
        return
    start = time.perf_counter()
    for env_id in args.envs:
        names = list(variants(env_id))
        cpu: dict[str, list[float]] = {name: [] for name in names}
        wall: dict[str, list[float]] = {name: [] for name in names}
        for r in range(args.rounds):
            order = names[r % len(names) :] + names[: r % len(names)]  # rotated: no variant always first
            for name, (c, w) in round_speeds(env_id, order, args.steps, args.chunk, r).items():
                cpu[name].append(c)
                wall[name].append(w)
        print(f"\n{env_id} ({args.steps} steps x {args.rounds} rounds, turns of {args.chunk} steps, DQN_DEFAULTS)")
        print(f"  {'':<14} {'CPU steps/s':>11} {'/ DQN':>6} {'best':>6}  per round | {'wall steps/s':>12} {'/ DQN':>6}")
        for name in names:
            c_ratios = [x / d for x, d in zip(cpu[name], cpu["DQN"])]
            w_ratios = [x / d for x, d in zip(wall[name], wall["DQN"])]
            rounds = ", ".join(f"{x:.2f}" for x in c_ratios)
            best = max(cpu[name]) / max(cpu["DQN"])  # best of the rounds: the least disturbed run of each
            print(
                f"  {name:<14} {statistics.median(cpu[name]):11,.0f} {statistics.median(c_ratios):6.3f} {best:6.3f}"
                f"  ({rounds}) | {statistics.median(wall[name]):12,.0f} {statistics.median(w_ratios):6.3f}"
            )
    print(f"\nwall time {time.perf_counter() - start:.0f} s; target: every ratio >= 0.95 (single-threaded torch)")


if __name__ == "__main__":
    main()
