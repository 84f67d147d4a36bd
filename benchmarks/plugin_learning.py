"""CRL on environments nobody here wrote: the three examples' figures over seeds, IQM and 95% CIs.

* Taxi-v4 -- training episodes until the greedy policy's exact value reaches 90% of V*
  (``examples/taxi_crl.py``): ``rl`` vs ``crl_static`` / ``crl_dynamic`` with the partial prior;
* FrozenLake-v1 slippery 4x4 (and deterministic 4x4) -- exact success rate after the budget,
  training hole falls, rule violations (``examples/frozenlake_safe.py``);
* CartPole-v1 -- training steps until a mean evaluation return of 475 (``examples/cartpole_crl.py``).

Prints Markdown tables (docs/your-env.md has them) and the wall time of each part.

    python benchmarks/plugin_learning.py [--seeds 5] [--only taxi frozenlake cartpole] [--workers 1]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import cartpole_crl
import frozenlake_safe
import gymnasium as gym
import taxi_crl
import torch as th
from plugin_helpers import summary


def _pool_map(fn: Callable[..., Any], jobs: list[tuple[Any, ...]], workers: int) -> list[Any]:
    """``fn(*job)`` for every job, in order; in ``workers`` processes (1: here, sequentially)."""
    if workers <= 1:
        return [fn(*job) for job in jobs]
    with ProcessPoolExecutor(workers, initializer=th.set_num_threads, initargs=(1,)) as pool:
        return list(pool.map(fn, *zip(*jobs)))


def taxi(seeds: int, episodes: int, workers: int, causal: bool) -> dict[str, Any]:
    env = gym.make("Taxi-v4")
    prior = taxi_crl.taxi_prior(env)
    arms: dict[str, Any] = {"rl": None, "crl_static": prior, "crl_dynamic": prior}
    if causal:
        arms["crl_dynamic+causal"] = taxi_crl.causal_prior()
    jobs = [(name.split("+")[0], seed, episodes, p) for name, p in arms.items() for seed in range(seeds)]
    results = _pool_map(taxi_crl.run, jobs, workers)
    scores = {
        name: [r["episodes_to_target"] for r in results[i * seeds : (i + 1) * seeds]] for i, name in enumerate(arms)
    }
    print(
        f"\n### Taxi-v4: episodes to 90% of V* = {results[0]['optimal']:.3f} (gamma {taxi_crl.GAMMA}), "
        f"{seeds} seeds, budget {episodes} episodes, exact evaluation every 20 episodes"
    )
    print(f"the prior suggests an action in {int((prior >= 0).sum())} of 500 states")
    print(summary(scores, "episodes to 90% of V*", baseline="rl"))
    return {"scores": scores, "optimal": results[0]["optimal"], "branches": [r["branches"] for r in results]}


def frozenlake(seeds: int, episodes: int, workers: int, slippery: bool) -> dict[str, Any]:
    kwargs = {"map_name": "4x4", "is_slippery": slippery}
    env = gym.make("FrozenLake-v1", **kwargs)
    rule = frozenlake_safe.AvoidHoles(env.unwrapped.desc)  # type: ignore[attr-defined]
    mdp = frozenlake_safe.ToyTextMDP(env)
    best = {"none": mdp.success_probabilities(100)[0], "rule": mdp.success_probabilities(100, masks=rule.masks)[0]}
    jobs = [(kwargs, name == "rule", seed, episodes) for name in ("none", "rule") for seed in range(seeds)]
    results = _pool_map(frozenlake_safe.run, jobs, workers)
    by = {"none": results[:seeds], "rule": results[seeds:]}
    print(
        f"\n### FrozenLake-v1 4x4, {'slippery' if slippery else 'deterministic'}: {seeds} seeds, "
        f"budget {episodes} episodes"
    )
    print(f"best success rate: {best['none']:.3f} without the rule, {best['rule']:.3f} within it")
    print(
        summary(
            {k: [r["success"] for r in v] for k, v in by.items()},
            "exact success rate",
            3,
            "none",
            lower_is_better=False,
        )
    )
    print(
        summary(
            {k: [r["holes"] / r["episodes"] for r in v] for k, v in by.items()},
            "training hole falls / episode",
            3,
            "none",
        )
    )
    for name, runs in by.items():
        masked, stored = sum(r["masked"] for r in runs), sum(r["stored"] for r in runs)
        print(f"{name}: stored actions the rule masks: {masked} of {stored}")
    assert sum(r["masked"] for r in by["rule"]) == 0, "the rule was violated"
    return {"results": by, "best": best}


def _cartpole_run(arm: str, seed: int, budget: int, guide_path: str) -> dict[str, Any]:
    # the guide is loaded where it is used: an SB3 model does not travel between processes
    guide = cartpole_crl.guide_policy(guide_path) if arm == "crl_guide" else None
    return cartpole_crl.run(arm, seed, budget, guide, every=2500, n_eval=10)


def cartpole(seeds: int, budget: int, workers: int) -> dict[str, Any]:
    guide_path = Path(tempfile.mkdtemp()) / "guide"
    guide = cartpole_crl.guide_policy(guide_path)
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    mean, std = evaluate_policy(guide, make_vec_env("CartPole-v1", n_envs=20, seed=99), 20)
    jobs = [(arm, seed, budget, str(guide_path)) for arm in cartpole_crl.ARMS for seed in range(seeds)]
    results = _pool_map(_cartpole_run, jobs, workers)
    scores = {
        arm: [r["steps_to_target"] for r in results[i * seeds : (i + 1) * seeds]]
        for i, arm in enumerate(cartpole_crl.ARMS)
    }
    print(
        f"\n### CartPole-v1: steps to a mean return of 475 (10 episodes, every 2,500 steps), {seeds} seeds, "
        f"budget {budget:,} steps; rl-zoo3 DQN hyperparameters"
    )
    print(f"guide policy: PPO 4,096 steps, mean return {mean:.0f} ± {std:.0f} (20 episodes)")
    print(summary(scores, "steps to 475", baseline="dqn"))
    return {"scores": scores, "guide_return": [mean, std], "curves": [r["curve"] for r in results]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--only", nargs="+", default=["taxi", "frozenlake", "cartpole"])
    parser.add_argument("--workers", type=int, default=1, help="processes (the machine is shared: keep it small)")
    parser.add_argument("--taxi-episodes", type=int, default=1500)
    parser.add_argument("--frozenlake-episodes", type=int, default=2000)
    parser.add_argument("--cartpole-budget", type=int, default=50_000)
    parser.add_argument("--causal", action="store_true", help="Taxi: also the causal pipeline's prior")
    parser.add_argument("--out", help="write the figures as JSON here")
    args = parser.parse_args()
    th.set_num_threads(1)
    out: dict[str, Any] = {}
    start = time.perf_counter()
    for part in args.only:
        t = time.perf_counter()
        if part == "taxi":
            out[part] = taxi(args.seeds, args.taxi_episodes, args.workers, args.causal)
        elif part == "frozenlake":
            out[part] = frozenlake(args.seeds, args.frozenlake_episodes, args.workers, slippery=True)
            out["frozenlake_deterministic"] = frozenlake(args.seeds, args.frozenlake_episodes // 4, args.workers, False)
        elif part == "cartpole":
            out[part] = cartpole(args.seeds, args.cartpole_budget, args.workers)
        else:
            raise SystemExit(f"unknown part {part!r}")
        out.setdefault("wall_time_s", {})[part] = time.perf_counter() - t
        print(f"({part}: {time.perf_counter() - t:.0f} s)")
    print(f"\nwall time {time.perf_counter() - start:.0f} s ({args.workers} worker(s))")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
