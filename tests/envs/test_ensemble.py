"""The simulator ensemble: the pooled target, the noise floor and the shipped fits (docs/env.md)."""

import dataclasses
import hashlib
import json
import math
from importlib import resources

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3.calibration import (
    PAPER_A3_COUNTS,
    PAPER_POOLED_COUNTS,
    PAPER_POOLED_TOTAL,
    TARGET_POOLED_VISITATION,
    TARGET_VISITATION,
    CalibrationObjective,
    batch_evaluate,
    batch_optimal_value,
    expected_tv_normal,
    noise_floor,
    params_at_bounds,
)
from crl_sb3.calibration.simulator_ensemble import (
    ADMISSION_TARGETS,
    BOUND_WIDTH,
    FIT_TARGETS,
    SHARE_EPISODES,
    SHARE_SEED,
    EnsembleConfig,
    FitAssessment,
    assess,
    pick_diverse,
    shipped_documents,
    simulated_share,
    unforced_visitation,
)
from crl_sb3.envs.patient import (
    ENSEMBLE_PERSONAS,
    PARAM_NAMES,
    PARAM_SPECS,
    PERSONAS,
    PatientParams,
    compile_params,
    default_params,
    ensemble_params,
    known_personas,
    make_patient,
    persona_params,
)
from crl_sb3.envs.personas import VARIANT_PERSONAS
from crl_sb3.envs.reference import random_policy
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import STATE_LABELS

DOCS = shipped_documents()
FITS = {name: ensemble_params(name) for name in ENSEMBLE_PERSONAS}
SUMMARY = json.loads(resources.files("crl_sb3.envs").joinpath("data/ensemble/summary.json").read_text())


@pytest.fixture(scope="module")
def assessments():
    """Every shipped fit's admission figures, recomputed through SessionModel (the reference path)."""
    return {name: assess(params) for name, params in FITS.items()}


@pytest.fixture(scope="module")
def floor():
    """The noise floor at the best fit's prediction, recomputed with the shipped config."""
    config = EnsembleConfig()
    return noise_floor(unforced_visitation(FITS["fit-01"]), PAPER_POOLED_TOTAL, config.n_boot, config.seed)


# --- the pooled target --------------------------------------------------------------------


def test_pooled_counts_are_the_three_count_columns_of_the_paper():
    assert PAPER_POOLED_TOTAL == 9292
    assert PAPER_POOLED_COUNTS["NR_Neu_No"] == 943 + 993 + 973
    assert PAPER_POOLED_COUNTS["RR_Pos_Yes"] == 18 + 16 + 22
    assert sum(PAPER_A3_COUNTS.values()) == 3078
    assert TARGET_POOLED_VISITATION.sum() == pytest.approx(1.0)
    assert TARGET_POOLED_VISITATION[STATE_LABELS.index("NR_Neu_No")] == pytest.approx(2909 / 9292)
    assert not TARGET_POOLED_VISITATION.flags.writeable
    # the three columns estimate the same distribution: the pooled one is close to A_3's
    assert 0.5 * np.abs(TARGET_POOLED_VISITATION - TARGET_VISITATION).sum() < 0.03


# --- the noise floor ----------------------------------------------------------------------


def _exact_expected_tv(p: np.ndarray, n: int) -> float:
    """E[TV] of an n-step multinomial sample to p, exactly: each count is binomial (linearity)."""
    log_fact = np.array([math.lgamma(k + 1.0) for k in range(n + 1)])
    x = np.arange(n + 1)
    total = 0.0
    for q in p:
        log_pmf = log_fact[n] - log_fact[x] - log_fact[n - x] + x * math.log(q) + (n - x) * math.log1p(-q)
        total += float(np.sum(np.exp(log_pmf) * np.abs(x - n * q)))
    return 0.5 * total / n


def test_noise_floor_is_deterministic_and_seeded():
    a = noise_floor(TARGET_POOLED_VISITATION, random_state=3)
    b = noise_floor(TARGET_POOLED_VISITATION, random_state=3)
    c = noise_floor(TARGET_POOLED_VISITATION, random_state=4)
    assert a.as_dict() == b.as_dict()
    np.testing.assert_array_equal(a.samples, b.samples)
    assert a.mean != c.mean
    # a generator works too, and the default seed is fixed
    g = noise_floor(TARGET_POOLED_VISITATION, random_state=np.random.default_rng(3))
    assert g.as_dict() == a.as_dict()
    assert noise_floor(TARGET_POOLED_VISITATION).as_dict() == noise_floor(TARGET_POOLED_VISITATION).as_dict()


