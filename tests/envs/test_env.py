import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import crl_sb3
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.spaces import START_STATE, decode
from tests.envs.helpers import scripted_patient


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    trace = [obs]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        trace.append((obs, reward, terminated, truncated, info["early_stop"], info["new_trigger"]))
        if terminated or truncated:
            break
    return trace


@pytest.mark.parametrize("mode", ["discrete", "factored"])
def test_gymnasium_and_sb3_checkers_pass(mode):
    env = gym.make("ReminiscenceTherapy-v0", observation_mode=mode).unwrapped
    gym_check_env(env, skip_render_check=False)
    sb3_check_env(ReminiscenceTherapyEnv(observation_mode=mode), warn=True)


def test_registered_on_import_and_with_module_prefix():
    assert crl_sb3.ENV_ID in gym.registry
    env = gym.make("ReminiscenceTherapy-v0", persona="severe", reward={"delta": 0.0}, max_rounds=20)
    assert env.unwrapped.patient.name == "severe"
    assert env.unwrapped.reward_config.delta == 0.0
    assert env.unwrapped.max_rounds == 20


def test_gym_make_with_prefix_works_without_prior_import():
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'crl_sb3' not in sys.modules\n"
        "env = gym.make('crl_sb3:ReminiscenceTherapy-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs, info['state'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"{START_STATE} NR_Neu_No"


