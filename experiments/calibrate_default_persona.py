"""Fit the default persona to the paper's random-policy statistics (SPEC section 3).

Usage::

    python experiments/calibrate_default_persona.py [--out crl_sb3/envs/data/default_persona.json]

Minimizes, over the 41 parameters of the factored patient model (box bounds from
``PARAM_SPECS``), with L-BFGS-B:

* KL(target || model) of the random policy's unforced state visitation (exact), the target
  being the A_3 Count column;
* squared hinge penalties for the effect signs vs EasyPrompt, the performance scale
  (optimal return, random return), the random-policy episode length and the plausibility
  caps of :class:`~crl_sb3.calibration.objective.CalibrationTargets`;
* a small pull towards the clinically motivated starting point ``PRIOR``.

The loss is :class:`~crl_sb3.calibration.objective.CalibrationObjective` (shared with
``experiments/calibrate_ensemble.py``), evaluated one model at a time through ``SessionModel``.

Every quantity is computed exactly on the augmented session state, so the fit is
deterministic. It takes a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from crl_sb3.calibration import (
    PRIOR,
    TARGET_VISITATION,
    CalibrationObjective,
    CalibrationTargets,
    calibration_report,
    param_bounds,
)
from crl_sb3.envs.patient import PARAM_NAMES, PatientParams, compile_params

TARGETS = CalibrationTargets()
_PRIOR_VEC = np.array([PRIOR[n] for n in PARAM_NAMES])
#: The penalized fitting loss at a parameter vector (``crl_sb3.calibration``, shared with
#: the simulator ensemble's fit), against the A_3 counts, pulled towards ``PRIOR``.
objective = CalibrationObjective(target=TARGET_VISITATION, targets=TARGETS, anchor=_PRIOR_VEC, anchor_weight=1e-3)


def _shifted(args: tuple[np.ndarray, int, float]) -> float:
    x, i, h = args
    y = x.copy()
    y[i] += h
    return objective(y)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="crl_sb3/envs/data/default_persona.json")
    parser.add_argument("--maxiter", type=int, default=400)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    bounds = param_bounds()
    x0 = np.clip(_PRIOR_VEC, [b[0] for b in bounds], [b[1] for b in bounds])
    h = 1e-5
    start = time.time()
    # one process: plain map (also what works when the script is imported by path)
    pool = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    mapper = pool.map if pool is not None else map

    def fun_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        f0 = objective(x)
        shifted = list(mapper(_shifted, [(x, i, h) for i in range(len(x))]))
        return f0, (np.array(shifted) - f0) / h

    iteration = [0]

    def report(xk: np.ndarray) -> None:
        iteration[0] += 1
        if iteration[0] % 10 == 0:
            print(f"iter {iteration[0]:4d}  loss {objective(xk):.5f}  ({time.time() - start:.0f} s)", flush=True)

    try:
        result = minimize(
            fun_and_grad,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            callback=report,
            options={"maxiter": args.maxiter},
        )
    finally:
        if pool is not None:
            pool.shutdown()
    params = PatientParams.from_vector(result.x)
    report_ = calibration_report(compile_params(params, name="default"))
    doc = {
        "description": "Calibrated default persona of ReminiscenceTherapy-v0 (a reconstruction; "
        "see docs/env.md). Written by experiments/calibrate_default_persona.py.",
        "params": {n: round(float(v), 6) for n, v in params.items()},
        "fit": {
            "loss": float(result.fun),
            "iterations": int(result.nit),
            "message": str(result.message),
            "seconds": round(time.time() - start, 1),
        },
        "figures": report_.as_dict(),
    }
    Path(args.out).write_text(json.dumps(doc, indent=1, default=float) + "\n")
    print(
        json.dumps(doc["fit"]),
        json.dumps({k: v for k, v in doc["figures"].items() if k != "visitation"}, default=float),
    )


if __name__ == "__main__":
    main()
