"""Every branch of the paper's reward (eq. 1-4) and every event term, on scripted transitions."""

import pytest

from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import START_STATE, encode
from tests.envs.helpers import scripted_patient

# The paper's numbers, typed in from eq. 2-4 (not read from the code under test).
R_RESP = {
    0: {a: -2.0 for a in range(7)},
    1: {0: 0.30, 1: 0.75, 2: 1.75, 3: 0.30, 4: 0.30, 5: 0.30, 6: 0.30},
    2: {0: 0.75, 1: 2.0, 2: 3.0, 3: 0.75, 4: 0.75, 5: 0.75, 6: 0.75},
}
R_EMOTION = {-1: -3.0, 0: 1.0, 1: 2.0}
R_CONF = {1: -2.5, 0: 2.0}


@pytest.mark.parametrize("rp", [0, 1, 2])
@pytest.mark.parametrize("action", range(7))
def test_response_term(rp, action):
    assert RewardConfig().response(rp, action) == pytest.approx(R_RESP[rp][action])


@pytest.mark.parametrize("rp", [0, 1, 2])
@pytest.mark.parametrize("e", [-1, 0, 1])
@pytest.mark.parametrize("c", [0, 1])
@pytest.mark.parametrize("action", range(6))
def test_env_reward_on_scripted_transition(rp, e, c, action):
    target = encode(rp, e, c)
    env = ReminiscenceTherapyEnv(persona=scripted_patient(target))
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(action)
    expected = R_RESP[rp][action] + R_EMOTION[e] + R_CONF[c]
    assert obs == target
    assert reward == pytest.approx(expected)
    parts = info["reward_components"]
    assert parts["resp"] == pytest.approx(R_RESP[rp][action])
    assert parts["emotion"] == pytest.approx(R_EMOTION[e])
    assert parts["confusion"] == pytest.approx(R_CONF[c])
    assert parts["eta"] == parts["new_trigger"] == parts["early_stop"] == parts["goal"] == 0.0
    assert sum(parts.values()) == pytest.approx(reward)
    assert not (terminated or truncated)


def test_eta_is_added_every_round():
    env = ReminiscenceTherapyEnv(persona=scripted_patient(START_STATE), reward={"eta": 0.25})
    env.reset(seed=0)
    _, reward, *_, info = env.step(0)
    assert reward == pytest.approx(-2 + 1 + 2 + 0.25)
    assert info["reward_components"]["eta"] == 0.25


def test_early_stop_penalty():
    s = encode(0, -1, 1)  # NR_Neg_Yes
    env = ReminiscenceTherapyEnv(persona=scripted_patient(s, give_choice=(1, 0, 0)))
    env.reset(seed=0)
    env.step(0)
    obs, reward, terminated, truncated, info = env.step(6)
    assert info["early_stop"] and terminated and not truncated
    assert obs == s  # the state is left as it was
    assert reward == pytest.approx(-2.0 - 3.0 - 2.5 - 200.0)
    assert info["reward_components"]["early_stop"] == -200.0


@pytest.mark.parametrize("delta", [0.0, 0.5, 3.0])
def test_new_trigger_bonus_and_reset_state(delta):
    s = encode(2, 1, 0)  # RR_Pos_No
    env = ReminiscenceTherapyEnv(persona=scripted_patient(s, give_choice=(0, 1, 0)), reward={"delta": delta})
    env.reset(seed=0)
    env.step(2)
    obs, reward, terminated, truncated, info = env.step(6)
    assert info["new_trigger"] and obs == START_STATE and info["triggers_used"] == 2
    # next state NR_Neu_No after GiveChoice ("other" action): -2 + 1 + 2 + delta
    assert reward == pytest.approx(1.0 + delta)
    assert not (terminated or truncated)


def test_continue_keeps_state_and_streaks_reset():
    s = encode(1, -1, 1)  # IR_Neg_Yes
    env = ReminiscenceTherapyEnv(persona=scripted_patient(s, give_choice=(0, 0, 1)))
    env.reset(seed=0)
    env.step(0)
    _, _, _, _, info = env.step(0)
    assert (info["neg_streak"], info["conf_streak"]) == (2, 2)
    obs, reward, terminated, _, info = env.step(6)
    assert obs == s and not terminated and not info["new_trigger"] and not info["early_stop"]
    assert (info["neg_streak"], info["conf_streak"]) == (0, 0)
    assert reward == pytest.approx(0.30 - 3.0 - 2.5)


@pytest.mark.parametrize("lambda_goal", [15.0, 0.0, 40.0])
def test_goal_bonus_at_round_cap(lambda_goal):
    s = encode(2, 0, 0)  # RR_Neu_No
    env = ReminiscenceTherapyEnv(persona=scripted_patient(s), reward={"lambda_goal": lambda_goal})
    env.reset(seed=0)
    for round_ in range(1, 51):
        _, reward, terminated, truncated, info = env.step(1)
        if round_ < 50:
            assert not terminated and not info["goal_reached"]
    assert terminated and not truncated and info["goal_reached"] and info["round"] == 50
    assert reward == pytest.approx(2.0 + 1.0 + 2.0 + lambda_goal)


def test_goal_when_all_triggers_are_used():
    env = ReminiscenceTherapyEnv(persona=scripted_patient(START_STATE, give_choice=(0, 1, 0)), n_triggers=3)
    env.reset(seed=0)
    rewards = [env.step(6)[1] for _ in range(2)]  # pictures 2 and 3
    assert rewards == [pytest.approx(1.5), pytest.approx(1.5)]
    obs, reward, terminated, truncated, info = env.step(6)  # asks for a 4th: none left
    assert info["goal_reached"] and not info["new_trigger"] and terminated and not truncated
    assert info["triggers_used"] == 3
    assert reward == pytest.approx(1.0 + 15.0)


def test_stop_on_the_last_round_gets_no_goal_bonus():
    env = ReminiscenceTherapyEnv(persona=scripted_patient(START_STATE, give_choice=(1, 0, 0)), max_rounds=1)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(6)
    assert info["early_stop"] and not info["goal_reached"] and terminated
    assert reward == pytest.approx(1.0 - 200.0)


def test_unknown_or_bad_reward_terms_are_refused():
    with pytest.raises(ValueError, match=r"unknown reward terms \['lamda_stop'\]"):
        RewardConfig.from_any({"lamda_stop": -100})
    with pytest.raises(TypeError, match="must be a number"):
        RewardConfig(delta="big")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="must be finite"):
        RewardConfig(eta=float("nan"))


def test_bounds_for_the_paper_defaults():
    # worst: NR, Neg, confused, stop; best: RR after Difficult, Pos, clear, plus delta and goal
    assert RewardConfig().bounds() == (pytest.approx(-2 - 3 - 2.5 - 200), pytest.approx(3 + 2 + 2 + 0.5 + 15))


@pytest.mark.parametrize(("term", "value"), [("lambda_stop", -1e308), ("delta", 1e6), ("emotion_pos", -100_001.0)])
def test_absurd_reward_terms_are_refused(term, value):
    # a term near float's range overflowed the returns into NaN statistics, far from the cause
    with pytest.raises(ValueError, match=rf"reward term '{term}' is .*; reward terms must lie in \[-100000, 100000\]"):
        RewardConfig.from_any({term: value})
    assert RewardConfig(lambda_stop=-1e5).lambda_stop == -1e5
