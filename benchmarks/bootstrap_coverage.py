"""Coverage of the reproduction's 95% percentile-bootstrap intervals at 10 and at 100 seeds, on engine scores.

``crl_sb3.reproduce.stats`` gives each IQM and each probability of improvement (POI) a percentile-bootstrap
interval. This measures how often those intervals cover the truth, on a population of per-seed scores from the
real engine rather than a textbook distribution:

1. **The pool.** The four methods are trained once on ``--pool`` seeds each (``run_seeds(0, pool)``, shared
   across methods as in ``crl-sb3 reproduce``) through ``crl_sb3.reproduce.runs.tabular_task`` with the paper
   config's hyperparameters (lr 0.05, gamma 0.95, exploration 0.1, 30 episodes per epoch, 30 evaluation episodes
   per epoch and mode), the oracle prior (the config's ``prior: oracle``: no causal stage) and ``--epochs`` (200)
   instead of 1500 epochs. A seed's score is the reproduction's ``auc_early``: its mean RL-only evaluation return
   over the first 200 epochs. The pool is cached in ``--cache`` (an ``.npz``, rebuilt when its settings differ).
2. **The truth.** The pool is the population: a method's true IQM is the IQM of its pool scores; the true
   unpaired POI of A over B is the mean of ``[a_i > b_j] + [a_i == b_j] / 2`` over all pool pairs ``(i, j)``;
   the true paired POI is the mean over the pool's seeds ``i`` of ``[a_i > b_i] + [a_i == b_i] / 2``.
3. **The experiments.** ``--replications`` times, ``n`` seed indices (10, then 100) are drawn from the pool
   *with* replacement (so the samples are i.i.d. from the population, as the bootstrap assumes; drawing without
   replacement would add a finite-population correction), the same indices for every method (shared seeds, as
   in ``crl-sb3 reproduce``), and each interval is computed as the reproduction does (2000 replications, 95%).
   Coverage is the share of experiments whose interval holds the truth, with its binomial Monte Carlo standard
   error ``sqrt(c (1 - c) / replications)``. The IQM intervals of one method and ``n`` are computed by
   ``curve_intervals`` in chunks of 100 experiments (its epochs), a different bootstrap seed per chunk; each
   column's interval is the one ``scalar_intervals`` gives (see ``curve_intervals``).

Besides the coverage, each POI row gives the share of experiments whose interval lies wholly above 1/2 and
wholly below 1/2: the reproduction's "shown" verdicts for A over B and for B over A.

    python benchmarks/bootstrap_coverage.py [--pool 500] [--epochs 200] [--replications 1000]
        [--cache /work/logs/bootstrap_coverage_pool.npz] [--threads 1] [--seed 0]

Runtime on one core of the project's 2-core machine: the pool of 500 seeds x 4 methods x 200 epochs about 3 min
(once; then cached), the coverage experiments about 2 min of CPU (1000 experiments at each of 10 and 100 seeds;
most of it the 3000 unpaired POI intervals at 100 seeds). On the shared machine at a load of 8 the experiments
took 10 min of wall time for those 2 min of CPU. The output is the same on every run (seeded).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.priors import oracle_prior
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.config import load_config
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task

METHODS = ("rl", "dag", "crl_static", "crl_dynamic")
#: (A, B): P(A > B). The reproduction's comparisons against model-free RL, and the two CRL variants.
PAIRS = (("crl_dynamic", "rl"), ("dag", "rl"), ("crl_dynamic", "crl_static"))
SEEDS = (10, 100)
BOOTSTRAP_REPS = 2000
CONFIDENCE = 0.95
IQM_CHUNK = 100  # experiments per curve_intervals call


def build_pool(pool: int, epochs: int, threads: int) -> np.ndarray:
    """``(methods, pool)`` scores: each seed's mean RL-only evaluation return over its ``epochs`` epochs."""
    cfg = load_config("paper")
    payload = tabular_payload(cfg, oracle_prior(cfg.persona), list(METHODS), run_seeds(0, pool), epochs, threads, None)
    payload["final_episodes"] = 0  # the final evaluation is not used here
    evaluation = tabular_task(payload)["evaluation"]  # (methods, seeds, epochs, modes, metrics)
    returns = evaluation[..., MODES.index("rl_only"), METRICS.index("mean_return")]
    return np.stack([stats.area_under_curve(curves, epochs) for curves in returns])


def load_pool(cache: Path, pool: int, epochs: int, threads: int) -> tuple[np.ndarray, float]:
    """The cached pool if it was built with these settings, else a new one (saved); and the seconds it took."""
    if cache.exists():
        with np.load(cache) as saved:
            if int(saved["pool"]) == pool and int(saved["epochs"]) == epochs and tuple(saved["methods"]) == METHODS:
                return saved["scores"], 0.0
    start = time.perf_counter()
    scores = build_pool(pool, epochs, threads)
    seconds = time.perf_counter() - start
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, scores=scores, pool=pool, epochs=epochs, methods=np.array(METHODS), seconds=seconds)
    return scores, seconds


def paired_poi(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((a > b) + 0.5 * (a == b)))


