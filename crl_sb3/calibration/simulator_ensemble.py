"""The simulator ensemble: several admissible fits of the patient model to the pooled counts.

The default persona is one fit, to the A_3 counts only. The paper's counts pin the patient
model down only so far: many parameter vectors match them about equally well, within the
sampling noise of 9,292 steps. The ensemble ships ``K`` of them (personas ``fit-01``, ...,
[`ENSEMBLE_PERSONAS`][crl_sb3.envs.patient.ENSEMBLE_PERSONAS]), so that a result can be checked
for robustness to what the data do not determine.

How the fits are made ([`build_ensemble`][], run by ``experiments/calibrate_ensemble.py``):

1. **Targets fixed before fitting.** The pooled visitation
   ([`TARGET_POOLED_VISITATION`][crl_sb3.calibration.targets.TARGET_POOLED_VISITATION]), the
   sign pattern, and the performance scale and plausibility caps of [`ADMISSION_TARGETS`][]
   (the default persona's [`CalibrationTargets`][crl_sb3.calibration.objective.CalibrationTargets],
   unchanged), within the bounds of
   [`PARAM_SPECS`][crl_sb3.envs.patient.PARAM_SPECS]. The fits aim at [`FIT_TARGETS`][], the
   same tightened by [`FIT_MARGIN`][], so that the soft penalties of the loss end inside the
   hard admission criteria.
2. **The best fit**: [`CalibrationObjective`][crl_sb3.calibration.objective.CalibrationObjective]
   against the pooled counts (L-BFGS-B, warm-started from the default persona).
3. **The noise floor** of the counts at the best fit's predicted visitation
   ([`noise_floor`][crl_sb3.calibration.noise.noise_floor]); the admission limit on the TV is
   ``TV(best) + q95``.
4. **Candidates** (randomize-then-optimize): each fits a bootstrap resample of the pooled
   counts (multinomial, n = 9,292), starting from the best fit and pulled towards a random
   anchor around it (each parameter moved by ``spread`` times its bound width, Gaussian), for
   a fixed budget of L-BFGS-B iterations. The resample carries the counts' sampling noise, the
   anchor explores the directions the counts do not determine; a candidate moves along those
   until the loss of fit stops it.
5. **Admission** ([`FitAssessment`][]), against the *actual* pooled counts: TV within the
   limit, signs 18/18 for Repeat, Explain and Comfort, the performance scale and every cap of
   [`ADMISSION_TARGETS`][].
6. **Picking K**: the best fit first, then repeatedly the admissible candidate farthest (in
   parameters scaled by their bound widths) from those already picked, each checked just
   before it is taken for more than half of the optimal policy's simulated returns above 150
   ([`simulated_share`][]).

Everything is exact or seeded, so [`build_ensemble`][] is deterministic. The targets, caps and
bounds are the default persona's; the procedure's knobs ([`EnsembleConfig`][]: the anchors'
spread, the pull's weight, the iteration budgets) were chosen in trial runs, on the admission
rate and the spread of the fits.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from crl_sb3.calibration.noise import NoiseFloor, noise_floor
from crl_sb3.calibration.objective import (
    CalibrationObjective,
    CalibrationTargets,
    param_bounds,
    params_at_bounds,
    plausibility_violations,
)
from crl_sb3.calibration.targets import (
    PAPER_POOLED_TOTAL,
    TARGET_POOLED_VISITATION,
    TARGET_VISITATION,
    calibration_report,
    signs_ok,
    total_variation,
)
from crl_sb3.envs.patient import (
    ENSEMBLE_PERSONAS,
    PatientParams,
    compile_params,
    default_params,
)
from crl_sb3.envs.reference import dp_policy, effect_vs_easy, random_policy, simulate
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.session import SessionModel, SessionRules

#: The admission criteria of a fit, fixed before fitting: the default persona's targets
#: (optimal return >= 170, random return <= 20, random-policy length in [15, 25] rounds and
#: every plausibility cap), unchanged.
ADMISSION_TARGETS = CalibrationTargets()

#: How much tighter than [`ADMISSION_TARGETS`][] the fits aim (the loss's penalties are soft,
#: so a fit ends a little past the bounds it aims at): optimal return +2, random return -2,
#: episode length 0.25 rounds inside each end, and every cap 0.01 lower.
FIT_MARGIN: dict[str, float] = {"optimal": 2.0, "random": 2.0, "length": 0.25, "cap": 0.01}


def _tightened(t: CalibrationTargets, margin: dict[str, float]) -> CalibrationTargets:
    lo, hi = t.length_range
    caps = {f.name: getattr(t, f.name) - margin["cap"] for f in dataclasses.fields(t) if f.name.startswith("cap_")}
    return dataclasses.replace(
        t,
        optimal_min=t.optimal_min + margin["optimal"],
        random_max=t.random_max - margin["random"],
        length_range=(lo + margin["length"], hi - margin["length"]),
        **caps,
    )


#: The targets the fits aim at: [`ADMISSION_TARGETS`][] tightened by [`FIT_MARGIN`][].
FIT_TARGETS = _tightened(ADMISSION_TARGETS, FIT_MARGIN)

_BOUNDS = np.array(param_bounds())
_LOWER, _UPPER = _BOUNDS[:, 0], _BOUNDS[:, 1]
#: Each parameter's bound width: the unit of the anchors' spread and of the diversity distance.
BOUND_WIDTH: np.ndarray = _UPPER - _LOWER
BOUND_WIDTH.setflags(write=False)


@dataclass(frozen=True)
class EnsembleConfig:
    """The knobs of [`build_ensemble`][] (the shipped ensemble uses the defaults).

    :param size: fits to ship, ``K`` (the best fit included).
    :param n_candidates: candidates to fit (more than ``size``: some may not be admitted).
    :param seed: the seed of the bootstrap resamples, the anchors and the noise floor.
    :param maxiter_best: L-BFGS-B iterations of the best fit.
    :param maxiter_candidate: L-BFGS-B iterations of each candidate.
    :param spread: std of the anchors around the best fit, in bound widths.
    :param anchor_weight: weight of a candidate's pull towards its anchor (parameters in
        bound widths, replacing the best fit's pull towards the prior).
    :param prior_weight: weight of the best fit's pull towards
        [`PRIOR`][crl_sb3.calibration.objective.PRIOR] (logit scale; the default persona's 1e-3).
    :param n_boot: resamples of the noise floor.
    """

    size: int = len(ENSEMBLE_PERSONAS)
    n_candidates: int = 13
    seed: int = 15
    maxiter_best: int = 150
    maxiter_candidate: int = 30
    spread: float = 0.15
    anchor_weight: float = 0.3
    prior_weight: float = 1e-3
    n_boot: int = 4000


@dataclass(frozen=True)
class FitAssessment:
    """The admission figures of one fit (exact, against the pooled counts; the share is simulated).

    :param tv_pooled: TV of the random policy's unforced visitation to the pooled counts.
    :param tv_a3: the same to the A_3 counts (what the default persona was fitted to).
    :param optimal_return: optimal expected return (rule on).
    :param random_return: the random policy's expected return (rule on).
    :param random_length: its expected episode length.
    :param signs_ok: states (of 18) with the expected sign, per action.
    :param max_violation: the largest excess over a plausibility cap of [`ADMISSION_TARGETS`][].
    :param params_at_bounds: parameters on a bound of ``PARAM_SPECS``.
    :param share_above_150: share of the optimal policy's simulated returns above 150 (see
        [`simulated_share`][]), or ``None`` if not simulated.
    :param share_episodes: episodes behind ``share_above_150``.
    """

    tv_pooled: float
    tv_a3: float
    optimal_return: float
    random_return: float
    random_length: float
    signs_ok: dict[str, int]
    max_violation: float
    params_at_bounds: tuple[str, ...]
    share_above_150: float | None = None
    share_episodes: int = 0

    def failures(self, tv_limit: float, targets: CalibrationTargets = ADMISSION_TARGETS) -> list[str]:
        """The admission criteria this fit fails (empty: admissible).

        TV within ``tv_limit``; signs 18/18 for Repeat, Explain and Comfort; optimal return >=
        ``targets.optimal_min``; random return <= ``targets.random_max``; random-policy length in
        ``targets.length_range``; no plausibility cap exceeded; and, if simulated, more than half
        of the optimal policy's returns above 150 (SPEC section 3) by a 3.3-sigma margin.

        :param tv_limit: the largest admissible ``tv_pooled``.
        :param targets: the performance scale and caps.
        """
        lo, hi = targets.length_range
        out = []
        if not self.tv_pooled <= tv_limit:
            out.append(f"TV {self.tv_pooled:.4f} > {tv_limit:.4f}")
        if any(v != 18 for v in self.signs_ok.values()):
            out.append(f"signs {self.signs_ok}")
        if not self.optimal_return >= targets.optimal_min:
            out.append(f"optimal {self.optimal_return:.1f} < {targets.optimal_min:g}")
        if not self.random_return <= targets.random_max:
            out.append(f"random {self.random_return:.1f} > {targets.random_max:g}")
        if not lo <= self.random_length <= hi:
            out.append(f"length {self.random_length:.2f} outside [{lo:g}, {hi:g}]")
        if self.max_violation > 0:
            out.append(f"cap exceeded by {self.max_violation:.4f}")
        if self.share_above_150 is not None:
            p, n = self.share_above_150, self.share_episodes
            if not p - 3.29 * math.sqrt(p * (1 - p) / n) > 0.5:
                out.append(f"share of optimal returns > 150 {p:.3f} not above one half (3.3 sigma, {n} episodes)")
        return out

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly figures."""
        return {
            "tv_pooled": self.tv_pooled,
            "tv_a3": self.tv_a3,
            "optimal_return": self.optimal_return,
            "random_return": self.random_return,
            "random_length": self.random_length,
            "signs_ok": dict(self.signs_ok),
            "max_violation": self.max_violation,
            "params_at_bounds": list(self.params_at_bounds),
            "share_above_150": self.share_above_150,
            "share_episodes": self.share_episodes,
        }


