"""Property-based tests over seeds, personas and action sequences."""

from hypothesis import given, settings
from hypothesis import strategies as st

from crl_sb3.envs.patient import PERSONAS
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv

# Per-step bounds from the paper's reward table: worst NR/Neg/confused + stop; best
# RR after DifficultPrompt, Pos, not confused, plus delta (0.5) and the goal bonus.
LOW, HIGH = -2 - 3 - 2.5 - 200, 3 + 2 + 2 + 0.5 + 15


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    persona=st.sampled_from(PERSONAS),
    actions=st.lists(st.integers(0, 6), min_size=1, max_size=80),
    mode=st.sampled_from(["discrete", "factored"]),
)
def test_episode_invariants(seed, persona, actions, mode):
    env = ReminiscenceTherapyEnv(persona=persona, observation_mode=mode)
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    done = False
    rounds = 0
    i = 0
    while not done:
        action = actions[i % len(actions)]
        i += 1
        obs, reward, terminated, truncated, info = env.step(action)
        rounds += 1
        assert env.observation_space.contains(obs)
        assert LOW <= reward <= HIGH
        assert info["round"] == rounds <= 50
        assert 1 <= info["triggers_used"] <= 15
        assert sum(info["reward_components"].values()) == reward
        done = terminated or truncated
    assert rounds <= 50
    assert info["early_stop"] or info["goal_reached"]
    assert info["goal_reached"] == (not info["early_stop"])


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), noise=st.floats(0.0, 2.0))
def test_noisy_patients_keep_the_invariants(seed, noise):
    env = ReminiscenceTherapyEnv(param_noise=noise)
    env.reset(seed=seed)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.np_random.integers(0, 7).item())
        assert env.observation_space.contains(obs) and LOW <= reward <= HIGH
        done = terminated or truncated
    assert info["round"] <= 50
