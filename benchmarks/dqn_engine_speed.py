"""The batched DQN engine vs CRLDQN through SB3, measured side by side in one run.

* SB3: one ``run_dqn_protocol`` run (CRLDQN with ``DQN_DEFAULTS``, the epoch protocol), the
  reference path of ``crl-sb3 reproduce --dqn-engine sb3``; measured before and after the
  engine, and the mean of the two is the baseline (the machines are shared and noisy);
* engine: ``crl_sb3.engine.dqn.run_dqn`` with 1, 4, 10, 20 and 40 runs in one process (one
  thread and two), and 40 runs split over two processes as ``crl-sb3 reproduce`` runs them.

Prints training env steps per second (all runs together), the ratio to SB3's single run, and
the projected time of the paper's DQN protocol (4 methods x 10 seeds x 1,500 epochs x 30
episodes) at the measured rate.

    python benchmarks/dqn_engine_speed.py [--epochs 6]
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from crl_sb3.engine.dqn import DQNRunSpec, run_dqn
from crl_sb3.priors import oracle_prior, prior_actions

METHODS = ("rl", "dag", "crl_static", "crl_dynamic")
#: env steps of one run of the paper's protocol (1,500 epochs x 30 episodes): the mean of the
#: paper run's 40 DQN runs (1.81-2.02 million, docs/reproduction.md)
PAPER_STEPS_PER_RUN = 1_904_000


def sb3_rate(epochs: int, prior: np.ndarray) -> float:
    import torch

    from crl_sb3.reproduce.dqn_protocol import run_dqn_protocol

    torch.set_num_threads(1)
    start = time.perf_counter()
    result = run_dqn_protocol(
        "crl_dynamic", 0, prior, epochs=epochs, episodes_per_epoch=30, eval_episodes=1, final_episodes=1
    )
    return result.steps / (time.perf_counter() - start)


def specs(n: int, epochs: int, prior: np.ndarray, offset: int = 0) -> list[DQNRunSpec]:
    return [
        DQNRunSpec(METHODS[i % 4], seed=offset + i, prior=prior, epochs=epochs, eval_episodes=0, final_episodes=0)
        for i in range(n)
    ]


def engine_rate(n: int, epochs: int, prior: np.ndarray, threads: int) -> float:
    result = run_dqn(specs(n, epochs, prior), n_threads=threads)
    return float(result.steps.sum()) / result.info["train_seconds"]


def _shard(args: tuple[int, int, int, np.ndarray]) -> tuple[int, float]:
    n, epochs, offset, prior = args
    start = time.perf_counter()
    result = run_dqn(specs(n, epochs, prior, offset), n_threads=1)
    return int(result.steps.sum()), time.perf_counter() - start


def _warm(prior: np.ndarray) -> None:
    run_dqn(specs(1, 1, prior))  # each worker loads the compiled kernels before the clock starts


def two_process_rate(n: int, epochs: int, prior: np.ndarray) -> float:
    # spawned: a forked child of a process whose numba kernels started OpenMP threads aborts
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=context, initializer=_warm, initargs=(prior,)) as pool:
        list(pool.map(_shard, [(1, 1, 0, prior)] * 2))  # both workers started and warm
        start = time.perf_counter()
        shards = list(pool.map(_shard, [(n // 2, epochs, 0, prior), (n - n // 2, epochs, n // 2, prior)]))
        wall = time.perf_counter() - start
    return sum(steps for steps, _ in shards) / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=6, help="epochs of 30 episodes per run (default 6)")
    args = parser.parse_args()
    prior = prior_actions(oracle_prior("default"))
    run_dqn(specs(1, 1, prior))  # compile the kernels
    before = sb3_rate(args.epochs, prior)
    rows = []
    for threads in (1, 2):
        for n in (1, 4, 10, 20, 40):
            rows.append(
                (
                    f"{n} runs, 1 process, {threads} thread{'s' if threads > 1 else ''}",
                    n,
                    engine_rate(n, args.epochs, prior, threads),
                )
            )
    rows.append(("40 runs, 2 processes x 1 thread", 40, two_process_rate(40, args.epochs, prior)))
    torch_adam = run_dqn(specs(20, args.epochs, prior), n_threads=1, adam="fused")
    rows.append(
        ("20 runs, 1 thread, torch's fused Adam", 20, float(torch_adam.steps.sum()) / torch_adam.info["train_seconds"])
    )
    after = sb3_rate(args.epochs, prior)
    sb3 = (before + after) / 2
    print(f"SB3 CRLDQN, one run: {sb3:,.0f} env steps/s (before {before:,.0f}, after {after:,.0f})")
    print(f"{'batched engine':<36} {'steps/s (all runs)':>18} {'x SB3':>8} {'paper DQN protocol':>19}")
    for name, _n, rate in rows:
        paper_min = 40 * PAPER_STEPS_PER_RUN / rate / 60
        print(f"{name:<36} {rate:>18,.0f} {rate / sb3:>8.1f} {paper_min:>16.1f} min")
    print(
        f"SB3, 40 runs on 2 workers: {40 * PAPER_STEPS_PER_RUN / (2 * sb3) / 3600:.1f} h for the paper's DQN protocol"
    )


if __name__ == "__main__":
    main()
