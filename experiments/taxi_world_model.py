"""The world model on Taxi-v4: fit along the true factor graph or unfactored, plan, score exactly.

Prints the Markdown table of docs/world-model.md ("On another env: Taxi"): per data size, the
deliveries in the data and the normalized score ``(J - J_random) / (J* - J_random)`` of the plan
(mean [min, max] over the seeds) for each graph and smoothing, then the timings.

    python experiments/taxi_world_model.py [--seeds 5]
"""

from __future__ import annotations

import argparse
import time

from crl_sb3.reproduce.taxi import summarize_experiment, taxi_experiment

SIZES = (2_000, 5_000, 10_000, 20_000, 50_000)
ALPHAS = (1.0, 0.01)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="collection seeds (default 5)")
    args = parser.parse_args()
    start = time.perf_counter()
    results = taxi_experiment(SIZES, range(args.seeds), ("truth", "unfactored"), alpha=ALPHAS)
    seconds = time.perf_counter() - start
    summary = summarize_experiment(results)
    columns = [(g, a) for a in ALPHAS for g in ("truth", "unfactored")]
    print(f"J* = {results.J_star.iloc[0]:.2f}, J_random = {results.J_random.iloc[0]:.2f} ({args.seeds} seeds)\n")
    print("| rows | deliveries in data | " + " | ".join(f"{g}, α={a:g}" for g, a in columns) + " |")
    print("|---" * (2 + len(columns)) + "|")
    for size in SIZES:
        part = summary[summary["size"] == size].set_index(["graph", "alpha"])
        deliveries = results[results["size"] == size].groupby("seed").terminations.first().mean()
        cells = []
        for key in columns:
            row = part.loc[key]
            cells.append(f"{row.score_mean:.2f} [{row.score_min:.2f}, {row.score_max:.2f}]")
        print(f"| {size:,} | {deliveries:.1f} | " + " | ".join(cells) + " |")
    fit = results.fit_seconds + results.plan_seconds
    for g in ("truth", "unfactored"):
        sel = fit[results.graph == g]
        print(f"\nfit + plan, {g}: {sel.min():.2f}-{sel.max():.2f} s", end="")
    collect = results.collect_seconds
    print(
        f"\ncollect {max(SIZES):,} steps: {collect.min():.1f}-{collect.max():.1f} s per seed; "
        f"the whole experiment {seconds:.0f} s"
    )


if __name__ == "__main__":
    main()