def test_noise_floor_matches_the_theory(floor):
    """The bootstrap's figures against the multinomial theory, with margins derived from it.

    * mean: exactly ``E[TV] = sum_i E|X_i - n p_i| / (2n)`` with ``X_i ~ Bin(n, p_i)``; the bootstrap
      mean of B resamples has standard error ``sd / sqrt(B)``, so it must be within 4 of those;
      the normal approximation ``sum sqrt(p(1-p) / (2 pi n))`` is within 1% of the exact value
      (its error is O(1 / (n p)) and the smallest ``n p`` is ~50);
    * 95th percentile: TV is a sum of 18 folded, nearly normal terms, so it is between normal
      (``mean + 1.645 sd``) and at most as skewed as one folded normal (skewness 0.995, whose
      Cornish-Fisher 95% point is ``mean + 1.928 sd``), give or take the quantile's Monte Carlo
      error (``sqrt(0.95 * 0.05 / B) / phi(1.645) = 2.1 / sqrt(B)`` sd; 3 of them).
    """
    p = unforced_visitation(FITS["fit-01"])
    exact = _exact_expected_tv(p, floor.n)
    assert abs(expected_tv_normal(p, floor.n) / exact - 1) < 0.01
    assert abs(floor.mean - exact) <= 4 * floor.sd / math.sqrt(floor.n_boot)
    z = (floor.q95 - floor.mean) / floor.sd
    mc = 3 * 2.1 / math.sqrt(floor.n_boot)
    assert 1.645 - mc <= z <= 1.928 + mc, z
    assert floor.q95 == pytest.approx(float(np.quantile(floor.samples, 0.95)))
    # and it is the floor the shipped files state
    assert floor.as_dict() == pytest.approx(SUMMARY["noise_floor"])
    # the data's own floor is about the same: ~0.0145 mean, ~0.0197 at 95%
    assert 0.012 < floor.mean < 0.017 and 0.016 < floor.q95 < 0.023


def test_noise_floor_refuses_bad_input():
    with pytest.raises(ValueError, match="distribution"):
        noise_floor(np.array([0.5, -0.5, 1.0]))
    with pytest.raises(ValueError, match="n_boot"):
        noise_floor(TARGET_POOLED_VISITATION, n_boot=1)


# --- the shipped fits ---------------------------------------------------------------------


def test_the_ensemble_folder_holds_the_registered_personas():
    folder = resources.files("crl_sb3.envs").joinpath("data/ensemble")
    names = sorted(f.name for f in folder.iterdir() if f.name.endswith(".json"))
    assert names == sorted([f"{n}.json" for n in ENSEMBLE_PERSONAS] + ["summary.json"])
    assert len(ENSEMBLE_PERSONAS) >= 8
    assert list(SUMMARY["picked"]) == list(ENSEMBLE_PERSONAS)


@pytest.mark.parametrize("name", ENSEMBLE_PERSONAS)
def test_every_fit_loads_as_a_persona(name):
    doc = DOCS[name]
    assert set(doc) >= {"description", "params", "fit", "figures"}
    params = PatientParams(doc["params"])
    assert persona_params(name) == params or persona_params(name).values == params.values
    model = make_patient(name)
    assert model.name == name
    np.testing.assert_array_equal(model.transitions, compile_params(params).transitions)
    env = gym.make("ReminiscenceTherapy-v0", persona=name)
    env.reset(seed=0)
    _, reward, *_ = env.step(0)
    assert np.isfinite(reward)
    np.testing.assert_array_equal(env.unwrapped.dynamics.transitions, model.transitions)
    env.close()
    # overrides on top of a fit work as on any parametric persona
    assert make_patient(name, {"conf_base_clear": -3.0}).params["conf_base_clear"] == -3.0


