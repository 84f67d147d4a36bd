"""Reference policies and the reference values of a persona.

Three reference policies, each with the GiveChoice rule on or off:

* ``random``: uniform over the six robot actions 0-5 (the policy that produced the paper's
  causal-discovery data);
* ``easy``: always EasyPrompt;
* ``optimal``: the optimal policy of the augmented session state, by dynamic programming.

[`reference_values`][] gives their exact expected return, length and stop probability, and
[`effect_vs_easy`][] the exact effect of each robot action on the immediate reward;
[`simulate`][] runs any policy through the Gymnasium env and returns per-episode figures.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from crl_sb3._deprecated import moved
from crl_sb3.envs.metrics import paper_metrics
from crl_sb3.envs.patient import PatientModel, PatientParams, make_patient
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rollout import rollout
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.session import OptimalSolution, SessionModel, SessionRules
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, Action

REFERENCE_POLICIES: tuple[str, ...] = ("random", "easy", "optimal")

#: ``policy(observation, info, rng) -> action``; ``info`` is the env's info dict.
Policy = Callable[[int, Mapping[str, Any], np.random.Generator], int]


def random_policy() -> np.ndarray:
    """Uniform over the six robot actions 0-5 (GiveChoice comes only from the rule)."""
    policy = np.zeros((N_STATES, N_ACTIONS))
    policy[:, :N_ROBOT_ACTIONS] = 1.0 / N_ROBOT_ACTIONS
    return policy


def effect_vs_easy(patient: PatientModel, reward: RewardConfig | None = None) -> np.ndarray:
    """Exact expected immediate reward of each robot action minus EasyPrompt's, ``(18, 6)``."""
    model = SessionModel(patient, reward, SessionRules(rule=None))
    return model.robot_reward - model.robot_reward[:, :1]


def easy_policy() -> np.ndarray:
    """Always EasyPrompt, as action probabilities ``(18, 7)``."""
    policy = np.zeros((N_STATES, N_ACTIONS))
    policy[:, Action.EasyPrompt] = 1.0
    return policy


@dataclass
class ReferenceValue:
    """Exact figures of one reference policy.

    :param policy: ``random``, ``easy`` or ``optimal``.
    :param rule: whether the GiveChoice rule was on.
    :param expected_return: expected undiscounted return of a session.
    :param expected_length: expected rounds per session.
    :param p_stop: probability that the patient stops early.
    """

    policy: str
    rule: bool
    expected_return: float
    expected_length: float
    p_stop: float


def session_model(
    persona: str | os.PathLike[str] | PatientModel | PatientParams = "default",
    reward: RewardConfig | Mapping[str, float] | None = None,
    rule: bool = True,
    n_triggers: int = 15,
    max_rounds: int = 50,
) -> SessionModel:
    """The augmented-state model for a persona, with the rule on or off."""
    rules = SessionRules(n_triggers, max_rounds, GiveChoiceRule() if rule else None)
    return SessionModel(make_patient(persona), RewardConfig.from_any(reward), rules)


def reference_values(
    persona: str | os.PathLike[str] | PatientModel | PatientParams = "default",
    reward: RewardConfig | Mapping[str, float] | None = None,
) -> list[ReferenceValue]:
    """Exact reference values of a persona, with the safety rule on and off.

    :param persona: anything [`make_patient`][crl_sb3.envs.patient.make_patient] accepts.
    :param reward: reward-term overrides.
    """
    out = []
    for rule in (True, False):
        model = session_model(persona, reward, rule)
        solution = model.optimal()
        policies = {"random": random_policy(), "easy": easy_policy(), "optimal": model.policy_array(solution)}
        for name in REFERENCE_POLICIES:
            ev = model.evaluate(policies[name])
            out.append(ReferenceValue(name, rule, ev.expected_return, ev.expected_length, ev.p_stop))
    return out