def test_core_imports_without_torch():
    code = (
        "import sys, builtins\n"
        "real = builtins.__import__\n"
        "def guard(name, *a, **k):\n"
        "    if name.split('.')[0] in ('torch', 'stable_baselines3'):\n"
        "        raise ImportError('torch is blocked in this test')\n"
        "    return real(name, *a, **k)\n"
        "builtins.__import__ = guard\n"
        "import gymnasium as gym, crl_sb3\n"
        "from crl_sb3.envs import reference, calibration, truth\n"
        "env = gym.make('ReminiscenceTherapy-v0'); env.reset(seed=1); env.step(0)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_reset_starts_at_nr_neu_no_with_the_first_picture():
    env = ReminiscenceTherapyEnv()
    obs, info = env.reset(seed=3)
    assert obs == START_STATE
    assert info == {
        "state": "NR_Neu_No",
        "round": 0,
        "triggers_used": 1,
        "neg_streak": 0,
        "conf_streak": 0,
        "action_mask": (True,) * 6 + (False,),  # issue 14: the mask in info, from the start
    }


def test_same_seed_same_trajectory_and_different_seeds_differ():
    actions = list(np.random.default_rng(0).integers(0, 7, size=50))
    a = rollout(ReminiscenceTherapyEnv(), 11, actions)
    b = rollout(ReminiscenceTherapyEnv(), 11, actions)
    assert a == b
    others = [rollout(ReminiscenceTherapyEnv(), seed, actions) for seed in range(12, 17)]
    assert any(o != a for o in others)


def test_randomness_only_from_reset_seed():
    # global NumPy / random state must not matter
    actions = [0, 1, 2, 3, 4, 5] * 8
    np.random.seed(1)  # noqa: NPY002  (the legacy global state must not matter)
    a = rollout(ReminiscenceTherapyEnv(), 5, actions)
    np.random.seed(2)  # noqa: NPY002
    b = rollout(ReminiscenceTherapyEnv(), 5, actions)
    assert a == b


def test_env_pickles_and_continues_identically():
    env = ReminiscenceTherapyEnv(persona="mild", reward={"delta": 1.0})
    env.reset(seed=7)
    for a in (0, 3, 5):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in (1, 4, 2, 0, 5, 3):
        r1 = env.step(a)
        r2 = clone.step(a)
        assert r1[:4] == r2[:4] and r1[4] == r2[4]
        if r1[2] or r1[3]:
            break


def test_step_after_end_and_before_reset_raise():
    env = ReminiscenceTherapyEnv(persona=scripted_patient(START_STATE, give_choice=(1, 0, 0)))
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    *_, terminated, _, _ = env.step(6)
    assert terminated
    with pytest.raises(RuntimeError, match="finished episode"):
        env.step(0)


@pytest.mark.parametrize(
    ("bad", "error"),
    [(7, ValueError), (-1, ValueError), (0.5, TypeError), ("Explain", TypeError), (np.zeros(2, int), ValueError)],
)
def test_invalid_actions_are_refused_and_lose_nothing(bad, error):
    env = ReminiscenceTherapyEnv()
    env.reset(seed=0)
    env.step(0)
    before = env._info()
    rng_state = env.np_random.bit_generator.state
    with pytest.raises(error):
        env.step(bad)
    assert env._info() == before  # the failed call changed nothing
    assert env.np_random.bit_generator.state == rng_state
    env.step(1)  # the episode goes on


def test_round_cap_terminates_by_default_and_can_truncate():
    # RR_Neu_No forever, never GiveChoice: the session reaches the cap
    calm = scripted_patient(12 + 2)
    env = ReminiscenceTherapyEnv(persona=calm)
    env.reset(seed=0)
    for _ in range(49):
        assert env.step(0)[2:4] == (False, False)
    *_, terminated, truncated, info = env.step(0)
    assert (terminated, truncated, info["goal_reached"]) == (True, False, True)
    env = ReminiscenceTherapyEnv(persona=calm, round_cap="truncated")
    env.reset(seed=0)
    for _ in range(49):
        env.step(0)
    _, reward, terminated, truncated, info = env.step(0)
    assert (terminated, truncated, info["goal_reached"]) == (False, True, True)
    assert info["reward_components"]["goal"] == 15.0  # same reward, only the flag differs


def test_factored_observation_matches_the_discrete_state():
    env_d = ReminiscenceTherapyEnv()
    env_f = ReminiscenceTherapyEnv(observation_mode="factored")
    od, _ = env_d.reset(seed=4)
    of, _ = env_f.reset(seed=4)
    for a in [0, 1, 2, 3, 4, 5] * 3:
        st = decode(od)
        assert list(of) == [st.relevance, st.emotion + 1, st.confusion]
        od, *_, td, _, _ = env_d.step(a)
        of, *_, tf, _, _ = env_f.step(a)
        if td:
            break


def test_ansi_render_describes_the_session():
    env = ReminiscenceTherapyEnv(render_mode="ansi", persona=scripted_patient(1))
    env.reset(seed=0)
    env.step(4)
    text = env.render()
    assert "round  1/50" in text and "NR_Neg_Yes" in text and "confused" in text and "Explain" in text


def test_tabular_model_is_exposed_in_both_conventions():
    env = ReminiscenceTherapyEnv()
    P = env.P
    K = env.dynamics.kernel()
    for s in range(18):
        for a in range(7):
            assert sum(p for p, *_ in P[s][a]) == pytest.approx(1.0)
            mass = np.zeros(18)
            for p, sp, _, _ in P[s][a]:
                mass[sp] += p
            np.testing.assert_allclose(mass, K[s, a], atol=1e-12)
    # toy_text convention: the stop outcome is the terminal one
    stop = P[5][6][0]
    assert stop[3] is True and stop[1] == 5


@pytest.mark.parametrize("target", [0, 7, 14, 17])
@pytest.mark.parametrize("action", range(6))
def test_rewards_in_P_are_the_rewards_of_step(target, action):
    env = ReminiscenceTherapyEnv(persona=scripted_patient(target), reward={"eta": 0.1})
    env.reset(seed=0)
    ((prob, next_state, reward, terminated),) = env.P[2][action]
    _, step_reward, step_terminated, _, _ = env.step(action)
    assert (prob, next_state, terminated) == (1.0, target, False)
    assert reward == pytest.approx(step_reward) and not step_terminated


def test_param_noise_redraws_the_patient_each_episode_reproducibly():
    env = ReminiscenceTherapyEnv(param_noise=0.3)
    env.reset(seed=1)
    first = env.dynamics.transitions.copy()
    env.reset()
    second = env.dynamics.transitions.copy()
    assert not np.allclose(first, second)
    env2 = ReminiscenceTherapyEnv(param_noise=0.3)
    env2.reset(seed=1)
    np.testing.assert_array_equal(env2.dynamics.transitions, first)
    # noise off: the persona itself
    assert ReminiscenceTherapyEnv().dynamics is make_patient("default")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"persona": "ultra"}, "unknown persona 'ultra'"),
        ({"params": {"conf_base": 1.0}}, r"unknown patient parameters \['conf_base'\]"),
        ({"reward": {"stop": -1}}, r"unknown reward terms \['stop'\]"),
        ({"max_rounds": 0}, "max_rounds must be a positive integer"),
        ({"n_triggers": 2.5}, "n_triggers must be a positive integer"),
        ({"param_noise": -0.1}, "param_noise must be"),
        ({"observation_mode": "image"}, "observation_mode"),
        ({"round_cap": "never"}, "round_cap"),
        ({"render_mode": "rgb_arr"}, "render_mode"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode.*:UserWarning")
def test_bad_constructor_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("ReminiscenceTherapy-v0", **kwargs)


def test_numpy_scalars_are_accepted_as_arguments():
    env = ReminiscenceTherapyEnv(n_triggers=np.int64(3), max_rounds=np.int32(10), param_noise=np.float32(0.1))
    assert (env.n_triggers, env.max_rounds) == (3, 10)


def test_params_overrides_change_the_dynamics():
    base = ReminiscenceTherapyEnv().dynamics.transitions
    changed = ReminiscenceTherapyEnv(params={"conf_base_clear": -0.5}).dynamics.transitions
    assert not np.allclose(base, changed)


def test_rgb_render_and_sb3_make_vec_env():
    from stable_baselines3.common.env_util import make_vec_env

    env = ReminiscenceTherapyEnv(render_mode="rgb_array", persona=scripted_patient(1))
    env.reset(seed=0)
    env.step(0)
    img = env.render()
    assert img.shape == (48, 240, 3) and img.dtype == np.uint8
    assert tuple(img[10, 100]) == (210, 70, 60)  # NR_Neg_Yes: the emotion block is red
    venv = make_vec_env("ReminiscenceTherapy-v0", n_envs=2, seed=0)  # SB3 asks for rgb_array
    assert venv.num_envs == 2
