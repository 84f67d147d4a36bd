"""Steps per second of ReminiscenceTherapy-v0 vs Gymnasium's FrozenLake-v1, in one run.

Both are created with ``gym.make`` (so both carry Gymnasium's default wrappers; ours also its
safety shield) and driven by the same loop with pre-drawn random actions; the bare env
(``shield=False``) runs too, for the shield's own cost. The runs are interleaved in rounds so
that load from other processes hits all alike. Prints the per-step cost ratios.

    python benchmarks/env_step_speed.py [--steps 200000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import crl_sb3  # noqa: F401  (registers the env)


def steps_per_second(env_id: str, steps: int, seed: int, noop_wrapper: bool = False, **kwargs: object) -> float:
    env = gym.make(env_id, **kwargs)
    if noop_wrapper:  # the cost of one Gymnasium wrapper layer that does nothing
        env = gym.Wrapper(env)
    n = int(env.action_space.n)  # type: ignore[attr-defined]
    actions = np.random.default_rng(seed).integers(0, n, size=steps).tolist()
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    ours, bare, noop, lake = [], [], [], []
    for r in range(args.rounds):
        ours.append(steps_per_second("ReminiscenceTherapy-v0", args.steps, r))
        bare.append(steps_per_second("ReminiscenceTherapy-v0", args.steps, r, shield=False))
        noop.append(steps_per_second("ReminiscenceTherapy-v0", args.steps, r, noop_wrapper=True, shield=False))
        lake.append(steps_per_second("FrozenLake-v1", args.steps, r))
    ratios = [lk / o for o, lk in zip(ours, lake)]
    shield = [b / o for o, b in zip(ours, bare)]
    layer = [b / n for n, b in zip(noop, bare)]
    print(f"ReminiscenceTherapy-v0: {statistics.median(ours):,.0f} steps/s (median of {args.rounds}; shielded)")
    print(f"  shield=False:         {statistics.median(bare):,.0f} steps/s")
    print(f"  shield=False + a no-op wrapper: {statistics.median(noop):,.0f} steps/s")
    print(f"FrozenLake-v1:          {statistics.median(lake):,.0f} steps/s")
    print(
        f"the shield's cost (shielded / bare per-step cost): {statistics.median(shield):.2f}  "
        f"(per round: {', '.join(f'{x:.2f}' for x in shield)}); a no-op wrapper layer's: "
        f"{statistics.median(layer):.2f}"
    )
    print(
        f"per-step cost ratio (ours / FrozenLake): {statistics.median(ratios):.2f}  "
        f"(per round: {', '.join(f'{x:.2f}' for x in ratios)}; target <= 1.5)"
    )


if __name__ == "__main__":
    main()
