"""The causal pipeline on 20,000 rows, timed stage by stage (target: under 30 s on 2 cores).

    python benchmarks/causal_pipeline.py [--steps 20000] [--jobs 2] [--refute-simulations 5]

Stages: collect (random policy through the Gymnasium env), PC, DirectLiNGAM, the CATE fit
(DoWhy identification + EconML LinearDML), and the placebo and data-subset refuters (per
action). Prints each stage's seconds and share of the total.
"""

from __future__ import annotations

import argparse
import os
import time

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.causal.effects import estimate_cate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--refute-simulations", type=int, default=5)
    args = parser.parse_args()
    times: dict[str, float] = {}
    t = time.perf_counter()
    df = collect_transitions(args.steps, seed=0)
    times["collect"] = time.perf_counter() - t
    t = time.perf_counter()
    pc = discover_pc(df)
    times["PC"] = time.perf_counter() - t
    t = time.perf_counter()
    discover_lingam(df)
    times["LiNGAM"] = time.perf_counter() - t
    result = estimate_cate(df, pc, refute_simulations=args.refute_simulations, n_jobs=args.jobs)
    times["CATE (DoWhy + EconML)"] = result.settings["fit_seconds"]
    times[f"refuters (2 x 5 actions x {args.refute_simulations})"] = result.settings["refute_seconds"]
    total = sum(times.values())
    print(f"causal pipeline on {args.steps:,} rows, {args.jobs} job(s) for the refuters")
    for name, seconds in times.items():
        print(f"  {name:<34} {seconds:7.2f} s  {seconds / total:6.1%}")
    print(f"  {'total':<34} {total:7.2f} s  (target < 30 s: {'met' if total < 30 else 'NOT met'})")


if __name__ == "__main__":
    main()
