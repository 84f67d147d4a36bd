"""The batch engine vs the reference path vs a plain Python Q-learning loop, in one run.

* plain loop: tabular Q-learning written directly against ``gym.make("ReminiscenceTherapy-v0")``
  (epsilon-greedy, the safety rule from the env's info) -- the baseline of the 200x target;
* reference: ``QLearning`` (the SB3 algorithm) on the same env;
* engine: ``crl_sb3.engine.run`` (numba), one run and the full protocol.

Prints training steps per second and the ratios, the wall time of the paper's protocol
(4 methods x 10 seeds x 1500 epochs x 30 episodes, evaluation of both modes every epoch), and
its scaling with seeds and threads.

    python benchmarks/engine_speed.py [--steps 40000]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np

import crl_sb3  # noqa: F401  (registers the env)
from crl_sb3.engine import RunSpec, run
from crl_sb3.priors import oracle_prior
from crl_sb3.qlearning import QLearning


def plain_loop(steps: int, seed: int = 0) -> float:
    # the bare env: this loop applies the rule itself (the shield's wrapper layer would only slow the baseline)
    env = gym.make("ReminiscenceTherapy-v0", shield=False)
    rng = np.random.default_rng([seed, 1])
    q = np.zeros((18, 7))
    obs, info = env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        if info["neg_streak"] >= 2 or info["conf_streak"] >= 2:
            a = 6
        elif rng.random() < 0.1:
            a = int(rng.integers(0, 6))
        else:
            a = int(q[obs, :6].argmax())
        nxt, r, terminated, truncated, info = env.step(a)
        target = r if terminated else r + 0.95 * q[nxt, :6].max()
        q[obs, a] += 0.05 * (target - q[obs, a])
        obs = nxt
        if terminated or truncated:
            obs, info = env.reset()
    return steps / (time.perf_counter() - start)


def reference(steps: int) -> float:
    model = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), seed=0)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def engine(specs: list[RunSpec], threads: int | None = None) -> tuple[float, float]:
    result = run(specs, n_threads=threads)
    return float(result.steps.sum()) / result.seconds, result.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=40_000)
    args = parser.parse_args()
    prior = oracle_prior()
    run([RunSpec("rl", epochs=1, episodes_per_epoch=1, eval_episodes=1)])  # compile once, outside the timings
    plain = plain_loop(args.steps)
    ref = reference(args.steps // 4)
    single, _ = engine([RunSpec("rl", seed=0, epochs=100, episodes_per_epoch=30, eval_episodes=0)], threads=1)
    protocol = [RunSpec(m, seed=s, prior=prior) for m in ("rl", "dag", "crl_static", "crl_dynamic") for s in range(10)]
    full, seconds = engine(protocol)
    print(f"plain Python loop       {plain:>14,.0f} training steps/s")
    print(f"reference (SB3 QLearning){ref:>13,.0f} training steps/s")
    print(
        f"engine, 1 run, 1 thread {single:>14,.0f} training steps/s  = {single / plain:,.0f}x plain, "
        f"{single / ref:,.0f}x reference"
    )
    print(
        f"engine, paper protocol  {full:>14,.0f} training steps/s  = {full / plain:,.0f}x plain "
        f"(evaluation steps not counted)"
    )
    threads = numba.get_num_threads()
    print(f"paper protocol (4 methods x 10 seeds, both modes every epoch): {seconds:.1f} s on {threads} threads")
    half = [RunSpec(m, seed=s, prior=prior) for m in ("rl", "dag", "crl_static", "crl_dynamic") for s in range(5)]
    _, t_half = engine(half)
    _, t_one = engine(half, threads=1)
    print(
        f"scaling: 5 seeds {t_half:.1f} s vs 10 seeds {seconds:.1f} s (x{seconds / t_half:.2f}); "
        f"5 seeds on 1 thread {t_one:.1f} s vs {threads} threads (x{t_one / t_half:.2f} speed-up)"
    )


if __name__ == "__main__":
    main()