def test_every_fit_is_admissible(assessments, floor):
    tv_limit = assessments["fit-01"].tv_pooled + floor.q95
    assert tv_limit == pytest.approx(SUMMARY["tv_limit"], abs=1e-9)
    for name, a in assessments.items():
        assert a.failures(tv_limit) == [], name
        # spelled out: TV within the noise floor of the best, signs 18/18, scale, caps
        assert a.tv_pooled <= assessments["fit-01"].tv_pooled + floor.q95
        assert a.signs_ok == {"Repeat": 18, "Explain": 18, "Comfort": 18}
        assert a.optimal_return >= ADMISSION_TARGETS.optimal_min >= 150
        assert a.random_return <= ADMISSION_TARGETS.random_max <= 50
        lo, hi = ADMISSION_TARGETS.length_range
        assert lo <= a.random_length <= hi
        assert a.max_violation == 0.0
        for n in PARAM_NAMES:
            assert PARAM_SPECS[n].lower <= FITS[name][n] <= PARAM_SPECS[n].upper


def test_most_optimal_returns_are_above_150_for_every_fit(assessments, floor):
    """SPEC section 3's scale: more than half of the optimal policy's episodes above 150."""
    tv_limit = assessments["fit-01"].tv_pooled + floor.q95
    for name in ENSEMBLE_PERSONAS:
        shipped = DOCS[name]["ensemble"]
        assert shipped["share_episodes"] == SHARE_EPISODES
        a = dataclasses.replace(
            assessments[name], share_above_150=shipped["share_above_150"], share_episodes=SHARE_EPISODES
        )
        assert a.failures(tv_limit) == [], name
    for name in ("fit-01", ENSEMBLE_PERSONAS[-1]):  # the simulation is seeded: recompute two
        assert simulated_share(FITS[name], SHARE_EPISODES, SHARE_SEED) == DOCS[name]["ensemble"]["share_above_150"]


def test_shipped_figures_match_the_shipped_parameters(assessments):
    for name, a in assessments.items():
        shipped = DOCS[name]["ensemble"]
        for key in ("tv_pooled", "tv_a3", "optimal_return", "random_return", "random_length"):
            assert shipped[key] == pytest.approx(getattr(a, key), abs=1e-6), (name, key)
        assert shipped["signs_ok"] == a.signs_ok
        assert shipped["params_at_bounds"] == list(a.params_at_bounds)
        assert DOCS[name]["figures"]["tv"] == pytest.approx(a.tv_a3, abs=1e-6)


def test_the_fits_differ():
    """The fits spread over what the counts leave open, not copies of one fit."""
    scaled = np.array([FITS[n].vector() for n in ENSEMBLE_PERSONAS]) / BOUND_WIDTH
    d = np.linalg.norm(scaled[:, None] - scaled[None], axis=-1)
    off = d[~np.eye(len(scaled), dtype=bool)]
    assert off.min() > 0.1, off.min()
    spread = scaled.max(axis=0) - scaled.min(axis=0)  # per parameter, in bound widths
    assert int((spread > 0.1).sum()) >= 15, spread
    # and they are distinct models, not only distinct parameter vectors
    first, second = (make_patient(n).transitions for n in ENSEMBLE_PERSONAS[:2])
    assert np.abs(first - second).max() > 0.05


def test_fit_01_is_the_summary_best_fit():
    assert SUMMARY["picked"]["fit-01"] == 0
    assert SUMMARY["candidates"][0]["what"] == "best fit"
    assert DOCS["fit-01"]["ensemble"]["tv_best"] == pytest.approx(DOCS["fit-01"]["ensemble"]["tv_pooled"])


# --- the registration leaves the four personas alone --------------------------------------


def test_personas_and_the_default_are_unchanged():
    assert PERSONAS == ("default", "mild", "moderate", "severe")
    # issue 27 adds the stress-test variants after the fits (crl_sb3.envs.personas.VARIANT_PERSONAS)
    assert known_personas() == PERSONAS + ENSEMBLE_PERSONAS + VARIANT_PERSONAS
    # the shipped default persona file and its compiled arrays, as before the ensemble
    raw = resources.files("crl_sb3.envs").joinpath("data/default_persona.json").read_bytes()
    assert hashlib.sha256(raw).hexdigest() == "d226398fb202e06fc79204f2a26852ac2b017a509777a2bf17889c348fc77b39"
    expected = {
        "default": "0fe2568f1972df2b685102cb30a1cf9a033ac9953877b7b815d25e24a29c12f6",
        "mild": "7769deb0338a6e2d91e593ef9824ad82b1dd676ad4186ae53ce916da8542793b",
        "moderate": "725e5842852faa81fdb30817488433a5000b3041d09a2def94d2e360ab465ae3",
        "severe": "bf2999e7252c83d0c8540d46236c07aac085f6314c18bba7c48bb8150c68e2d5",
    }
    for persona, digest in expected.items():
        m = make_patient(persona)
        data = np.round(m.transitions, 12).tobytes() + np.round(m.give_choice, 12).tobytes()
        assert hashlib.sha256(data).hexdigest() == digest, persona
    np.testing.assert_array_equal(make_patient().transitions, compile_params(default_params()).transitions)
    assert gym.make("ReminiscenceTherapy-v0").unwrapped.patient.name == "default"


