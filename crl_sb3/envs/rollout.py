"""One rollout loop: an env stepped by a policy, with the GiveChoice rule on top.

Every Python loop of the package that runs sessions under the rule is this one:
[`simulate`][crl_sb3.envs.reference.simulate] (reference policies),
[`collect_transitions`][crl_sb3.causal.dataset.collect_transitions] (the causal dataset) and
[`evaluate`][crl_sb3.common.evaluation.evaluate] (a trained CRL model). The rule is applied
the agent's way: its streaks are counted from the observations the agent sees
([`next_streaks`][crl_sb3.envs.rule.next_streaks]), so any env with the reminiscence
observations works (a plain or wrapped env, a VecEnv of one env seen as one), and where the rule
fires the action executed is GiveChoice whatever the policy chose.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any, NamedTuple

from crl_sb3._checks import is_int
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, next_streaks
from crl_sb3.envs.spaces import GIVE_CHOICE, observation_state

#: ``policy(observation, info, forced) -> action``: ``info`` is the env's info dict (of the
#: reset or the last step) and ``forced`` whether the rule fires now. The policy is asked at every
#: step, forced ones included (a policy that draws random numbers at every step keeps drawing
#: them); where ``forced``, the rollout executes GiveChoice whatever it returns.
RolloutPolicy = Callable[[Any, Mapping[str, Any], bool], Any]


class Transition(NamedTuple):
    """One executed step of a [`rollout`][]."""

    episode: int
    """The episode's index (0-based)."""
    step: int
    """The step's index within the episode (0-based)."""
    obs: Any
    """The observation the action was chosen on."""
    action: Any
    """The action executed (GiveChoice where ``forced``)."""
    reward: float
    """The step's reward."""
    next_obs: Any
    """The observation after the step."""
    terminated: bool
    """The episode ended in a terminal state."""
    truncated: bool
    """The episode was cut (time limit)."""
    info: dict[str, Any]
    """The env's info dict of the step."""
    forced: bool
    """The rule fired, so the action executed is GiveChoice."""

    @property
    def done(self) -> bool:
        """The episode ended (terminated or truncated)."""
        return bool(self.terminated or self.truncated)


def rollout(
    env: Any,
    policy: RolloutPolicy,
    rule: GiveChoiceRule | None = DEFAULT_RULE,
    *,
    seed: int | None,
    episodes: int | None = None,
    steps: int | None = None,
) -> Iterator[Transition]:
    """Run ``policy`` on ``env`` with the rule on top, one [`Transition`][] per step.

    Each episode starts with ``env.reset()``, the first one with ``reset(seed=seed)``; the streak
    counters start at 0 with each episode. Give exactly one budget: ``episodes`` whole episodes,
    or ``steps`` steps (the last episode may be cut; no reset follows the last step).

    :param env: anything with Gymnasium's ``reset`` / ``step`` and the reminiscence observations
        (``Discrete(18)`` or factored ``[RP, E+1, C]``).
    :param policy: see [`RolloutPolicy`][].
    :param rule: the GiveChoice rule, or ``None`` (never forced).
    :param seed: the seed of the first reset.
    :param episodes: the number of episodes (>= 1).
    :param steps: the number of steps (>= 1).
    """
    if (episodes is None) == (steps is None):
        raise ValueError("give exactly one of episodes= or steps=")
    budget = episodes if episodes is not None else steps
    if not is_int(budget) or budget < 1:
        raise ValueError(
            f"{'episodes' if episodes is not None else 'steps'} must be a positive integer, got {budget!r}"
        )
    return _rollout(
        env, policy, rule, seed, None if episodes is None else int(episodes), None if steps is None else int(steps)
    )


def _rollout(
    env: Any,
    policy: RolloutPolicy,
    rule: GiveChoiceRule | None,
    seed: int | None,
    episodes: int | None,
    steps: int | None,
) -> Iterator[Transition]:
    """The loop of [`rollout`][] (a generator, so that ``rollout`` checks its arguments at the call)."""
    taken = 0
    episode = 0
    while (episodes is None or episode < episodes) and (steps is None or taken < steps):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        neg = conf = t = 0
        done = False
        while not done and (steps is None or taken < steps):
            forced = rule is not None and rule.fires(neg, conf)
            chosen = policy(obs, info, forced)
            action = GIVE_CHOICE if forced else chosen
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = bool(terminated or truncated)
            neg, conf = next_streaks(neg, conf, action, observation_state(next_obs))
            yield Transition(episode, t, obs, action, reward, next_obs, terminated, truncated, info, forced)
            obs, t, taken = next_obs, t + 1, taken + 1
        episode += 1