def stationary_share(model: SessionModel, solution: OptimalSolution) -> tuple[float, np.ndarray]:
    """How stationary the optimal policy is in the 18-state observation.

    :return: the share of expected unforced decisions at which the optimal action equals the
        most frequent optimal action of that observation, and that per-state action.
    """
    pi = model.policy_array(solution)
    ev = model.evaluate(pi, record=True)
    assert ev.occupancy is not None
    free = ev.occupancy * (~model.forced)[None, None, :, :, None]
    votes = np.einsum("htncs,htncsa->sa", free, pi)
    best = votes.argmax(axis=1)
    total = votes.sum()
    share = float(votes[np.arange(N_STATES), best].sum() / total) if total > 0 else 1.0
    return share, best


# --- Monte-Carlo simulation through the Gymnasium env -------------------------------------


@dataclass
class SimulationResult:
    """Per-episode figures of a policy run through the env.

    :param returns: undiscounted return per episode.
    :param lengths: rounds per episode.
    :param early_stops: whether each episode ended with the patient stopping.
    :param forced: rounds on which the rule forced GiveChoice, per episode.
    """

    returns: np.ndarray
    lengths: np.ndarray
    early_stops: np.ndarray
    forced: np.ndarray

    def summary(self) -> dict[str, float]:
        """The paper's metrics: mean return, shares > 150 and < 50, length, share >= 40."""
        return {
            "episodes": float(len(self.returns)),
            "std_return": float(self.returns.std(ddof=1)) if len(self.returns) > 1 else 0.0,
            **paper_metrics(self.returns, self.lengths),
            "early_stop_rate": float(self.early_stops.mean()),
            "forced_per_episode": float(self.forced.mean()),
        }


def table_policy(policy: np.ndarray) -> Policy:
    """A policy from per-state action probabilities ``(18, 7)``."""
    cum = np.cumsum(np.asarray(policy, dtype=float), axis=1)

    def act(obs: int, info: Mapping[str, Any], rng: np.random.Generator) -> int:
        return min(int(np.searchsorted(cum[obs], rng.random(), side="right")), N_ACTIONS - 1)

    return act


def dp_policy(solution: OptimalSolution) -> Policy:
    """The DP optimum as an env policy (it reads round, triggers and streaks from ``info``)."""

    def act(obs: int, info: Mapping[str, Any], rng: np.random.Generator) -> int:
        return solution.action(info["round"], info["triggers_used"], info["neg_streak"], info["conf_streak"], obs)

    return act


def simulate(
    env: ReminiscenceTherapyEnv,
    policy: Policy,
    episodes: int,
    seed: int,
    rule: GiveChoiceRule | None = DEFAULT_RULE,
) -> SimulationResult:
    """Run ``episodes`` sessions of ``policy`` (with the safety rule applied on top).

    :param env: the environment (unwrapped or wrapped; discrete observations).
    :param policy: see [`Policy`][].
    :param episodes: number of sessions (>= 1).
    :param seed: seeds the env at the first reset and (as a distinct stream) the policy.
    :param rule: the GiveChoice rule, or ``None``.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    # The policy's stream must differ from the env's: reset(seed=seed) seeds the env with
    # SeedSequence(seed), and default_rng(seed) would replay the very same numbers.
    rng = np.random.default_rng([seed, 1])
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=int)
    stops = np.zeros(episodes, dtype=bool)
    forced = np.zeros(episodes, dtype=int)

    def act(obs: Any, info: Mapping[str, Any], is_forced: bool) -> Any:
        return GIVE_CHOICE if is_forced else policy(obs, info, rng)  # no draw where the rule decides

    for step in rollout(env, act, rule, seed=seed, episodes=episodes):
        i = step.episode
        returns[i] += step.reward
        lengths[i] += 1
        forced[i] += step.forced
        if step.done:
            stops[i] = step.info["early_stop"]
    return SimulationResult(returns, lengths, stops, forced)


# moved up to the priors (removed in 0.3.0)
__getattr__ = moved(__name__, "crl_sb3.priors.oracle", ["oracle_prior"])