def test_unknown_personas_are_refused_with_the_known_names():
    with pytest.raises(ValueError, match=r"unknown persona 'fit-99'.*'fit-01'"):
        make_patient("fit-99")
    with pytest.raises(ValueError, match="unknown ensemble persona"):
        ensemble_params("default")


# --- the machinery ------------------------------------------------------------------------


def test_batched_computations_equal_the_session_model():
    patients = [make_patient("default"), make_patient("severe"), make_patient("fit-02")]
    policy = np.random.default_rng(0).dirichlet(np.ones(7), size=18)
    for rules in (SessionRules(), SessionRules(rule=None), SessionRules(3, 20, GiveChoiceRule(3, 1))):
        for pol in (random_policy(), policy):
            ev = batch_evaluate(patients, pol, rules=rules)
            for i, p in enumerate(patients):
                ref = SessionModel(p, rules=rules).evaluate(pol)
                assert ev.expected_return[i] == pytest.approx(ref.expected_return, abs=1e-9)
                assert ev.expected_length[i] == pytest.approx(ref.expected_length, abs=1e-9)
                np.testing.assert_allclose(ev.unforced_visits[i], ref.unforced_visits, atol=1e-12)
                np.testing.assert_allclose(ev.visits[i], ref.visits, atol=1e-12)
        opt = batch_optimal_value(patients, rules=rules)
        for i, p in enumerate(patients):
            assert opt[i] == pytest.approx(SessionModel(p, rules=rules).optimal().value, abs=1e-9)


def test_the_objective_is_the_same_on_both_paths():
    objective = CalibrationObjective(target=TARGET_POOLED_VISITATION, targets=FIT_TARGETS)
    x = FITS["fit-03"].vector()
    one = objective(x)
    assert objective.batch(x)[0] == pytest.approx(one, abs=1e-10)
    f0, grad = objective.value_and_grad(x)
    assert f0 == pytest.approx(one, abs=1e-10)
    for i in (0, 35):  # spot-check two coordinates against a plain difference of the scalar path
        y = x.copy()
        y[i] += 1e-5
        assert grad[i] == pytest.approx((objective(y) - one) / 1e-5, abs=1e-6)


def test_failures_name_every_broken_criterion():
    good = FitAssessment(0.08, 0.07, 175.0, -100.0, 20.0, {"Repeat": 18, "Explain": 18, "Comfort": 18}, 0.0, ())
    assert good.failures(0.09) == []
    bad = FitAssessment(0.10, 0.07, 160.0, 30.0, 26.0, {"Repeat": 17, "Explain": 18, "Comfort": 18}, 0.02, ())
    assert len(bad.failures(0.09)) == 6


def test_pick_diverse_takes_the_farthest_admissible_points():
    vectors = np.zeros((5, len(PARAM_NAMES)))
    vectors[1, 0] = 0.1 * BOUND_WIDTH[0]
    vectors[2, 0] = 0.9 * BOUND_WIDTH[0]
    vectors[3, 1] = 0.5 * BOUND_WIDTH[1]
    vectors[4, 0] = 2.0 * BOUND_WIDTH[0]  # farthest, but not admissible
    assert pick_diverse(vectors, [True, True, True, True, False], 3) == [0, 2, 3]
    assert pick_diverse(vectors, [True, False, False, False, False], 3) == [0]
    with pytest.raises(ValueError):
        pick_diverse(vectors, [False] * 5, 2)


def test_params_at_bounds_counts_the_default_persona():
    assert len(params_at_bounds(default_params())) == 13
    assert params_at_bounds(PatientParams(dict(zip(PARAM_NAMES, (np.array(_bounds_mid())))))) == ()


def _bounds_mid() -> list[float]:
    return [(PARAM_SPECS[n].lower + PARAM_SPECS[n].upper) / 2 for n in PARAM_NAMES]
