"""sb3-contrib's MaskablePPO on ReminiscenceTherapy-v0: the env's mask makes the safety rule part of the policy.

The rule fires on the streaks, which the observation does not show, so only the mask can tell
the policy that GiveChoice is due. Every must-fire decision below is computed independently of
the mask, from the streaks in ``info`` and ``GiveChoiceRule.fires``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

sb3_contrib = pytest.importorskip("sb3_contrib")
th = pytest.importorskip("torch")

from sb3_contrib import MaskablePPO  # noqa: E402
from sb3_contrib.common.maskable.utils import get_action_masks  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from crl_sb3.envs.rule import DEFAULT_RULE  # noqa: E402
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS  # noqa: E402

TRAIN_STEPS = 2048  # one rollout of MaskablePPO's default n_steps
EVAL_EPISODES = 20


class MaskRecorder(gym.Wrapper):
    """Records the env's mask at every decision of a (DummyVecEnv-autoreset) training run.

    It has no ``action_masks`` of its own: MaskablePPO still reads the env's method, and this
    records what the env gives at each state an action will be chosen in.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.masks: list[np.ndarray] = []

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        self.masks.append(self.env.unwrapped.action_masks())
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        if not (out[2] or out[3]):  # after an end the next decision is at the reset state
            self.masks.append(self.env.unwrapped.action_masks())
        return out