def assess(params: PatientParams, targets: CalibrationTargets = ADMISSION_TARGETS) -> FitAssessment:
    """The [`FitAssessment`][] of ``params``, through ``SessionModel`` (the reference path).

    :param params: the fit.
    :param targets: the caps to check.
    """
    patient = compile_params(params)
    model = SessionModel(patient, rules=SessionRules())
    ev = model.evaluate(random_policy())
    return FitAssessment(
        tv_pooled=total_variation(ev.unforced_visits, TARGET_POOLED_VISITATION),
        tv_a3=total_variation(ev.unforced_visits, TARGET_VISITATION),
        optimal_return=model.optimal().value,
        random_return=float(ev.expected_return),
        random_length=float(ev.expected_length),
        signs_ok=signs_ok(effect_vs_easy(patient)),
        max_violation=float(plausibility_violations(params, patient, targets).max()),
        params_at_bounds=params_at_bounds(params),
    )


def unforced_visitation(params: PatientParams) -> np.ndarray:
    """The random policy's predicted unforced visitation (normalized) of a fit."""
    ev = SessionModel(compile_params(params), rules=SessionRules()).evaluate(random_policy())
    return ev.unforced_visits / ev.unforced_visits.sum()


#: Episodes and seed of the simulated share of optimal returns above 150 (as in the tests of
#: the default persona).
SHARE_EPISODES, SHARE_SEED = 2000, 7


