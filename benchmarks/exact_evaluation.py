"""What the exact evaluation costs beside the engine's training, and how much its cache saves.

Trains the paper's four methods x ``--seeds`` seeds x ``--epochs`` epochs on the engine (with the
paper's Monte-Carlo evaluation, 30 episodes per epoch and mode), then values every epoch's policy
exactly in both modes (``crl_sb3.engine.exact``), and the final policies' return shares. Prints,
side by side in one run, the CPU seconds of each part, the ratio exact / engine, the number of
distinct policies against the number of epoch evaluations (the cache's hit rate), and the cost
per policy of the values and of the shares (deterministic and routed policies).

    python benchmarks/exact_evaluation.py [--seeds 10] [--epochs 1500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.exact import ExactEvaluator, exact_curves, exact_final, greedy_policies, strategy_policy
from crl_sb3.priors import prior_actions, resolve_prior

METHODS = ("rl", "dag", "crl_static", "crl_dynamic")


def cpu(fn, *args, **kwargs):  # type: ignore[no-untyped-def]
    start = time.process_time()
    out = fn(*args, **kwargs)
    return out, time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--epochs", type=int, default=1500)
    args = parser.parse_args()
    prior = prior_actions(resolve_prior("oracle", "default", 0))
    specs = [RunSpec(m, seed=s, prior=prior, epochs=args.epochs) for m in METHODS for s in range(args.seeds)]
    run(specs[:1])  # compile
    result, t_engine = cpu(run, specs)
    cache: dict = {}
    _, t_curves = cpu(exact_curves, result, cache)
    evaluator = next(iter(cache.values()))
    evaluations = 2 * len(specs) * args.epochs
    distinct = len(evaluator._values)
    _, t_final = cpu(exact_final, result, cache, True)
    print(f"{len(specs)} runs x {args.epochs} epochs (4 methods x {args.seeds} seeds), CPU seconds of this process")
    print(f"  engine (training + Monte-Carlo evaluation) {t_engine:8.1f}")
    print(f"  exact curves, both modes                    {t_curves:8.1f}   ({t_curves / t_engine:.2f} x the engine)")
    print(f"  exact final values with return shares       {t_final:8.1f}   ({t_final / t_engine:.2f} x the engine)")
    print(f"  epoch evaluations {evaluations:,}; distinct policies valued {distinct:,} ({distinct / evaluations:.1%})")
    rng = np.random.default_rng(0)
    fresh = ExactEvaluator()
    det = greedy_policies(rng.integers(0, 6, size=(200, 18)))
    _, t = cpu(fresh.values, det)
    print(f"  values: {t / 200 * 1e3:.3f} ms per deterministic policy")
    routed = np.stack([strategy_policy(g, prior, 0.45, 0.45) for g in rng.integers(0, 6, size=(200, 18))])
    _, t = cpu(fresh.values, routed)
    print(f"  values: {t / 200 * 1e3:.3f} ms per routed policy")
    _, t = cpu(fresh.shares, det[:4])
    print(f"  return shares: {t / 4:.2f} s per deterministic policy")
    _, t = cpu(fresh.shares, routed[:4])
    print(f"  return shares: {t / 4:.2f} s per routed policy")


if __name__ == "__main__":
    main()
