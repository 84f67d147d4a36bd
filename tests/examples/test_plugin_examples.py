"""CRL on environments nobody here wrote (examples/taxi_crl.py, cartpole_crl.py, frozenlake_safe.py).

The scripts run on a tiny budget; the replay buffer holds exactly the executed actions on every
env (and no masked one where there is a mask); the FrozenLake rule is never violated; Taxi's exact
evaluation agrees with a Monte-Carlo estimate of the same policy within its sampling error.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))

import cartpole_crl  # noqa: E402
import frozenlake_safe  # noqa: E402
import taxi_crl  # noqa: E402
from plugin_helpers import ToyTextMDP, greedy_policy, iqm_ci  # noqa: E402

from crl_sb3.common.routing import BRANCHES  # noqa: E402
from crl_sb3.qlearning import QLearning  # noqa: E402


class ActionLog(gym.Wrapper):
    """Records every action the env is asked to execute, and the observation it was taken in."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.actions: list[int] = []
        self.observations: list[Any] = []
        self._obs: Any = None

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action: Any) -> Any:
        self.actions.append(int(action))
        self.observations.append(self._obs)
        out = self.env.step(action)
        self._obs = out[0]
        return out


def branch_counts(model: Any) -> dict[str, int]:
    return dict(zip(BRANCHES, model._crl_router.counts.tolist()))


# -- the scripts ---------------------------------------------------------------------------------
SCRIPTS = {
    "taxi_crl.py": "--seeds 1 --episodes 8 --eval-every 4 --methods rl crl_dynamic",
    "frozenlake_safe.py": "--seeds 1 --episodes 40",
    # the guide arm alone: a guide trained, saved, loaded and routed through (all three arms: slow)
    "cartpole_crl.py": "--seeds 1 --budget 1100 --eval-every 550 --eval-episodes 2 --guide guide --guide-steps 64"
    " --arms crl_guide",
    "cartpole_crl.py all arms": "--seeds 1 --budget 1100 --eval-every 550 --eval-episodes 2 --guide guide"
    " --guide-steps 64",
}


@pytest.mark.parametrize("script", [pytest.param(s, marks=pytest.mark.slow) if "all arms" in s else s for s in SCRIPTS])
def test_example_runs_and_prints_its_summary(tmp_path, script):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES.parent), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / script.split()[0]), *SCRIPTS[script].split()],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| IQM [95% CI] |" in out.stdout
    if script == "frozenlake_safe.py":
        assert "rule never violated: OK" in out.stdout


# -- replay audits -------------------------------------------------------------------------------
def audit(model: Any, logs: list[ActionLog]) -> tuple[np.ndarray, np.ndarray]:
    """Check the buffer against what each env executed, in order; return the stored (obs, actions)."""
    buffer = model.replay_buffer
    n = buffer.pos
    assert not buffer.full and n > 0
    for i, log in enumerate(logs):
        assert len(log.actions) == n  # every executed step was stored, and no other
        np.testing.assert_array_equal(buffer.actions[:n, i, 0], log.actions)
        np.testing.assert_array_equal(buffer.observations[:n, i].reshape(n, -1), np.reshape(log.observations, (n, -1)))
    return buffer.observations[:n].reshape(-1).astype(np.int64), buffer.actions[:n].reshape(-1).astype(np.int64)


def test_taxi_buffer_holds_the_executed_actions_and_no_masked_one():
    prior = taxi_crl.taxi_prior(gym.make("Taxi-v4"))
    model = taxi_crl.make_model("crl_dynamic", seed=0, episodes=30, prior=prior, n_envs=2, wrapper_class=ActionLog)
    model.learn(3000)
    obs, actions = audit(model, list(model.env.envs))
    masks = taxi_crl.env_masks(gym.make("Taxi-v4"))
    assert masks[obs, actions].all()  # no executed action is one the env's mask excludes
    counts = branch_counts(model)
    assert counts["dag"] > 0 and counts["safety"] > 0  # the prior was followed; one-action masks forced
    assert not masks.all()  # the audit can fail: Taxi's mask does exclude actions


@pytest.mark.parametrize("arm", ["crl_heuristic", "crl_guide"])
def test_cartpole_buffer_holds_the_executed_actions(arm):
    from stable_baselines3 import PPO

    guide = PPO("MlpPolicy", gym.make("CartPole-v1"), seed=0, device="cpu") if arm == "crl_guide" else None
    log = ActionLog(gym.make("CartPole-v1"))
    small = {"learning_starts": 200, "train_freq": 64, "gradient_steps": 4, "policy_kwargs": {"net_arch": [32]}}
    model = cartpole_crl.make_model(arm, seed=0, guide=guide, env=log, **small)  # the zoo's, but a quick train
    model.learn(800)  # warm-up included: routed and stored as executed
    audit(model, [log])
    assert branch_counts(model)["dag"] > 0
    # the DAG branch executes the prior's action: at least that many executed actions agree with it
    if arm == "crl_heuristic":
        suggested = np.array([cartpole_crl.heuristic(o) for o in log.observations])
    else:
        suggested, _ = guide.predict(np.array(log.observations), deterministic=True)
    assert (np.array(log.actions) == suggested).sum() >= branch_counts(model)["dag"]