def simulated_share(params: PatientParams, episodes: int = SHARE_EPISODES, seed: int = SHARE_SEED) -> float:
    """Share of the optimal policy's returns above 150 over ``episodes`` seeded env sessions."""
    patient = compile_params(params)
    solution = SessionModel(patient, rules=SessionRules()).optimal()
    result = simulate(ReminiscenceTherapyEnv(persona=patient), dp_policy(solution), episodes, seed=seed)
    return float((result.returns > 150).mean())


@dataclass
class FitRun:
    """One L-BFGS-B run.

    :param x: the fitted parameter vector.
    :param loss: its loss.
    :param iterations: L-BFGS-B iterations.
    :param evaluations: loss-and-gradient evaluations.
    :param message: the optimizer's message.
    :param seconds: wall time.
    """

    x: np.ndarray
    loss: float
    iterations: int
    evaluations: int
    message: str
    seconds: float


def minimize_loss(objective: CalibrationObjective, x0: np.ndarray, maxiter: int) -> FitRun:
    """L-BFGS-B within the calibration bounds, the gradient by vectorized finite differences.

    The result is rounded to 6 decimals, the precision of the shipped files, so that every
    figure computed from it is the figure of the shipped persona.
    """
    from scipy.optimize import minimize  # the calibrate extra

    start = time.perf_counter()
    x0 = np.clip(np.asarray(x0, dtype=float), _LOWER, _UPPER)
    result = minimize(
        objective.value_and_grad,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=list(zip(_LOWER, _UPPER)),
        options={"maxiter": int(maxiter)},
    )
    return FitRun(
        x=np.round(np.clip(result.x, _LOWER, _UPPER), 6),
        loss=float(result.fun),
        iterations=int(result.nit),
        evaluations=int(result.nfev),
        message=str(result.message),
        seconds=time.perf_counter() - start,
    )


