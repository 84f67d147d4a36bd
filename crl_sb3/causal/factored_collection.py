"""Collecting a factored env's transitions: the uniform-random policy among the allowed actions.

[`collect_factored_transitions`][] runs that policy with the safety rules on -- the env's own mask
(``info["action_mask"]`` as Taxi gives it, or an ``action_masks()`` method, sb3-contrib's
convention) and any [`SafetyRule`][crl_sb3.envs.safety.SafetyRule] given -- and records one row
per step: ``<factor>_t`` for each factor, ``A_t``, ``<factor>_t1``, ``A_t1``, ``Reward``,
``episode``, ``step``, ``forced`` and ``allowed`` (the allowed actions as a bitmask: bit ``a`` set
= action ``a`` was allowed). On ``ReminiscenceTherapy-v0`` with
[`rt_factors`][crl_sb3.causal.factored.rt_factors] the first twelve columns are exactly those of
[`collect_transitions`][crl_sb3.causal.dataset.collect_transitions], row for row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3.causal.factored import FactorSpec, env_name
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.safety import EnvMaskRule, Rule, RuleSet, rule_list


class _OneEnv:
    """The two ``VecEnv`` calls [`RuleSet`][crl_sb3.envs.safety.RuleSet] makes to read
    ``action_masks()``, for one env."""

    def __init__(self, action_masks: Callable[[], Any]) -> None:
        self._action_masks = action_masks

    def has_attr(self, name: str) -> list[bool]:
        return [name == "action_masks"]

    def env_method(self, name: str) -> list[Any]:
        return [self._action_masks()]


def _method_masks(env: Any) -> Callable[[], Any] | None:
    """The env's ``action_masks`` method (through its wrappers), or ``None``."""
    try:
        method = env.get_wrapper_attr("action_masks")
    except AttributeError:
        method = getattr(getattr(env, "unwrapped", env), "action_masks", None)
    return method if callable(method) else None


def is_rt_env(env: Any) -> bool:
    """Whether ``env`` is (a wrapper of) the reminiscence-therapy env."""
    return isinstance(getattr(env, "unwrapped", env), ReminiscenceTherapyEnv)


def collection_rules(env: Any, rule: Rule | Literal["default"] = "default", env_mask: bool = True) -> list[Any]:
    """The rules collection runs with.

    :param rule: the user's rules; ``"default"``: the GiveChoice rule on the RT env, none elsewhere.
    :param env_mask: add the env's own mask ([`EnvMaskRule`][crl_sb3.envs.safety.EnvMaskRule]).
    :raises ValueError: for a ``GiveChoiceRule`` on another env (it reads the RT observations).
    """
    if isinstance(rule, str) and rule == "default":
        items: list[Any] = [DEFAULT_RULE] if is_rt_env(env) else []
    else:
        items = list(rule_list(rule))
    if any(isinstance(r, GiveChoiceRule) for r in items) and not is_rt_env(env):
        raise ValueError(
            f"a GiveChoiceRule counts ReminiscenceTherapy-v0's emotion and confusion; {env_name(env)} is another env: "
            "write its rule as a crl_sb3.envs.safety.SafetyRule"
        )
    if env_mask and not any(isinstance(r, EnvMaskRule) for r in items):
        items.append(EnvMaskRule())
    return items


