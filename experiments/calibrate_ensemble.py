"""Fit the simulator ensemble to the paper's pooled counts (docs/env.md, "The simulator ensemble").

Usage::

    python experiments/calibrate_ensemble.py [--out crl_sb3/envs/data/ensemble]

Runs :func:`crl_sb3.calibration.simulator_ensemble.build_ensemble` with the shipped
:class:`~crl_sb3.calibration.simulator_ensemble.EnsembleConfig`: the best fit to the pooled A_3 + A_4 + A_5
counts, the noise floor of the counts at its prediction, the randomize-then-optimize
candidates, their admission, and the pick of ``K`` diverse admissible fits. It writes
``fit-01.json`` ... (the format of ``default_persona.json``, registered as the personas of
``crl_sb3.envs.patient.ENSEMBLE_PERSONAS``) and ``summary.json`` (noise floor, admission limit,
every candidate's figures), then prints a table.

Deterministic (every draw is seeded, every figure exact) and single-process: it pins the BLAS
to one thread so that the floating-point sums, hence the fits, do not depend on the machine's
core count. A few minutes on one core.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from crl_sb3.calibration.simulator_ensemble import (  # noqa: E402
    ADMISSION_TARGETS,
    BOUND_WIDTH,
    FIT_MARGIN,
    Ensemble,
    EnsembleConfig,
    build_ensemble,
    persona_document,
)
from crl_sb3.envs.patient import ENSEMBLE_PERSONAS  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "crl_sb3" / "envs" / "data" / "ensemble"


def summary_document(ens: Ensemble, seconds: float, cpu_seconds: float) -> dict[str, object]:
    """Everything the fit decided, for ``summary.json``."""
    ok = ens.admissible()
    scaled = ens.vectors / BOUND_WIDTH
    return {
        "description": "The simulator ensemble's fit (docs/env.md, 'The simulator ensemble'). "
        "Written by experiments/calibrate_ensemble.py.",
        "config": dataclasses.asdict(ens.config),
        "admission_targets": dataclasses.asdict(ADMISSION_TARGETS),
        "fit_margin": FIT_MARGIN,
        "noise_floor": ens.floor.as_dict(),
        "tv_best": ens.assessments[0].tv_pooled,
        "tv_limit": ens.tv_limit,
        "seconds": round(seconds, 1),
        "cpu_seconds": round(cpu_seconds, 1),
        "picked": {ENSEMBLE_PERSONAS[i]: row for i, row in enumerate(ens.picked)},
        "candidates": [
            {
                "row": row,
                "what": "best fit" if row == 0 else f"candidate {row}",
                "loss": run.loss,
                "iterations": run.iterations,
                "admissible": ok[row],
                "failures": a.failures(ens.tv_limit),
                "distance_to_best": float(np.linalg.norm(scaled[row] - scaled[0])),
                **a.as_dict(),
            }
            for row, (run, a) in enumerate(zip(ens.runs, ens.assessments))
        ],
    }


def print_table(ens: Ensemble) -> None:
    """The picked fits, one row each."""
    ok = ens.admissible()
    scaled = ens.vectors / BOUND_WIDTH
    print(
        f"\nnoise floor (n = {ens.floor.n}, {ens.floor.n_boot} resamples): mean TV {ens.floor.mean:.4f}, "
        f"95th percentile {ens.floor.q95:.4f}; admission: TV <= {ens.assessments[0].tv_pooled:.4f} + "
        f"{ens.floor.q95:.4f} = {ens.tv_limit:.4f}"
    )
    print(f"admissible: {sum(ok)} of {len(ok)} fits (the best and {len(ok) - 1} candidates)\n")
    print(
        f"{'persona':<8} {'row':>3} {'TV pool':>8} {'TV A3':>7} {'optimal':>8} {'random':>8} {'length':>7} "
        f"{'bounds':>6} {'dist':>5}"
    )
    for i, row in enumerate(ens.picked):
        a = ens.assessments[row]
        print(
            f"{ENSEMBLE_PERSONAS[i]:<8} {row:>3} {a.tv_pooled:>8.4f} {a.tv_a3:>7.4f} {a.optimal_return:>8.1f} "
            f"{a.random_return:>8.1f} {a.random_length:>7.2f} {len(a.params_at_bounds):>6} "
            f"{np.linalg.norm(scaled[row] - scaled[0]):>5.2f}"
        )
    rejected = [(row, a.failures(ens.tv_limit)) for row, a in enumerate(ens.assessments) if not ok[row]]
    for row, why in rejected:
        print(f"candidate {row} not admitted: {'; '.join(why)}")


def main(argv: list[str] | None = None) -> None:
    defaults = EnsembleConfig()
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of the persona files")
    parser.add_argument("--candidates", type=int, default=defaults.n_candidates)
    parser.add_argument("--maxiter-best", type=int, default=defaults.maxiter_best)
    parser.add_argument("--maxiter-candidate", type=int, default=defaults.maxiter_candidate)
    parser.add_argument("--size", type=int, default=defaults.size, help="fits to pick (at most the persona names)")
    args = parser.parse_args(argv)
    if not 1 <= args.size <= len(ENSEMBLE_PERSONAS):
        parser.error(f"--size must be in [1, {len(ENSEMBLE_PERSONAS)}]")
    config = dataclasses.replace(
        defaults,
        size=args.size,
        n_candidates=args.candidates,
        maxiter_best=args.maxiter_best,
        maxiter_candidate=args.maxiter_candidate,
    )
    start, cpu_start = time.perf_counter(), time.process_time()
    ens = build_ensemble(config, log=lambda line: print(f"[{time.perf_counter() - start:6.0f} s] {line}", flush=True))
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu_start
    args.out.mkdir(parents=True, exist_ok=True)
    for i, row in enumerate(ens.picked):
        name = ENSEMBLE_PERSONAS[i]
        doc = persona_document(ens, row, name)
        (args.out / f"{name}.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    summary = summary_document(ens, seconds, cpu_seconds)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    print_table(ens)
    print(f"\nwrote {len(ens.picked)} personas and summary.json to {args.out}")
    print(f"{seconds:.0f} s, {cpu_seconds:.0f} s CPU")


if __name__ == "__main__":
    main()