@dataclass(frozen=True, eq=False)
class Candidate:
    """One randomize-then-optimize problem: a bootstrap resample of the counts and an anchor.

    :param index: its number (1, 2, ...), part of its seed.
    :param counts: the resampled pooled counts, shape ``(18,)``.
    :param anchor: the point its loss pulls towards, shape ``(41,)`` (it starts from the best fit).
    """

    index: int
    counts: np.ndarray
    anchor: np.ndarray

    def objective(self, config: EnsembleConfig) -> CalibrationObjective:
        """The candidate's loss: the resample's visitation, pulled towards the anchor."""
        return CalibrationObjective(
            target=self.counts / self.counts.sum(),
            targets=FIT_TARGETS,
            anchor=self.anchor,
            anchor_weight=config.anchor_weight,
            anchor_scale=BOUND_WIDTH,
        )


def make_candidate(index: int, best: np.ndarray, config: EnsembleConfig) -> Candidate:
    """The ``index``-th candidate problem around the best fit ``best`` (seeded by ``config.seed``)."""
    rng = np.random.default_rng([config.seed, index])
    counts = rng.multinomial(PAPER_POOLED_TOTAL, TARGET_POOLED_VISITATION).astype(float)
    if np.any(counts == 0):  # pragma: no cover - probability below 1e-20 at these counts
        raise ValueError("a bootstrap resample has an empty state; choose another seed")
    anchor = np.clip(best + config.spread * BOUND_WIDTH * rng.standard_normal(len(best)), _LOWER, _UPPER)
    return Candidate(index, counts, anchor)


def pick_diverse(
    vectors: np.ndarray,
    admissible: Sequence[bool],
    k: int,
    first: int = 0,
    accept: Callable[[int], bool] | None = None,
) -> list[int]:
    """Greedy farthest-point selection of ``k`` admissible rows, starting with ``first``.

    Distances are Euclidean in parameters divided by their bound widths.

    :param vectors: parameter vectors, shape ``(M, 41)``.
    :param admissible: which rows may be picked.
    :param k: how many to pick (fewer if fewer are admissible).
    :param first: the row picked first (it must be admissible).
    :param accept: a last, costlier check of a row about to be picked (a refused row is
        passed over for good).
    """
    scaled = np.asarray(vectors, dtype=float) / BOUND_WIDTH
    ok = np.array(admissible, dtype=bool)
    if not ok[first] or (accept is not None and not accept(first)):
        raise ValueError("the first pick must be admissible")
    picked = [first]
    dist = np.linalg.norm(scaled - scaled[first], axis=1)
    while len(picked) < k:
        dist_ok = np.where(ok, dist, -np.inf)
        dist_ok[picked] = -np.inf
        nxt = int(np.argmax(dist_ok))
        if not np.isfinite(dist_ok[nxt]):
            break
        if accept is not None and not accept(nxt):
            ok[nxt] = False
            continue
        picked.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(scaled - scaled[nxt], axis=1))
    return picked


@dataclass
class Ensemble:
    """What [`build_ensemble`][] produced.

    :param config: its knobs.
    :param best: the best fit's run.
    :param floor: the noise floor at the best fit's visitation.
    :param tv_limit: the admission limit on the TV to the pooled counts.
    :param vectors: every fit's parameters, the best first then the candidates, ``(1 + M, 41)``.
    :param runs: their runs.
    :param assessments: their admission figures.
    :param picked: the rows shipped, in order (``fit-01`` first).
    """

    config: EnsembleConfig
    best: FitRun
    floor: NoiseFloor
    tv_limit: float
    vectors: np.ndarray
    runs: list[FitRun]
    assessments: list[FitAssessment]
    picked: list[int]

    def admissible(self) -> list[bool]:
        """Which fits pass every admission criterion."""
        return [not a.failures(self.tv_limit) for a in self.assessments]

    def params(self, row: int) -> PatientParams:
        """The parameters of fit ``row``."""
        return PatientParams.from_vector(self.vectors[row])