def collect_factored_transitions(
    env: Any,
    factors: FactorSpec | None = None,
    steps: int = 20_000,
    seed: int = 0,
    rule: Rule | Literal["default"] = "default",
    env_mask: bool = True,
) -> pd.DataFrame:
    """Run the uniform-random policy among the allowed actions, with the rules on, and record it.

    Each step the rules ([`RuleSet`][crl_sb3.envs.safety.RuleSet], one session) give a forced
    action (executed, the row flagged ``forced``; no random number is drawn) or the allowed
    actions, among which the policy draws uniformly from its own stream (``default_rng([seed, 1])``,
    never the env's). Episodes end on ``terminated`` or ``truncated`` and the next one starts with
    ``env.reset()``; the first reset gets ``seed``.

    :param env: a Gymnasium env or an env id (``"Taxi-v4"``).
    :param factors: the env's factors (default: [`FactorSpec.for_env`][]).
    :param steps: rows to record, >= 1; the last episode may be cut.
    :param seed: seeds the env's first reset and, as a separate stream, the policy.
    :param rule: safety rules (a [`SafetyRule`][crl_sb3.envs.safety.SafetyRule], a
        [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], a list of them or ``None``);
        ``"default"``: the GiveChoice rule on the RT env, none elsewhere.
    :param env_mask: respect the env's own mask (``info["action_mask"]`` or ``action_masks()``).
    :raises FactorSpecError: for factors that do not fit the env, or a non-``Discrete`` action space.
    """
    if not is_int(steps) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if isinstance(env, str):
        import gymnasium as gym

        env = gym.make(env)
    factors = (factors if factors is not None else FactorSpec.for_env(env)).check_env(env)
    rules = RuleSet(collection_rules(env, rule, env_mask), n_envs=1, n_actions=factors.n_actions, n_free=factors.n_free)
    if (method := _method_masks(env)) is not None:
        rules.bind(_OneEnv(method))
    rng = np.random.default_rng([seed, 1])  # not the env's own stream
    n = int(steps)
    s, a, s1 = (np.empty(n, dtype=np.int64) for _ in range(3))
    reward = np.empty(n)
    episode, step, allowed = (np.empty(n, dtype=np.int64) for _ in range(3))
    forced, last = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    weights = np.int64(1) << np.arange(factors.n_actions, dtype=np.int64)
    obs, info = env.reset(seed=seed)
    rules.start(_batch(obs), [info])
    ep = t = 0
    for i in range(n):
        must, may = rules.constraints()
        if must[0] >= 0:
            action, mask, forced[i] = int(must[0]), np.int64(1) << int(must[0]), True
        else:
            ok = rules.free_mask if may is None else may[0]
            choices = np.flatnonzero(ok)
            action, mask = int(choices[rng.integers(0, len(choices))]), weights[ok].sum()
        next_obs, r, terminated, truncated, step_info = env.step(action)
        done = bool(terminated or truncated)
        s[i], a[i], s1[i], reward[i] = factors.observation_index(obs), action, factors.observation_index(next_obs), r
        episode[i], step[i], allowed[i], last[i] = ep, t, mask, done
        if i == n - 1:
            break  # no reset follows the last step
        new_obs, reset_info = env.reset() if done else (next_obs, None)
        rules.advance(
            _batch(obs),
            np.array([action]),
            _batch(next_obs),
            np.array([done]),
            [step_info],
            _batch(new_obs),
            None if reset_info is None else [reset_info],
        )
        obs, ep, t = new_obs, ep + done, 0 if done else t + 1
    return _frame(factors, s, a, s1, reward, episode, step, forced, allowed, last)


def _batch(obs: Any) -> np.ndarray:
    """One observation as a batch of one (what RuleSet reads)."""
    return np.asarray(obs)[None]


def _frame(
    factors: FactorSpec,
    s: np.ndarray,
    a: np.ndarray,
    s1: np.ndarray,
    reward: np.ndarray,
    episode: np.ndarray,
    step: np.ndarray,
    forced: np.ndarray,
    allowed: np.ndarray,
    last: np.ndarray,
) -> pd.DataFrame:
    """The recorded arrays as the dataset (the RT record's column order and dtypes)."""
    values_t, values_t1 = factors.state_values(s), factors.state_values(s1)
    a_next = pd.array(np.append(a[1:], 0), dtype="Int64")
    a_next[last | (np.arange(len(a)) == len(a) - 1)] = pd.NA
    return pd.DataFrame(
        {
            **{c: values_t[:, j] for j, c in enumerate(factors.columns_t)},
            "A_t": a,
            **{c: values_t1[:, j] for j, c in enumerate(factors.columns_t1)},
            "A_t1": a_next,
            "Reward": reward,
            "episode": episode,
            "step": step,
            "forced": forced,
            "allowed": allowed,
        }
    )


__all__ = ["collect_factored_transitions", "collection_rules", "is_rt_env"]