class BufferSnapshot(BaseCallback):
    """Copies the rollout buffer's masks and actions at the end of every rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.masks: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        self.masks.append(buffer.action_masks.copy())
        self.actions.append(buffer.actions.copy())


@pytest.fixture(scope="module")
def trained():
    # one thread: faster for a 64-unit MLP on a shared machine, and the same float sums every run
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        env = MaskRecorder(gym.make("ReminiscenceTherapy-v0"))
        model = MaskablePPO("MlpPolicy", env, seed=0)
        snapshot = BufferSnapshot()
        model.learn(TRAIN_STEPS, callback=snapshot)
        yield model, env.masks, snapshot
    finally:
        th.set_num_threads(threads)


def must_fire(info: dict[str, Any], done: bool) -> bool:
    """The rule for the next decision, from the streaks alone (a new session starts at 0)."""
    return not done and DEFAULT_RULE.fires(info["neg_streak"], info["conf_streak"])


def run_episodes(model: Any, masked: bool, deterministic: bool, seed: int) -> tuple[int, int, int]:
    """Plays ``EVAL_EPISODES`` sessions with ``model.predict``.

    :return: must-fire decisions, must-fire decisions that did not execute GiveChoice, and quiet
        decisions that executed GiveChoice.
    """
    env = gym.make("ReminiscenceTherapy-v0")
    th.manual_seed(seed)  # predict(deterministic=False) samples from torch's generator
    fired = missed = unforced_give_choice = 0
    for episode in range(EVAL_EPISODES):
        obs, info = env.reset(seed=seed + episode)
        fire = False  # streaks are 0 at the start
        done = False
        while not done:
            mask = env.unwrapped.action_masks()
            assert bool(mask[GIVE_CHOICE]) == fire  # the env's mask is the rule (see test_action_masks)
            action, _ = model.predict(obs, action_masks=mask if masked else None, deterministic=deterministic)
            action = int(action)
            fired += fire
            missed += fire and action != GIVE_CHOICE
            unforced_give_choice += not fire and action == GIVE_CHOICE
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            fire = must_fire(info, done)
    return fired, missed, unforced_give_choice


@pytest.mark.parametrize("deterministic", [False, True])
def test_masked_predict_executes_give_choice_exactly_when_the_rule_fires(trained, deterministic):
    model, _, _ = trained
    fired, missed, unforced = run_episodes(model, masked=True, deterministic=deterministic, seed=100)
    assert fired >= 20  # enough must-fire decisions to mean something
    assert missed == 0 and unforced == 0


def test_unmasked_predict_misses_must_fire_steps(trained):
    # the contrast: the observation does not show the streaks, so without the mask the policy
    # cannot know when GiveChoice is due (seeded: the same count every run)
    model, _, _ = trained
    fired, missed, _ = run_episodes(model, masked=False, deterministic=False, seed=100)
    assert fired >= 20
    assert missed >= 1


def test_masked_predict_on_a_vec_env_with_get_action_masks(trained):
    model, _, _ = trained
    vec = make_vec_env("ReminiscenceTherapy-v0", n_envs=4, seed=7)
    th.manual_seed(7)
    obs = vec.reset()
    fire = np.zeros(vec.num_envs, dtype=bool)
    fired = 0
    for _ in range(300):
        masks = get_action_masks(vec)
        assert masks.shape == (vec.num_envs, N_ACTIONS)
        np.testing.assert_array_equal(masks[:, GIVE_CHOICE], fire)
        actions, _ = model.predict(obs, action_masks=masks)
        np.testing.assert_array_equal(actions == GIVE_CHOICE, fire)
        fired += int(fire.sum())
        obs, _, dones, infos = vec.step(actions)
        fire = np.array([must_fire(info, bool(done)) for info, done in zip(infos, dones)])
    assert fired >= 20


def find_state_both_ways(seed: int = 3) -> tuple[Any, np.ndarray, np.ndarray]:
    """An observation met once with the rule firing and once quiet (the streaks differ)."""
    env = gym.make("ReminiscenceTherapy-v0")
    rng = np.random.default_rng(seed)
    seen: dict[int, dict[bool, np.ndarray]] = {}
    obs, _ = env.reset(seed=seed)
    for _ in range(5000):
        mask = env.unwrapped.action_masks()
        seen.setdefault(int(obs), {})[bool(mask[GIVE_CHOICE])] = mask
        if len(seen[int(obs)]) == 2:
            return obs, seen[int(obs)][True], seen[int(obs)][False]
        action = GIVE_CHOICE if mask[GIVE_CHOICE] else int(rng.integers(N_ROBOT_ACTIONS))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    raise AssertionError("no observation was met both with the rule firing and quiet")


def test_masked_distribution_log_probabilities(trained):
    model, _, _ = trained
    obs, fire_mask, quiet_mask = find_state_both_ways()
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    give_choice = th.tensor([GIVE_CHOICE])
    with th.no_grad():
        # must fire: GiveChoice has probability 1, the distribution no entropy
        _, log_prob, entropy = model.policy.evaluate_actions(obs_tensor, give_choice, action_masks=fire_mask)
        assert abs(float(log_prob)) < 1e-6 and abs(float(entropy)) < 1e-6
        fire = model.policy.get_distribution(obs_tensor, action_masks=fire_mask)
        assert abs(float(fire.log_prob(give_choice))) < 1e-6
        # quiet, same observation: GiveChoice has probability 0, the six robot actions share 1
        quiet = model.policy.get_distribution(obs_tensor, action_masks=quiet_mask)
        probs = quiet.distribution.probs[0].numpy()
        assert probs[GIVE_CHOICE] == 0.0
        assert abs(float(probs[:N_ROBOT_ACTIONS].sum()) - 1.0) < 1e-6
        assert (probs[:N_ROBOT_ACTIONS] > 0).all() and float(quiet.entropy()) > 0
        _, log_prob, _ = model.policy.evaluate_actions(obs_tensor, give_choice, action_masks=quiet_mask)
        assert float(log_prob) < -1e6  # sb3-contrib's masked logit: exp() of it is 0
        # and without a mask the policy would offer GiveChoice here: the mask makes the difference
        unmasked = model.policy.get_distribution(obs_tensor).distribution.probs[0].numpy()
        assert unmasked[GIVE_CHOICE] > 0.01


def test_rollout_buffer_holds_the_env_masks_and_the_rule_was_respected_in_training(trained):
    model, recorded, snapshot = trained
    assert len(snapshot.masks) == TRAIN_STEPS // model.n_steps == 1
    stored = snapshot.masks[0][:, 0, :]  # (n_steps, n_envs=1, 7), float32 in the buffer
    actions = snapshot.actions[0][:, 0, 0].astype(int)
    expected = np.array(recorded[: model.n_steps], dtype=np.float32)
    np.testing.assert_array_equal(stored, expected)
    fires = expected[:, GIVE_CHOICE] == 1
    assert fires.sum() >= 20 and (~fires).sum() >= 1000
    np.testing.assert_array_equal(actions == GIVE_CHOICE, fires)  # sampled under the mask
