"""The default persona reproduces the paper's random-policy statistics (SPEC section 3)."""

import json
import math
from importlib import resources

import numpy as np
import pytest

from crl_sb3.calibration import EXPECTED_SIGNS, TARGET_VISITATION, calibration_report, total_variation
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reference import dp_policy, effect_vs_easy, random_policy, session_model, simulate
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.spaces import Action


def random_policy_visits(steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """State counts at unforced and at all steps of the random policy, rule on."""
    env = ReminiscenceTherapyEnv()
    rule = GiveChoiceRule()
    rng = np.random.default_rng([seed, 1])  # not default_rng(seed): that is the env's own stream
    unforced = np.zeros(18)
    every = np.zeros(18)
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        every[obs] += 1
        if rule.fires(info["neg_streak"], info["conf_streak"]):
            action = 6
        else:
            unforced[obs] += 1
            action = int(rng.integers(0, 6))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
    return unforced, every


def test_target_is_the_paper_count_column():
    assert TARGET_VISITATION.sum() == pytest.approx(1.0)
    assert TARGET_VISITATION[2] == pytest.approx(943 / 3078)  # NR_Neu_No, 30.6%


def test_sampled_visitation_matches_the_paper_within_tv_010():
    unforced, every = random_policy_visits(50_000, seed=2024)
    assert unforced.sum() >= 20_000
    tv = total_variation(unforced, TARGET_VISITATION)
    assert tv <= 0.10, tv
    # and the sample agrees with the exact model: the sampling noise of a TV over 18 cells
    # at n ~ 45k is ~0.01, so 0.03 is a > 3-sigma margin
    exact = calibration_report(make_patient()).visitation
    assert total_variation(unforced, exact) <= 0.03


def test_effect_signs_hold_in_at_least_16_of_18_states():
    effects = effect_vs_easy(make_patient())
    for action, signs in EXPECTED_SIGNS.items():
        ok = int((np.sign(effects[:, action]) == signs).sum())
        assert ok >= 16, (Action(action).name, ok)


def test_the_sign_test_can_fail():
    # a persona where Explain confuses instead of clarifying must fail the Explain pattern
    effects = effect_vs_easy(make_patient("default", {"conf_fix_Explain": 0.0, "conf_act_Explain": 0.5}))
    ok = int((np.sign(effects[:, Action.Explain]) == EXPECTED_SIGNS[Action.Explain]).sum())
    assert ok < 16


def test_performance_scale():
    model = session_model("default")
    solution = model.optimal()
    assert solution.value >= 150
    assert model.evaluate(random_policy()).expected_return <= 50
    result = simulate(ReminiscenceTherapyEnv(), dp_policy(solution), 2000, seed=7)
    share = (result.returns > 150).mean()
    assert share - 3.29 * math.sqrt(share * (1 - share) / 2000) > 0.5


def test_shipped_figures_match_the_shipped_parameters():
    doc = json.loads(resources.files("crl_sb3.envs").joinpath("data/default_persona.json").read_text())
    report = calibration_report(make_patient()).as_dict()
    for key in ("tv", "random_return", "random_length", "optimal_return"):
        assert report[key] == pytest.approx(doc["figures"][key], abs=1e-4), key
    assert report["signs_ok"] == doc["figures"]["signs_ok"]
