"""Fit the default persona to the paper's random-policy statistics (SPEC section 3).

Usage::

    python experiments/calibrate_default_persona.py [--out crl_sb3/envs/data/default_persona.json]

Minimizes, over the 41 parameters of the factored patient model (box bounds from
``PARAM_SPECS``), with L-BFGS-B:

* KL(target || model) of the random policy's unforced state visitation (exact);
* squared hinge penalties for the effect signs vs EasyPrompt, the performance scale
  (optimal return, random return), the random-policy episode length and the plausibility
  caps of :class:`~crl_sb3.envs.calibration.CalibrationTargets`;
* a small pull towards the clinically motivated starting point ``PRIOR``.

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

from crl_sb3.envs.calibration import (
    EXPECTED_SIGNS,
    TARGET_VISITATION,
    CalibrationTargets,
    calibration_report,
    plausibility_violations,
    random_policy,
)
from crl_sb3.envs.patient import PARAM_NAMES, PARAM_SPECS, PatientParams, compile_params
from crl_sb3.envs.session import SessionModel, SessionRules

#: A clinically motivated starting point (logit scale), before any fitting.
PRIOR: dict[str, float] = dict(
    conf_base_clear=-2.0,
    conf_base_confused=0.5,
    conf_act_Moderate=0.5,
    conf_act_Difficult=1.2,
    conf_act_Repeat=0.0,
    conf_act_Explain=0.0,
    conf_act_Comfort=0.0,
    conf_fix_Repeat=-1.5,
    conf_fix_Explain=-2.0,
    conf_fix_Comfort=-0.3,
    rel_cut_ir=1.0,
    rel_gap_rr=0.8,
    rel_prev_IR=0.5,
    rel_prev_RR=1.0,
    rel_neg=-0.8,
    rel_pos=0.5,
    rel_confused=-1.0,
    rel_act_Moderate=0.3,
    rel_act_Difficult=0.0,
    rel_act_Repeat=-0.8,
    rel_act_Explain=-0.3,
    rel_act_Comfort=-1.0,
    emo_cut_neu=-1.5,
    emo_gap_pos=3.5,
    emo_prev_Neg=-1.0,
    emo_prev_Pos=1.0,
    emo_confused=-0.8,
    emo_rel_IR=0.3,
    emo_rel_RR=0.6,
    emo_act_Moderate=0.0,
    emo_act_Difficult=-0.3,
    emo_act_Repeat=-0.4,
    emo_act_Explain=-0.1,
    emo_act_Comfort=-0.3,
    emo_comfort_neg=1.5,
    choice_stop_base=-2.0,
    choice_stop_neg=1.0,
    choice_stop_confused=0.0,
    choice_new_base=-0.5,
    choice_new_neg=0.0,
    choice_new_confused=0.5,
)

TARGETS = CalibrationTargets()
_PRIOR_VEC = np.array([PRIOR[n] for n in PARAM_NAMES])
_RANDOM = random_policy()


def objective(x: np.ndarray) -> float:
    """The penalized fitting loss at parameter vector ``x``."""
    params = PatientParams.from_vector(x)
    patient = compile_params(params)
    model = SessionModel(patient, rules=SessionRules())
    ev = model.evaluate(_RANDOM)
    q = ev.unforced_visits / ev.unforced_visits.sum()
    kl = float(np.sum(TARGET_VISITATION * np.log(TARGET_VISITATION / np.maximum(q, 1e-12))))
    effects = model.robot_reward - model.robot_reward[:, :1]
    sign = sum(
        float(np.sum(np.maximum(TARGETS.sign_margin - EXPECTED_SIGNS[a] * effects[:, a], 0) ** 2))
        for a in EXPECTED_SIGNS
    )
    opt = model.optimal().value
    lo, hi = TARGETS.length_range
    scale = (
        max(TARGETS.optimal_min - opt, 0.0) ** 2 / 100.0
        + max(ev.expected_return - TARGETS.random_max, 0.0) ** 2 / 100.0
        + max(lo - ev.expected_length, 0.0) ** 2
        + max(ev.expected_length - hi, 0.0) ** 2
    )
    caps = float(np.sum(plausibility_violations(params, patient, TARGETS) ** 2))
    prior = float(np.sum((x - _PRIOR_VEC) ** 2))
    return 10.0 * kl + sign + scale + 100.0 * caps + 1e-3 * prior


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
    bounds = [(PARAM_SPECS[n].lower, PARAM_SPECS[n].upper) for n in PARAM_NAMES]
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