def unpaired_poi(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((a[:, None] > b[None, :]) + 0.5 * (a[:, None] == b[None, :])))


def probability(p: float) -> str:
    """3 decimals, or enough to tell a probability that rounds to 0 or 1 from it (its interval may be [1, 1])."""
    if 0.0 < 1.0 - p < 5e-4:
        return f"1 - {1.0 - p:.1e}"
    if 0.0 < p < 5e-4:
        return f"{p:.1e}"
    return f"{p:.3f}"


def rate(hits: np.ndarray) -> str:
    c = float(np.mean(hits))
    return f"{c:.3f} ± {math.sqrt(c * (1 - c) / hits.size):.3f}"


def iqm_rows(scores: np.ndarray, indices: np.ndarray, n: int) -> list[list[str]]:
    rows = []
    for k, method in enumerate(METHODS):
        truth = float(stats.iqm(scores[k]))
        samples = scores[k][indices].T  # (n, replications): one experiment per column
        lo, hi = np.empty(samples.shape[1]), np.empty(samples.shape[1])
        for chunk, start in enumerate(range(0, samples.shape[1], IQM_CHUNK)):
            part = slice(start, start + IQM_CHUNK)
            _, lo[part], hi[part] = stats.curve_intervals(
                samples[:, part], reps=BOOTSTRAP_REPS, confidence=CONFIDENCE, seed=chunk
            )
        covered = (lo <= truth) & (truth <= hi)
        rows.append(["IQM", method, f"{truth:.2f}", str(n), rate(covered), f"{np.mean(hi - lo):.2f}", "", ""])
    return rows


def poi_rows(scores: np.ndarray, indices: np.ndarray, n: int) -> list[list[str]]:
    rows = []
    for a_name, b_name in PAIRS:
        a, b = scores[METHODS.index(a_name)], scores[METHODS.index(b_name)]
        for paired in (False, True):
            truth = paired_poi(a, b) if paired else unpaired_poi(a, b)
            bounds = np.array(
                [
                    stats.probability_of_improvement(
                        a[idx], b[idx], reps=BOOTSTRAP_REPS, confidence=CONFIDENCE, seed=r, paired=paired
                    )[1:]
                    for r, idx in enumerate(indices)
                ]
            )
            lo, hi = bounds[:, 0], bounds[:, 1]
            covered = (lo <= truth) & (truth <= hi)
            rows.append(
                [
                    "POI paired" if paired else "POI unpaired",
                    f"{a_name} > {b_name}",
                    probability(truth),
                    str(n),
                    rate(covered),
                    f"{np.mean(hi - lo):.3f}",
                    f"{np.mean(lo > 0.5):.3f}",
                    f"{np.mean(hi < 0.5):.3f}",
                ]
            )
    return rows


def table(rows: list[list[str]], header: list[str]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def main(argv: Any = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pool", type=int, default=500, help="seeds per method in the population")
    parser.add_argument("--epochs", type=int, default=200, help="training epochs per run (the paper: 1500)")
    parser.add_argument("--replications", type=int, default=1000, help="experiments per number of seeds")
    parser.add_argument("--cache", type=Path, default=Path("/work/logs/bootstrap_coverage_pool.npz"))
    parser.add_argument("--threads", type=int, default=1, help="engine threads for the pool")
    parser.add_argument("--seed", type=int, default=0, help="seed of the experiments' draws")
    args = parser.parse_args(argv)
    scores, pool_seconds = load_pool(args.cache, args.pool, args.epochs, args.threads)
    print(
        f"pool: {len(METHODS)} methods x {args.pool} seeds x {args.epochs} epochs "
        + (f"trained in {pool_seconds:.0f} s" if pool_seconds else f"(cached: {args.cache})")
    )
    for k, method in enumerate(METHODS):
        x = scores[k]
        print(f"  {method:<12} IQM {float(stats.iqm(x)):7.2f}  mean {x.mean():7.2f}  sd {x.std(ddof=1):5.2f}")
    corr = np.corrcoef(scores)
    print("  correlation of the scores of one seed across methods (the shared random streams):")
    for a_name, b_name in PAIRS:
        print(f"    {a_name} vs {b_name}: {corr[METHODS.index(a_name), METHODS.index(b_name)]:+.2f}")
    rng = np.random.default_rng(args.seed)
    rows: list[list[str]] = []
    start = time.perf_counter()
    for n in SEEDS:
        indices = rng.integers(0, args.pool, size=(args.replications, n))  # with replacement, shared by methods
        rows += iqm_rows(scores, indices, n)
        rows += poi_rows(scores, indices, n)
    seconds = time.perf_counter() - start
    print(
        f"\n{args.replications} experiments per number of seeds, {BOOTSTRAP_REPS} bootstrap replications, "
        f"nominal {CONFIDENCE:.0%} ({seconds:.0f} s)\n"
    )
    header = ["interval", "of", "truth", "seeds", "coverage ± MC SE", "mean width", "lo > 1/2", "hi < 1/2"]
    order = sorted(range(len(rows)), key=lambda i: (rows[i][0].split()[0], rows[i][1], rows[i][0], int(rows[i][3])))
    print(table([rows[i] for i in order], header))


if __name__ == "__main__":
    main()