@pytest.mark.parametrize("slippery", [True, False])
def test_frozenlake_rule_is_never_violated(slippery):
    kwargs = {"map_name": "4x4", "is_slippery": slippery}
    rule = frozenlake_safe.AvoidHoles(gym.make("FrozenLake-v1", **kwargs).unwrapped.desc)
    results = {}
    for name, use in (("rule", rule), ("none", None)):
        model = frozenlake_safe.make_model(kwargs, use, seed=0, episodes=150, wrapper_class=ActionLog)
        model.learn(2000)
        obs, actions = audit(model, list(model.env.envs))
        results[name] = int((~rule.masks[obs, actions]).sum())
        assert frozenlake_safe.violations(model, rule)[0] == results[name]
    assert results["rule"] == 0
    assert results["none"] > 0  # without the rule such moves happen: the audit is not vacuous


def test_frozenlake_rule_masks_aims_at_holes_and_predict_keeps_it():
    env = gym.make("FrozenLake-v1")
    rule = frozenlake_safe.AvoidHoles(env.unwrapped.desc)
    # the 4x4 map: SFFF / FHFH / FFFH / HFFG; state 4 (row 1, col 0): down is (2, 0), frozen; right is (1, 1), a hole
    assert rule.masks[4].tolist() == [True, True, False, True]
    assert rule.masks[0].all() and rule.masks[6].tolist() == [False, True, False, True]
    rng = np.random.default_rng(0)
    model = QLearning("TabularPolicy", env, rule=rule, seed=0)
    model.q_table[:] = rng.normal(size=model.q_table.shape)  # a greedy choice that often aims at a hole
    actions, _ = model.predict(np.arange(16))
    assert rule.masks[np.arange(16), actions].all()
    np.testing.assert_array_equal(actions, greedy_policy(model.q_table, rule.masks))


def test_frozenlake_rule_costs_success_in_one_state_only():
    """On the slippery 4x4 lake the rule's cost is state 6, between two holes, where the best move aims at one."""
    env = gym.make("FrozenLake-v1")
    mdp, rule = ToyTextMDP(env), frozenlake_safe.AvoidHoles(env.unwrapped.desc)
    best, within = mdp.success_probabilities(100)[0], mdp.success_probabilities(100, masks=rule.masks)[0]
    assert within < best - 0.05
    # one backup of the best 99-step success probabilities: the first move's success, per state and move
    later = mdp.success_probabilities(99)
    w = mdp.p * (mdp.r > 0) + mdp.p * mdp.cont * (mdp.r <= 0) * later[mdp.s1]
    q = np.bincount(mdp.s * 4 + mdp.a, weights=w, minlength=64).reshape(16, 4)
    frozen = np.flatnonzero(np.isin(np.asarray(env.unwrapped.desc, dtype="U1").reshape(-1), ["S", "F"]))
    best_masked = [int(s) for s in frozen if not rule.masks[s, q[s].argmax()]]
    assert best_masked == [6]
    assert q[6, [0, 2]].min() > q[6, [1, 3]].max() + 0.2  # aiming at a hole beats sliding into one


# -- exact evaluation vs Monte Carlo --------------------------------------------------------------
def monte_carlo(
    env: gym.Env[Any, Any], policy: np.ndarray, gamma: float, episodes: int, seed: int, horizon: int
) -> np.ndarray:
    """Discounted return of each of ``episodes`` episodes from the env's own resets, following ``policy``.

    Episodes are cut after ``horizon`` steps (the raw env, without the wrappers' per-step cost).
    """
    raw = env.unwrapped
    returns = np.empty(episodes)
    for k in range(episodes):
        obs, _ = raw.reset(seed=seed if k == 0 else None)
        total, discount = 0.0, 1.0
        for _ in range(horizon):
            obs, reward, terminated, _, _ = raw.step(int(policy[obs]))
            total += discount * float(reward)
            discount *= gamma
            if terminated:
                break
        returns[k] = total
    return returns