def build_ensemble(config: EnsembleConfig | None = None, log: Callable[[str], None] = print) -> Ensemble:
    """Fit the best fit, the noise floor and the candidates, and pick ``config.size`` fits.

    :param config: the knobs (default: the shipped ensemble's).
    :param log: where progress lines go.
    """
    config = config or EnsembleConfig()
    best_objective = CalibrationObjective(
        target=TARGET_POOLED_VISITATION, targets=FIT_TARGETS, anchor_weight=config.prior_weight
    )
    best = minimize_loss(best_objective, default_params().vector(), config.maxiter_best)
    log(f"best fit: loss {best.loss:.5f}, {best.iterations} iterations, {best.seconds:.0f} s ({best.message})")
    best_params = PatientParams.from_vector(best.x)
    floor = noise_floor(unforced_visitation(best_params), PAPER_POOLED_TOTAL, config.n_boot, random_state=config.seed)
    best_tv = assess(best_params).tv_pooled
    tv_limit = best_tv + floor.q95
    log(f"noise floor: mean {floor.mean:.4f}, q95 {floor.q95:.4f}; TV limit {best_tv:.4f} + {floor.q95:.4f}")
    runs = [best]
    for j in range(1, config.n_candidates + 1):
        cand = make_candidate(j, best.x, config)
        run = minimize_loss(cand.objective(config), best.x, config.maxiter_candidate)
        runs.append(run)
        log(f"candidate {j:2d}: loss {run.loss:.5f}, {run.iterations} iterations, {run.seconds:.0f} s")
    vectors = np.array([r.x for r in runs])
    assessments = [assess(PatientParams.from_vector(x)) for x in vectors]
    ens = Ensemble(config, best, floor, tv_limit, vectors, runs, assessments, [])

    def share_ok(row: int) -> bool:
        share = simulated_share(ens.params(row))
        ens.assessments[row] = dataclasses.replace(
            ens.assessments[row], share_above_150=share, share_episodes=SHARE_EPISODES
        )
        log(f"fit {row:2d}: simulated share of optimal returns > 150: {share:.3f}")
        return not ens.assessments[row].failures(tv_limit)

    ok = ens.admissible()
    if not ok[0]:
        raise RuntimeError(f"the best fit is not admissible: {assessments[0].failures(tv_limit)}")
    ens.picked = pick_diverse(vectors, ok, config.size, accept=share_ok)
    if len(ens.picked) < config.size:
        raise RuntimeError(f"only {len(ens.picked)} of {config.size} fits are admissible; fit more candidates")
    return ens


def persona_document(ens: Ensemble, row: int, name: str) -> dict[str, Any]:
    """The package-data JSON of fit ``row`` (the format of ``default_persona.json``)."""
    params = ens.params(row)
    run = ens.runs[row]
    report = calibration_report(compile_params(params, name=name)).as_dict()
    a = ens.assessments[row]
    how = (
        "the best fit to the pooled counts (A_3 + A_4 + A_5)"
        if row == 0
        else f"candidate {row}: a fit to bootstrap resample {row} of the pooled counts from the best fit, "
        "pulled towards a random anchor"
    )
    return {
        "description": f"Simulator-ensemble persona {name} of ReminiscenceTherapy-v0 (a reconstruction; "
        f"see docs/env.md, 'The simulator ensemble'): {how}. Written by experiments/calibrate_ensemble.py.",
        "params": {n: round(float(v), 6) for n, v in params.items()},
        "fit": {
            "loss": run.loss,
            "iterations": run.iterations,
            "evaluations": run.evaluations,
            "message": run.message,
            "seconds": round(run.seconds, 1),
            "candidate": row,
            "seed": ens.config.seed,
        },
        "figures": report,
        "ensemble": {
            **a.as_dict(),
            "tv_limit": ens.tv_limit,
            "noise_floor": ens.floor.as_dict(),
            "tv_best": ens.assessments[0].tv_pooled,
        },
    }


def shipped_documents() -> dict[str, dict[str, Any]]:
    """The shipped ensemble's JSON documents, by persona name (package data ``envs/data/ensemble``)."""
    folder = resources.files("crl_sb3.envs").joinpath("data/ensemble")
    return {name: json.loads(folder.joinpath(f"{name}.json").read_text()) for name in ENSEMBLE_PERSONAS}


__all__ = [
    "ADMISSION_TARGETS",
    "BOUND_WIDTH",
    "FIT_MARGIN",
    "FIT_TARGETS",
    "SHARE_EPISODES",
    "SHARE_SEED",
    "Candidate",
    "Ensemble",
    "EnsembleConfig",
    "FitAssessment",
    "FitRun",
    "assess",
    "build_ensemble",
    "make_candidate",
    "minimize_loss",
    "persona_document",
    "pick_diverse",
    "shipped_documents",
    "simulated_share",
    "unforced_visitation",
]
