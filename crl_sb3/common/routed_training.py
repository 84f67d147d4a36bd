"""Training-time routing of a routed model: the SB3 hooks that route each step and advance the rules.

``_sample_action`` is replaced -- so the routed action is the action the env executes *and* the
one stored in the replay buffer, warm-up steps included, with the router's random branch in
place of the algorithm's own epsilon-greedy -- and ``_store_transition`` keeps the safety rules'
counters per env, then hands the learner what they say of the next step (the declared hook
``_crl_transition_stored``, where ``QLearning`` makes its TD update).
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import numpy as np

from crl_sb3.common.routed_horizon import RoutedHorizon
from crl_sb3.common.routing import Router
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.safety import RuleSet
from crl_sb3.envs.spaces import GIVE_CHOICE


class NextStep(NamedTuple):
    """What the rules say of the step that follows a transition, per env."""

    obs: Any
    """The observations the step reached (the terminal one where an episode ended)."""
    forced: np.ndarray
    """The action a rule forces next (-1: none)."""
    allowed: np.ndarray | None
    """The actions allowed next ``(n, n_actions)`` (``None``: the free ones)."""


class RoutedTraining(RoutedHorizon):
    """The SB3 training hooks of a routed model (see the module docstring)."""

    _crl_last_branches: np.ndarray | None = None
    _crl_warned_shield: bool = False

    def _crl_ensure(self, n_envs: int) -> tuple[Router, RuleSet]:
        router, rules = self._crl_router, self._crl_rules
        if (
            router is not None
            and rules is not None
            and rules.n_envs == n_envs
            and router.prior is self._crl_prior_slot.bound
        ):
            return router, rules  # every step but the first: nothing to build or check
        rule = self._crl_rule_now()
        bound = self._crl_prior()
        if self._crl_router is None:
            self._crl_router = Router(self.crl_schedule, bound, self.crl_seed, n_free=self._crl_free())
        elif bound is not None:
            self._crl_router.prior = bound  # a loaded router asks the model's own bound prior (the same table)
        if self._crl_rules is None or self._crl_rules.n_envs != n_envs:
            rules = RuleSet(rule, n_envs, self._crl_n_actions(), self._crl_free(), give_choice=GIVE_CHOICE)
            env = getattr(self, "env", None)
            rules.bind(env)
            reset_infos = getattr(env, "reset_infos", None)
            infos = list(reset_infos) if reset_infos is not None and len(reset_infos) == n_envs else None
            rules.start(getattr(self, "_last_obs", None), infos)
            self._crl_rules = rules
            self._crl_check_shield(env)
        return self._crl_router, self._crl_rules

    def _crl_check_shield(self, env: Any) -> None:
        """Warn once when the env's shield enforces a GiveChoice rule that fires where the model's does not.

        The shield then overrides the model there (e.g. ``rule=None``, the rule-off ablation, on the
        default ``gym.make("ReminiscenceTherapy-v0")``): say so, and how to train unshielded.
        """
        if self._crl_warned_shield or env is None or not hasattr(env, "has_attr"):
            return
        try:
            if not np.all(env.has_attr("shield_give_choice_rule")):  # SB3 returns one bool for all envs
                return
            enforced = [r for r in env.get_attr("shield_give_choice_rule") if r is not None]
        except (AttributeError, TypeError):  # not a VecEnv (or an old one)
            return
        own = self.crl_give_choice_rule
        looser = [r for r in enforced if _fires_where_other_does_not(r, own)]
        if not looser:
            return
        self._crl_warned_shield = True
        warnings.warn(
            f"the env's safety shield enforces {looser[0]!r}, which fires where this {type(self).__name__}'s rule "
            f"({own!r}) does not: the shield will execute GiveChoice there in its place (and the learner stores "
            "what ran). For research on the unshielded env (the rule-off ablation) make it with "
            "gym.make('ReminiscenceTherapy-v0', shield=False).",
            UserWarning,
            stacklevel=2,
        )

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        router, rules = self._crl_ensure(n_envs)
        obs = self._last_obs  # type: ignore[attr-defined]
        forced, allowed = rules.constraints(obs)
        epsilon = self.crl_rl_epsilon

        def learner() -> np.ndarray:
            greedy = self.learner_actions(obs, allowed)
            if epsilon > 0:
                coins, random_actions = router.draw(len(greedy))
                rows = [i for i, c in enumerate(coins) if c < epsilon]
                greedy = greedy.copy()
                greedy[rows] = router.random_allowed(random_actions, allowed, rows)
            return greedy

        progress = self.crl_progress()
        self._crl_last_progress = progress
        actions, branches = router.route(learner, self._crl_states(obs), forced, progress, masks=allowed, obs=obs)
        self._crl_last_branches = branches
        return actions, actions

    def _on_step(self) -> None:
        super()._on_step()  # type: ignore[misc]
        # DQN records its own (unused) epsilon schedule here; report the real figure instead
        logger = getattr(self, "_logger", None)
        if logger is not None:
            logger.record("rollout/exploration_rate", self.crl_exploration_rate())

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        _, rules = self._crl_ensure(len(dones))
        for i, info in enumerate(infos):
            # behind a Shield that replaced the routed action: store (and advance the rules with)
            # what the env executed, so the learner learns the true transition
            executed = info.get("executed_action")
            if executed is not None and executed != buffer_action[i]:
                buffer_action[i] = executed
        obs = self._last_obs  # type: ignore[attr-defined]
        next_obs = _reached_observations(new_obs, dones, infos)
        reset_infos = getattr(getattr(self, "env", None), "reset_infos", None)
        forced_next, allowed_next = rules.advance(obs, buffer_action, next_obs, dones, infos, new_obs, reset_infos)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]
        self._crl_transition_stored(
            obs, buffer_action, reward, dones, infos, NextStep(next_obs, forced_next, allowed_next)
        )

    def _crl_transition_stored(
        self,
        obs: Any,
        actions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
        next_step: NextStep,
    ) -> None:
        """Called after each env step's transition is stored, with what the rules say of the next step.

        A learner that updates at every step overrides it (``QLearning``'s TD update bootstraps from
        the action a rule forces next, or the best allowed one); SB3's replay-based learners need
        nothing here.

        :param obs: the observations the step started from.
        :param actions: the executed actions (what the env ran, behind a shield too).
        :param rewards: the rewards.
        :param dones: whether each env's episode ended.
        :param infos: the envs' info dicts.
        :param next_step: the reached observations and the rules' constraints there.
        """


def _fires_where_other_does_not(rule: GiveChoiceRule, other: GiveChoiceRule | None) -> bool:
    """Whether ``rule`` can fire at streaks where ``other`` (``None``: no rule) stays quiet."""

    def looser(mine: int | None, theirs: int | None) -> bool:
        return mine is not None and (theirs is None or theirs > mine)

    if other is None:
        return not rule.is_off
    return looser(rule.k_neg, other.k_neg) or looser(rule.k_conf, other.k_conf)


def _reached_observations(new_obs: Any, dones: np.ndarray, infos: list[dict[str, Any]]) -> Any:
    """The observations the step reached: ``new_obs``, with the terminal observation where an episode ended."""
    done_rows = [
        i for i, d in enumerate(np.asarray(dones).reshape(-1)) if d and infos[i].get("terminal_observation") is not None
    ]
    if not done_rows:
        return new_obs
    if isinstance(new_obs, dict):
        out = {k: np.array(v, copy=True) for k, v in new_obs.items()}
        for i in done_rows:
            for k in out:
                out[k][i] = infos[i]["terminal_observation"][k]
        return out
    reached = np.array(new_obs, copy=True)
    for i in done_rows:
        reached[i] = infos[i]["terminal_observation"]
    return reached
