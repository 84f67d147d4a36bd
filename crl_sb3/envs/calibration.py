"""Calibration of the default persona to the paper's random-policy statistics.

Targets (SPEC section 3):

1. the state-visitation distribution of the random policy (GiveChoice rule on), read off the
   Count column of action A_3 in the paper's appendix table (n = 3078): Count(state, A_3) is
   the number of unforced steps in that state where the random policy picked Repeat, so it
   is proportional to the *unforced* visitation;
2. the sign pattern of the effects vs EasyPrompt: Repeat and Explain help when confused and
   cost when not; Comfort helps under Neg and costs under Neu / Pos;
3. the performance scale: the optimal policy's expected return >= 150, the random policy's
   <= 50 (with the paper's lambda_stop = -200 and lambda_goal = +15).

The simulator ensemble (:mod:`crl_sb3.envs.ensemble`) fits the *pooled* target instead: the
Count columns of A_3, A_4 and A_5 added up per state (n = 9,292). Each of the three columns
counts the unforced steps in that state where the random policy picked that action, so each
is proportional to the same unforced visitation and so is their sum, with three times the
data. [`noise_floor`][] gives the TV one expects from the counts' sampling noise alone.

Everything here is exact (forward propagation and dynamic programming on the augmented
state); ``experiments/calibrate_default_persona.py`` runs the default persona's fit and
``experiments/calibrate_ensemble.py`` the ensemble's. The fitting loss
([`CalibrationObjective`][]) is shared by both; it evaluates one model through
[`SessionModel`][crl_sb3.envs.session.SessionModel] and a batch of models (the
finite-difference gradient) through [`batch_evaluate`][] and [`batch_optimal_value`][], the same
exact computations vectorized over models (the tests check them against ``SessionModel``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from crl_sb3.envs.patient import (
    CONTINUE,
    NEW_TRIGGER,
    PARAM_NAMES,
    PARAM_SPECS,
    STOP,
    PatientModel,
    PatientParams,
    compile_params,
    factor_tables,
)
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import (
    GIVE_CHOICE,
    N_ACTIONS,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_C,
    STATE_E,
    STATE_LABELS,
    Action,
)

#: Count(state, A_3) from the paper's appendix table.
PAPER_A3_COUNTS: dict[str, int] = {
    "IR_Neg_No": 59,
    "IR_Neg_Yes": 53,
    "IR_Neu_No": 149,
    "IR_Neu_Yes": 69,
    "IR_Pos_No": 45,
    "IR_Pos_Yes": 22,
    "NR_Neg_No": 274,
    "NR_Neg_Yes": 229,
    "NR_Neu_No": 943,
    "NR_Neu_Yes": 358,
    "NR_Pos_No": 88,
    "NR_Pos_Yes": 36,
    "RR_Neg_No": 102,
    "RR_Neg_Yes": 43,
    "RR_Neu_No": 344,
    "RR_Neu_Yes": 127,
    "RR_Pos_No": 119,
    "RR_Pos_Yes": 18,
}
#: Count(state, A_4) (Explain) from the paper's appendix table.
PAPER_A4_COUNTS: dict[str, int] = {
    "IR_Neg_No": 57,
    "IR_Neg_Yes": 52,
    "IR_Neu_No": 128,
    "IR_Neu_Yes": 69,
    "IR_Pos_No": 50,
    "IR_Pos_Yes": 19,
    "NR_Neg_No": 274,
    "NR_Neg_Yes": 211,
    "NR_Neu_No": 993,
    "NR_Neu_Yes": 377,
    "NR_Pos_No": 100,
    "NR_Pos_Yes": 43,
    "RR_Neg_No": 103,
    "RR_Neg_Yes": 37,
    "RR_Neu_No": 338,
    "RR_Neu_Yes": 126,
    "RR_Pos_No": 128,
    "RR_Pos_Yes": 16,
}
#: Count(state, A_5) (Comfort) from the paper's appendix table.
PAPER_A5_COUNTS: dict[str, int] = {
    "IR_Neg_No": 63,
    "IR_Neg_Yes": 54,
    "IR_Neu_No": 121,
    "IR_Neu_Yes": 70,
    "IR_Pos_No": 38,
    "IR_Pos_Yes": 16,
    "NR_Neg_No": 266,
    "NR_Neg_Yes": 223,
    "NR_Neu_No": 973,
    "NR_Neu_Yes": 372,
    "NR_Pos_No": 100,
    "NR_Pos_Yes": 37,
    "RR_Neg_No": 98,
    "RR_Neg_Yes": 37,
    "RR_Neu_No": 322,
    "RR_Neu_Yes": 140,
    "RR_Pos_No": 141,
    "RR_Pos_Yes": 22,
}
#: The pooled target: Count(state, A_3) + Count(state, A_4) + Count(state, A_5). Each column
#: is proportional to the random policy's unforced visitation (the random policy picks each
#: robot action with probability 1/6 wherever the rule does not force GiveChoice), and so is
#: their sum.
PAPER_POOLED_COUNTS: dict[str, int] = {
    label: PAPER_A3_COUNTS[label] + PAPER_A4_COUNTS[label] + PAPER_A5_COUNTS[label] for label in STATE_LABELS
}
#: Total of the pooled counts (9,292 steps).
PAPER_POOLED_TOTAL: int = sum(PAPER_POOLED_COUNTS.values())


def _distribution(counts: Mapping[str, int]) -> np.ndarray:
    values = np.array([counts[label] for label in STATE_LABELS], dtype=float)
    out = values / values.sum()
    out.setflags(write=False)
    return out


#: The target visitation distribution in state-index order (the A_3 counts, n = 3078).
TARGET_VISITATION: np.ndarray = _distribution(PAPER_A3_COUNTS)
#: The pooled target visitation in state-index order (A_3 + A_4 + A_5, n = 9,292).
TARGET_POOLED_VISITATION: np.ndarray = _distribution(PAPER_POOLED_COUNTS)

#: +1 where the action should beat EasyPrompt, -1 where it should lose, per state.
EXPECTED_SIGNS: dict[int, np.ndarray] = {
    int(Action.Repeat): np.where(STATE_C == 1, 1, -1),
    int(Action.Explain): np.where(STATE_C == 1, 1, -1),
    int(Action.Comfort): np.where(STATE_E == -1, 1, -1),
}


def random_policy() -> np.ndarray:
    """Uniform over the six robot actions 0-5 (GiveChoice comes only from the rule)."""
    policy = np.zeros((N_STATES, N_ACTIONS))
    policy[:, :N_ROBOT_ACTIONS] = 1.0 / N_ROBOT_ACTIONS
    return policy


def effect_vs_easy(patient: PatientModel, reward: RewardConfig | None = None) -> np.ndarray:
    """Exact expected immediate reward of each robot action minus EasyPrompt's, ``(18, 6)``."""
    model = SessionModel(patient, reward, SessionRules(rule=None))
    return model.robot_reward - model.robot_reward[:, :1]


