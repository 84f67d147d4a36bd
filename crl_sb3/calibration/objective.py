"""The penalized fitting loss of the patient model, shared by the default persona's fit and the ensemble's.

Everything here is exact (forward propagation and dynamic programming on the augmented state);
``experiments/calibrate_default_persona.py`` runs the default persona's fit and
``experiments/calibrate_ensemble.py`` the ensemble's. The loss ([`CalibrationObjective`][])
evaluates one model through [`SessionModel`][crl_sb3.envs.session.SessionModel] and a batch of
models (the finite-difference gradient) through
[`batch_evaluate`][crl_sb3.calibration.vectorized.batch_evaluate] and
[`batch_optimal_value`][crl_sb3.calibration.vectorized.batch_optimal_value], the same exact
computations vectorized over models (the tests check them against ``SessionModel``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from crl_sb3.calibration.targets import EXPECTED_SIGNS, TARGET_VISITATION
from crl_sb3.calibration.vectorized import batch_evaluate, batch_optimal_value
from crl_sb3.envs.patient import PARAM_NAMES, PARAM_SPECS, PatientModel, PatientParams, compile_params, factor_tables
from crl_sb3.envs.reference import random_policy
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import N_STATES, STATE_E, Action


@dataclass(frozen=True)
class CalibrationTargets:
    """Margins and plausibility caps of the fit (see ``docs/env.md``).

    :param sign_margin: required |effect| on the expected side of zero.
    :param optimal_min: lower bound on the optimal expected return.
    :param random_max: upper bound on the random policy's expected return.
    :param length_range: allowed expected random-policy episode length.
    :param cap_rr: max P(RP' = RR) for any state and action.
    :param cap_neg_persist: max P(E' = Neg | E = Neg) for any action.
    :param cap_sour_repeat: max P(E' = Neg | E = Neu, Repeat).
    :param cap_sour_any: max P(E' = Neg | E = Neu) for any action.
    :param cap_comfort_pos_drop: max extra P(E' != Pos | E = Pos) from Comfort vs EasyPrompt.
    :param cap_stay_confused: max P(C' = Yes | C = Yes) for any action.
    :param cap_get_confused: max P(C' = Yes | C = No) for any action.
    :param cap_clear_confusion: max P(C' = No | C = Yes) for any action (no action is a
        near-certain cure for confusion).
    """

    sign_margin: float = 0.3
    optimal_min: float = 170.0
    random_max: float = 20.0
    length_range: tuple[float, float] = (15.0, 25.0)
    cap_rr: float = 0.8
    cap_neg_persist: float = 0.75
    cap_sour_repeat: float = 0.25
    cap_sour_any: float = 0.35
    cap_comfort_pos_drop: float = 0.3
    cap_stay_confused: float = 0.85
    cap_get_confused: float = 0.6
    cap_clear_confusion: float = 0.9


def plausibility_violations(params: PatientParams, patient: PatientModel, t: CalibrationTargets) -> np.ndarray:
    """How far each plausibility cap is exceeded (0 where it holds)."""
    f = factor_tables(params)
    P = patient.transitions
    rr_next = P[:, :, 12:].sum(axis=-1)
    neg_next = P[:, :, [s for s in range(N_STATES) if STATE_E[s] == -1]].sum(axis=-1)
    pos_next = P[:, :, [s for s in range(N_STATES) if STATE_E[s] == 1]].sum(axis=-1)
    neg_states = STATE_E == -1
    neu_states = STATE_E == 0
    pos_states = STATE_E == 1
    comfort_drop = (1 - pos_next[pos_states, Action.Comfort]) - (1 - pos_next[pos_states, Action.EasyPrompt])
    parts = [
        rr_next.ravel() - t.cap_rr,
        neg_next[neg_states].ravel() - t.cap_neg_persist,
        neg_next[neu_states, Action.Repeat] - t.cap_sour_repeat,
        neg_next[neu_states].ravel() - t.cap_sour_any,
        comfort_drop - t.cap_comfort_pos_drop,
        f.confusion[1, :, 1] - t.cap_stay_confused,
        f.confusion[0, :, 1] - t.cap_get_confused,
        f.confusion[1, :, 0] - t.cap_clear_confusion,
    ]
    return np.maximum(np.concatenate(parts), 0.0)


def params_at_bounds(params: PatientParams, tol: float = 1e-6) -> tuple[str, ...]:
    """The parameters within ``tol`` of a calibration bound of [`PARAM_SPECS`][crl_sb3.envs.patient.PARAM_SPECS]."""
    return tuple(
        n
        for n in PARAM_NAMES
        if abs(params[n] - PARAM_SPECS[n].lower) <= tol or abs(params[n] - PARAM_SPECS[n].upper) <= tol
    )


#: A clinically motivated starting point (logit scale), before any fitting: where
#: ``experiments/calibrate_default_persona.py`` starts and what its loss pulls towards.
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


def param_bounds() -> list[tuple[float, float]]:
    """The calibration's box bounds, in [`PARAM_NAMES`][crl_sb3.envs.patient.PARAM_NAMES] order."""
    return [(PARAM_SPECS[n].lower, PARAM_SPECS[n].upper) for n in PARAM_NAMES]


@dataclass(frozen=True)
class FitFigures:
    """What the fitting loss reads of one patient model (all exact).

    :param visitation: the random policy's unforced visitation, normalized.
    :param effects: expected immediate reward of each robot action minus EasyPrompt's, ``(18, 6)``.
    :param random_return: the random policy's expected return (rule on).
    :param random_length: its expected length.
    :param optimal_return: the optimal expected return (rule on).
    :param violations: how far each plausibility cap is exceeded ([`plausibility_violations`][]).
    """

    visitation: np.ndarray
    effects: np.ndarray
    random_return: float
    random_length: float
    optimal_return: float
    violations: np.ndarray


def fit_figures(params: PatientParams, targets: CalibrationTargets) -> FitFigures:
    """The [`FitFigures`][] of ``params`` through [`SessionModel`][crl_sb3.envs.session.SessionModel]."""
    patient = compile_params(params)
    model = SessionModel(patient, rules=SessionRules())
    ev = model.evaluate(random_policy())
    return FitFigures(
        visitation=ev.unforced_visits / ev.unforced_visits.sum(),
        effects=model.robot_reward - model.robot_reward[:, :1],
        random_return=ev.expected_return,
        random_length=ev.expected_length,
        optimal_return=model.optimal().value,
        violations=plausibility_violations(params, patient, targets),
    )


def batch_fit_figures(
    params: Sequence[PatientParams], targets: CalibrationTargets, optimal: bool = True
) -> list[FitFigures]:
    """[`fit_figures`][] of many models at once (the vectorized exact path).

    :param params: the models' parameters.
    :param targets: for the plausibility caps.
    :param optimal: compute the optimal return (else it is reported as +inf, so that its
        hinge in the loss is 0).
    """
    patients = [compile_params(p) for p in params]
    ev = batch_evaluate(patients, random_policy())
    opt = batch_optimal_value(patients) if optimal else np.full(len(patients), np.inf)
    out = []
    for i, (p, patient) in enumerate(zip(params, patients)):
        reward = ev.robot_reward[i]
        out.append(
            FitFigures(
                visitation=ev.unforced_visits[i] / ev.unforced_visits[i].sum(),
                effects=reward - reward[:, :1],
                random_return=float(ev.expected_return[i]),
                random_length=float(ev.expected_length[i]),
                optimal_return=float(opt[i]),
                violations=plausibility_violations(p, patient, targets),
            )
        )
    return out


@dataclass(frozen=True, eq=False)
class CalibrationObjective:
    """The penalized fitting loss (see ``docs/env.md``), as a function of a parameter vector.

    ``10 KL(target || model) + sign hinges + scale hinges + 100 caps + anchor_weight |x - anchor|^2``:

    * KL of the random policy's unforced visitation from ``target`` (exact);
    * squared hinges for the effect signs vs EasyPrompt (margin ``targets.sign_margin``), the
      performance scale (optimal return, random return, each / 100) and the random policy's
      episode length;
    * squared excesses of the plausibility caps of ``targets``, weighted 100;
    * a pull towards ``anchor`` (by default the clinical starting point [`PRIOR`][]).

    :param target: the visitation to match ([`TARGET_VISITATION`][] or
        [`TARGET_POOLED_VISITATION`][]).
    :param targets: margins and caps.
    :param anchor: the vector the last term pulls towards (default [`PRIOR`][]).
    :param anchor_weight: its weight.
    :param anchor_scale: per-parameter units of the pull, ``|(x - anchor) / anchor_scale|^2``
        (default: 1, the logit scale).
    """

    target: np.ndarray = field(default_factory=lambda: TARGET_VISITATION)
    targets: CalibrationTargets = field(default_factory=CalibrationTargets)
    anchor: np.ndarray = field(default_factory=lambda: np.array([PRIOR[n] for n in PARAM_NAMES]))
    anchor_weight: float = 1e-3
    anchor_scale: np.ndarray | None = None

    def loss(self, x: np.ndarray, f: FitFigures) -> float:
        """The loss at ``x`` from its figures ``f``."""
        t = self.targets
        kl = float(np.sum(self.target * np.log(self.target / np.maximum(f.visitation, 1e-12))))
        sign = sum(
            float(np.sum(np.maximum(t.sign_margin - EXPECTED_SIGNS[a] * f.effects[:, a], 0) ** 2))
            for a in EXPECTED_SIGNS
        )
        lo, hi = t.length_range
        scale = (
            max(t.optimal_min - f.optimal_return, 0.0) ** 2 / 100.0
            + max(f.random_return - t.random_max, 0.0) ** 2 / 100.0
            + max(lo - f.random_length, 0.0) ** 2
            + max(f.random_length - hi, 0.0) ** 2
        )
        caps = float(np.sum(f.violations**2))
        if self.anchor_scale is None:
            anchor = float(np.sum((x - self.anchor) ** 2))
        else:
            anchor = float(np.sum(((x - self.anchor) / self.anchor_scale) ** 2))
        return 10.0 * kl + sign + scale + 100.0 * caps + self.anchor_weight * anchor

    def __call__(self, x: np.ndarray) -> float:
        """The loss at ``x``, through ``SessionModel`` (one model)."""
        return self.loss(x, fit_figures(PatientParams.from_vector(x), self.targets))

    def batch(self, X: np.ndarray, optimal: bool = True) -> np.ndarray:
        """The losses of the rows of ``X`` through the vectorized path.

        :param optimal: compute the optimal return; ``False`` counts its hinge as 0.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        figures = batch_fit_figures([PatientParams.from_vector(x) for x in X], self.targets, optimal)
        return np.array([self.loss(x, f) for x, f in zip(X, figures)])

    def value_and_grad(self, x: np.ndarray, h: float = 1e-5, skip_margin: float = 1.0) -> tuple[float, np.ndarray]:
        """The loss and its forward-difference gradient, all points in one vectorized batch.

        The dynamic programme is left out of the shifted points when the optimal return at
        ``x`` clears ``targets.optimal_min`` by ``skip_margin``: its hinge is then 0 at every
        shifted point too (a step of ``h`` moves the optimal return by far less), so the
        gradient is the same.

        :param x: the parameter vector.
        :param h: the finite-difference step.
        :param skip_margin: see above.
        """
        x = np.asarray(x, dtype=float)
        base = batch_fit_figures([PatientParams.from_vector(x)], self.targets)[0]
        f0 = self.loss(x, base)
        shifted = x[None, :] + h * np.eye(len(x))
        need = base.optimal_return < self.targets.optimal_min + skip_margin
        fs = self.batch(shifted, optimal=bool(need))
        return f0, (fs - f0) / h