@pytest.mark.parametrize("which", ["optimal", "perturbed"])
def test_taxi_exact_values_agree_with_monte_carlo(which):
    horizon = 1000
    env = gym.make("Taxi-v4")
    gamma, mdp, masks = taxi_crl.GAMMA, ToyTextMDP(env), taxi_crl.env_masks(env)
    q_star = mdp.q_values(mdp.optimal_values(gamma), gamma)
    # perturbed: Q* plus noise, a policy that detours from some start states and loops from ~6% of them
    q = q_star if which == "optimal" else q_star + np.random.default_rng(1).normal(0, 0.5, q_star.shape)
    model = QLearning.from_q_table(q, gym.make("Taxi-v4"), gamma=gamma)
    policy = greedy_policy(model.q_table, masks)
    # the policy evaluated is the model's own: predict under the env's mask, on every state
    actions, _ = model.predict(np.arange(500), action_masks=masks)
    np.testing.assert_array_equal(actions, policy)
    exact = float(mdp.start @ mdp.policy_values(policy, gamma))
    returns = monte_carlo(env, policy, gamma, episodes=1500, seed=7, horizon=horizon)
    se = returns.std(ddof=1) / math.sqrt(len(returns))
    # a run cut at the horizon misses at most gamma^H * max|r| / (1 - gamma) of its return
    cut = gamma**horizon * 20 / (1 - gamma)
    assert abs(returns.mean() - exact) <= 4 * se + cut, (returns.mean(), exact, se)
    if which == "optimal":
        assert exact > 6 and returns.std() > 0  # V* ~ 6.33; start states differ
    else:
        assert exact < float(mdp.start @ mdp.optimal_values(gamma)) - 1  # really another policy


def test_frozenlake_exact_success_agrees_with_monte_carlo():
    env = gym.make("FrozenLake-v1")  # slippery 4x4, 100-step limit
    mdp = ToyTextMDP(env)
    best = mdp.success_probabilities(100)
    policy = greedy_policy(mdp.q_values(mdp.optimal_values(0.999), 0.999))
    exact = mdp.success_probabilities(100, policy)[0]
    wins = monte_carlo(env, policy, 1.0, episodes=2000, seed=3, horizon=100)  # return 1 = reached the goal
    se = math.sqrt(exact * (1 - exact) / len(wins))
    assert abs(wins.mean() - exact) <= 4 * se
    assert exact <= best[0] + 1e-12 and exact > 0.7


def test_taxi_prior_is_domain_knowledge_where_it_speaks():
    env = gym.make("Taxi-v4")
    mdp, masks, prior = ToyTextMDP(env), taxi_crl.env_masks(env), taxi_crl.taxi_prior(env)
    q_star = mdp.q_values(mdp.optimal_values(taxi_crl.GAMMA), taxi_crl.GAMMA)
    given = np.flatnonzero(prior >= 0)
    assert 50 < len(given) < 250  # partial: a subset of the states
    assert masks[given, prior[given]].all()  # never an action the env's mask excludes
    best = q_star[given].max(axis=1)
    np.testing.assert_allclose(q_star[given, prior[given]], best, atol=1e-9)  # an optimal action


class InfoMask(gym.Wrapper):
    """``action_masks()`` from the last ``info["action_mask"]`` (the snippet of docs/your-env.md)."""

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self.mask = info["action_mask"]
        return obs, info

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.mask = out[4]["action_mask"]
        return out

    def action_masks(self) -> np.ndarray:
        return self.mask.astype(bool)


def test_taxi_evaluation_needs_the_mask_and_the_documented_wrapper_gives_it():
    from sb3_contrib.common.maskable.evaluation import evaluate_policy as masked_evaluation
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make("Taxi-v4")
    mdp, masks = ToyTextMDP(env), taxi_crl.env_masks(env)
    q = mdp.q_values(mdp.optimal_values(taxi_crl.GAMMA), taxi_crl.GAMMA) - 8.0  # every allowed value < 0
    q[~masks] = 0.0  # as after training under the mask: the masked entries were never updated
    model = QLearning.from_q_table(q, env, gamma=taxi_crl.GAMMA)
    plain, _ = evaluate_policy(model, make_vec_env("Taxi-v4", n_envs=1, seed=0), n_eval_episodes=5)
    masked, _ = masked_evaluation(model, make_vec_env("Taxi-v4", n_envs=1, seed=0, wrapper_class=InfoMask), 5)
    assert plain < 0 < 5 < masked  # SB3's loop: masked no-ops; with the mask: the optimal policy (~8)


def test_iqm_ci_handles_runs_that_never_reach_the_target():
    out = iqm_ci({"a": [100.0, 200.0, 300.0, 400.0, math.inf], "b": [5.0] * 5})
    assert out["a"][0] == pytest.approx(300.0)  # the middle three of five
    assert math.isinf(out["a"][2]) and out["b"] == (5.0, 5.0, 5.0)


@pytest.mark.slow  # the causal pipeline collects 20,000 steps and runs PC (~15 s)
def test_the_causal_taxi_prior_routes():
    prior = taxi_crl.causal_prior()
    table = np.asarray(prior.as_array())
    assert table.shape == (500,)
    masks = taxi_crl.env_masks(gym.make("Taxi-v4"))
    given = np.flatnonzero(table >= 0)
    assert masks[given, table[given]].all()  # it suggests only allowed actions (possibly none at all)
    model = QLearning("TabularPolicy", gym.make("Taxi-v4"), method="crl_dynamic", prior=prior, seed=0)
    model.learn(500)
    counts = branch_counts(model)
    assert counts["dag"] + counts["dag_none"] > 0  # the DAG branch was taken; where silent, the learner acts