def total_variation(p: np.ndarray, q: np.ndarray) -> float:
    """Total-variation distance between two distributions."""
    return 0.5 * float(np.abs(np.asarray(p) / np.sum(p) - np.asarray(q) / np.sum(q)).sum())


@dataclass
class CalibrationReport:
    """The calibration figures of a patient model (all exact).

    :param tv: TV distance of the random policy's unforced visitation to the target.
    :param tv_all_steps: the same over all steps, forced ones included.
    :param signs_ok: states (of 18) with the expected sign, per action name.
    :param random_return: expected return of the random policy (rule on).
    :param random_length: its expected episode length.
    :param optimal_return: optimal expected return (rule on).
    :param visitation: the random policy's unforced visitation distribution.
    """

    tv: float
    tv_all_steps: float
    signs_ok: dict[str, int]
    random_return: float
    random_length: float
    optimal_return: float
    visitation: np.ndarray

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly figures."""
        return {
            "tv": self.tv,
            "tv_all_steps": self.tv_all_steps,
            "signs_ok": self.signs_ok,
            "random_return": self.random_return,
            "random_length": self.random_length,
            "optimal_return": self.optimal_return,
            "visitation": dict(zip(STATE_LABELS, np.round(self.visitation, 4).tolist())),
        }


def calibration_report(patient: PatientModel, reward: RewardConfig | None = None) -> CalibrationReport:
    """Compute every calibration figure of ``patient`` exactly."""
    model = SessionModel(patient, reward, SessionRules())
    ev = model.evaluate(random_policy())
    signs = signs_ok(effect_vs_easy(patient, reward))
    return CalibrationReport(
        tv=total_variation(ev.unforced_visits, TARGET_VISITATION),
        tv_all_steps=total_variation(ev.visits, TARGET_VISITATION),
        signs_ok=signs,
        random_return=ev.expected_return,
        random_length=ev.expected_length,
        optimal_return=model.optimal().value,
        visitation=ev.unforced_visits / ev.unforced_visits.sum(),
    )


# --- the fitting objective ---------------------------------------------------------------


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


def signs_ok(effects: np.ndarray) -> dict[str, int]:
    """States (of 18) where each of Repeat, Explain and Comfort has its [`EXPECTED_SIGNS`][] sign.

    :param effects: effects vs EasyPrompt, shape ``(18, 6)`` (see [`effect_vs_easy`][]).
    """
    return {Action(a).name: int((np.sign(effects[:, a]) == EXPECTED_SIGNS[a]).sum()) for a in EXPECTED_SIGNS}


# --- the noise floor ---------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseFloor:
    """The TV one expects from the counts' sampling noise alone (a parametric bootstrap).

    :param n: counts per resample (the size of the target's sample).
    :param n_boot: resamples drawn.
    :param mean: mean TV of a resample to the distribution it was drawn from.
    :param q95: its 95th percentile: a model's TV to the counts can exceed the TV of the truth
        by this much from sampling noise alone (one time in 20).
    :param sd: the standard deviation of the resampled TVs.
    :param samples: the resampled TVs, shape ``(n_boot,)``.
    """

    n: int
    n_boot: int
    mean: float
    q95: float
    sd: float
    samples: np.ndarray = field(repr=False)

    def as_dict(self) -> dict[str, float | int]:
        """JSON-friendly figures (without the samples)."""
        return {"n": self.n, "n_boot": self.n_boot, "mean": self.mean, "q95": self.q95, "sd": self.sd}


def noise_floor(
    visitation: np.ndarray,
    n: int = PAPER_POOLED_TOTAL,
    n_boot: int = 2000,
    random_state: int | np.random.Generator = 0,
) -> NoiseFloor:
    """Parametric bootstrap of a count table: the TV of multinomial resamples to their source.

    Draws ``n_boot`` multinomial samples of ``n`` steps from ``visitation`` (a model's
    predicted unforced visitation, e.g. the best fit's) and measures the TV distance of each
    sample's empirical distribution to ``visitation``. If the model were the truth, the paper's
    counts would sit at such a TV from it: that is the floor below which a TV to the counts
    says nothing. In theory the mean is about [`expected_tv_normal`][] (the normal
    approximation of the binomial marginals).

    :param visitation: a distribution over the 18 states (normalized here).
    :param n: steps per resample (default: the pooled counts' 9,292).
    :param n_boot: resamples.
    :param random_state: a seed or a generator (a fixed seed makes the figure deterministic).
    """
    p = np.asarray(visitation, dtype=float)
    if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise ValueError("visitation must be a non-negative, non-empty 1-D distribution")
    if isinstance(n, bool) or int(n) != n or n < 1 or isinstance(n_boot, bool) or int(n_boot) != n_boot or n_boot < 2:
        raise ValueError(f"n must be >= 1 and n_boot >= 2 (integers), got {n!r}, {n_boot!r}")
    p = p / p.sum()
    rng = random_state if isinstance(random_state, np.random.Generator) else np.random.default_rng(random_state)
    counts = rng.multinomial(int(n), p, size=int(n_boot))
    tv = 0.5 * np.abs(counts / float(n) - p).sum(axis=1)
    tv.setflags(write=False)
    return NoiseFloor(
        n=int(n),
        n_boot=int(n_boot),
        mean=float(tv.mean()),
        q95=float(np.quantile(tv, 0.95)),
        sd=float(tv.std(ddof=1)),
        samples=tv,
    )


def expected_tv_normal(visitation: np.ndarray, n: int) -> float:
    """Expected TV of an ``n``-step multinomial sample to its source, normal approximation.

    Each count is binomial, ``E|X - np| ~ sqrt(2 n p (1 - p) / pi)``, so
    ``E[TV] ~ sum_i sqrt(p_i (1 - p_i) / (2 pi n))``.
    """
    p = np.asarray(visitation, dtype=float)
    p = p / p.sum()
    return float(np.sum(np.sqrt(p * (1.0 - p) / (2.0 * np.pi * n))))


# --- the fitting loss, shared by the default persona's fit and the ensemble's -------------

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


# --- the exact session computations, vectorized over patient models ----------------------


@dataclass
class BatchEvaluation:
    """[`SessionModel.evaluate`][crl_sb3.envs.session.SessionModel.evaluate]'s figures of one
    stationary policy for a batch of ``B`` patient models.

    :param expected_return: shape ``(B,)``.
    :param expected_length: shape ``(B,)``.
    :param visits: expected visits per state at decision time, ``(B, 18)``.
    :param unforced_visits: the same where the rule did not force GiveChoice, ``(B, 18)``.
    :param robot_reward: expected immediate reward of each robot action, ``(B, 18, 6)``.
    """

    expected_return: np.ndarray
    expected_length: np.ndarray
    visits: np.ndarray
    unforced_visits: np.ndarray
    robot_reward: np.ndarray


class _Batch:
    """Arrays of a batch of patients on the augmented state, with the streak cells reordered so
    that the ``u`` unforced ones come first (a slice instead of a mask in the loops)."""

    def __init__(
        self,
        patients: Sequence[PatientModel],
        reward: RewardConfig | Mapping[str, float] | None,
        rules: SessionRules | None,
    ) -> None:
        if not patients:
            raise ValueError("a batch needs at least one patient model")
        model = SessionModel(patients[0], reward, rules)  # the layout does not depend on the patient
        self.reward = model.reward
        self.rules = model.rules
        self.table = model.table
        T, N, C, S = model.shape
        self.B, self.T, self.NC, self.S = len(patients), T, N * C, S
        forced = model.forced.reshape(-1)
        order = np.concatenate([np.flatnonzero(~forced), np.flatnonzero(forced)])
        self.u = int((~forced).sum())
        inv = np.argsort(order)
        assert order[0] == 0, "the start cell (both streaks 0) is never forced"
        dest = model.next_n[:, None, :] * C + model.next_c[None, :, :]  # (N, C, s') -> cell
        #: destination cell (internal order) of the mass in unforced cell k landing in s'
        self.dest = inv[dest.reshape(N * C, S)[order[: self.u]]]  # (u, S)
        self.K = np.stack([p.transitions for p in patients])  # (B, s, a, s')
        self.gc = np.stack([p.give_choice for p in patients])  # (B, s, 3)
        self.R = np.einsum("bsap,pa->bsa", self.K, self.table[:, :N_ROBOT_ACTIONS])  # (B, s, a)


def batch_evaluate(
    patients: Sequence[PatientModel],
    policy: np.ndarray,
    reward: RewardConfig | Mapping[str, float] | None = None,
    rules: SessionRules | None = None,
) -> BatchEvaluation:
    """Exact forward propagation of a stationary policy, for many patient models at once.

    The same computation as ``SessionModel(patient, reward, rules).evaluate(policy)`` for each
    patient (the rule overrides the policy where it fires), vectorized over the models.

    :param patients: the models.
    :param policy: action probabilities, shape ``(18, 7)``.
    :param reward: the reward terms.
    :param rules: the session rules.
    """
    b = _Batch(patients, reward, rules)
    r, table = b.reward, b.table
    pi = np.asarray(policy, dtype=float)
    if pi.shape != (N_STATES, N_ACTIONS) or np.any(pi < 0) or np.any(np.abs(pi.sum(axis=-1) - 1) > 1e-9):
        raise ValueError(f"policy must be (18, 7) probability rows, got shape {pi.shape}")
    B, T, NC, S, u = b.B, b.T, b.NC, b.S, b.u
    k_pi = np.einsum("bsap,sa->bsp", b.K, pi[:, :N_ROBOT_ACTIONS])  # policy-averaged robot kernel
    r_pi = np.einsum("bsa,sa->bs", b.R, pi[:, :N_ROBOT_ACTIONS])
    robot_share = 1.0 - pi[:, GIVE_CHOICE]
    # flat destination of (batch, trigger, unforced cell, s') after the streak update
    idx = ((np.arange(B)[:, None] * T + np.arange(T))[:, :, None, None] * NC + b.dest) * S + np.arange(S)
    stay_r = table[:, GIVE_CHOICE]
    g_stop, g_new, g_cont = (b.gc[:, None, :, k] for k in (STOP, NEW_TRIGGER, CONTINUE))
    choice_r = g_stop * (stay_r + r.lambda_stop) + g_cont * stay_r  # (B, 1, s)
    new_r = table[START_STATE, GIVE_CHOICE] + r.delta
    goal_r = g_new[:, 0] * (stay_r + r.lambda_goal)  # (B, s)
    mu: np.ndarray = np.zeros((B, T, NC, S))
    mu[:, 0, 0, START_STATE] = 1.0
    ret = np.zeros(B)
    visits = np.zeros((B, S))
    unforced = np.zeros((B, S))
    H = b.rules.max_rounds
    n_t = 1  # trigger levels holding mass: a new picture needs a GiveChoice, so they fill up slowly
    for h in range(H):
        m = mu[:, :n_t]
        per_state = m.sum(axis=2)  # (B, n_t, s)
        free = m[:, :, :u]
        free_s = free.sum(axis=2)
        visits += per_state.sum(axis=1)
        fs = free_s.sum(axis=1)
        unforced += fs
        ret += (fs * r_pi).sum(axis=1)
        landed = free.reshape(B, n_t * u, S) @ k_pi
        new_mu: np.ndarray = np.bincount(idx[:, :n_t].ravel(), weights=landed.ravel(), minlength=B * T * NC * S)
        new_mu = new_mu.reshape(B, T, NC, S)
        m6 = per_state - free_s * robot_share  # GiveChoice mass: forced, or chosen by the policy
        ret += (m6 * choice_r).sum(axis=(1, 2))
        new_mu[:, :n_t, 0, :] += m6 * g_cont
        top = min(n_t, T - 1)  # levels below the last picture: a new one is shown
        new_req = m6[:, :top] * g_new
        ret += new_req.sum(axis=(1, 2)) * new_r
        new_mu[:, 1 : top + 1, 0, START_STATE] += new_req.sum(axis=2)
        if n_t == T:  # asking for a new trigger after the last one completes the session
            ret += (m6[:, -1] * goal_r).sum(axis=1)
        if h == H - 1:
            ret += new_mu.sum(axis=(1, 2, 3)) * r.lambda_goal
        if n_t < T and np.any(new_req[:, n_t - 1] > 0):
            n_t += 1
        mu = new_mu
    return BatchEvaluation(
        expected_return=ret,
        expected_length=visits.sum(axis=1),
        visits=visits,
        unforced_visits=unforced,
        robot_reward=b.R,
    )


def batch_optimal_value(
    patients: Sequence[PatientModel],
    reward: RewardConfig | Mapping[str, float] | None = None,
    rules: SessionRules | None = None,
) -> np.ndarray:
    """The optimal expected return of each model, ``SessionModel(...).optimal().value`` vectorized.

    Backward induction on the augmented state with all seven actions allowed.

    :return: shape ``(B,)``.
    """
    b = _Batch(patients, reward, rules)
    r, table = b.reward, b.table
    B, T, NC, S, u = b.B, b.T, b.NC, b.S, b.u
    k_a = [np.ascontiguousarray(b.K[:, :, a, :].transpose(0, 2, 1)) for a in range(N_ROBOT_ACTIONS)]  # (B, p, s)
    r_a = [b.R[:, None, :, a] for a in range(N_ROBOT_ACTIONS)]  # (B, 1, s)
    s_idx = np.arange(S)
    stay_r = table[:, GIVE_CHOICE]
    g_stop, g_new, g_cont = (b.gc[:, None, :, k] for k in (STOP, NEW_TRIGGER, CONTINUE))
    choice_r = g_stop * (stay_r + r.lambda_stop) + g_cont * stay_r  # (B, 1, s)
    new_r = table[START_STATE, GIVE_CHOICE] + r.delta
    v = np.full((B, T, NC, S), r.lambda_goal)  # after the last round: the goal bonus
    new = np.empty((B, T, S))
    new[:, -1] = stay_r + r.lambda_goal
    H = b.rules.max_rounds
    for h in range(H):
        # round H-1-h from the start: at most that many pictures were changed, so only the
        # first H-h trigger levels can be reached (the others are left out, and never read)
        n = min(T, H - h)
        w = v[:, :n, b.dest, s_idx].reshape(B, n * u, S)  # continuation at the streaks reached in s'
        best = w @ k_a[0]
        best += r_a[0]
        for a in range(1, N_ROBOT_ACTIONS):
            q = w @ k_a[a]
            q += r_a[a]
            np.maximum(best, q, out=best)
        top = min(n, T - 1)
        new[:, :top] = (new_r + v[:, 1 : top + 1, 0, START_STATE])[:, :, None]
        q6 = choice_r + g_new * new[:, :n] + g_cont * v[:, :n, 0, :]  # (B, n, s)
        v_new = np.full_like(v, np.nan)
        v_new[:, :n, u:] = q6[:, :, None, :]  # forced cells: GiveChoice
        v_new[:, :n, :u] = np.maximum(best.reshape(B, n, u, S), q6[:, :, None, :])
        v = v_new
    return v[:, 0, 0, START_STATE].copy()
