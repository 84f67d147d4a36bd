"""A routed model's set-up: its CRL attributes, checked and resolved -- spaces, rule, horizon, prior.

[`RoutedSetup`][] is the base every part of [`RoutingMixin`][crl_sb3.common.routed.RoutingMixin]
builds on (training hooks, ``predict``, save / load). [`PriorSlot`][] is the one place a model
keeps its prior: as given, as bound to the env's spaces, and whether the model's zip carries it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
from gymnasium import spaces

from crl_sb3._checks import is_int
from crl_sb3.common.methods import get_method, require_prior
from crl_sb3.common.routing import Router
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.safety import (
    EnvMaskRule,
    Rule,
    RuleSet,
    check_rules_for_env,
    give_choice_rule_of,
    rule_list,
    with_give_choice,
)
from crl_sb3.envs.spaces import free_action_count, is_rt_spaces
from crl_sb3.priors.binding import BoundPrior, bind_prior, prior_actions
from crl_sb3.priors.types import Prior, PriorError

HorizonUnit = Literal["timesteps", "episodes"]
HORIZON_UNITS: tuple[str, ...] = ("timesteps", "episodes")
#: ``rule=`` default: the GiveChoice rule on the RT env, the env's own mask (if any) elsewhere
AUTO_RULE = "auto"
#: the CRL arguments of a routed learner's constructor, as [`RoutedSetup`][]'s ``_crl_configure`` takes them
CRL_ARGUMENTS: tuple[str, ...] = ("method", "prior", "schedule", "rule", "rl_epsilon", "horizon", "horizon_unit")


def check_horizon(horizon: Any, unit: Any) -> tuple[int | None, HorizonUnit]:
    """Validate a declared horizon (``None``: not declared) and its unit."""
    if unit not in HORIZON_UNITS:
        raise ValueError(f"horizon_unit must be one of {HORIZON_UNITS}, got {unit!r}")
    if horizon is None:
        return None, unit
    if not is_int(horizon) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer ({unit}) or None, got {horizon!r}")
    return int(horizon), unit


class UnsupportedSpaceError(ValueError, AssertionError):
    """An env CRL routing cannot act in: a ``ValueError`` with a clear message, and an
    ``AssertionError`` as SB3's own space checks raise (SB3's contract: code that catches SB3's
    error keeps working)."""


def check_env_spaces(observation_space: spaces.Space[Any], action_space: spaces.Space[Any]) -> None:
    """Refuse envs CRL routing cannot act in: it chooses among ``Discrete`` actions.

    Any observation space the algorithm accepts is fine (``Box``, ``Dict``, ...): priors and
    rules that need a ``Discrete`` observation say so when they are given.
    """
    if not isinstance(action_space, spaces.Discrete):
        raise UnsupportedSpaceError(
            f"CRL routing chooses among discrete actions (a Discrete action space); got action space {action_space}: "
            "a continuous action cannot be routed between the learner, a prior and a random branch"
        )


def resolve_rule(rule: Rule | str, observation_space: spaces.Space[Any], action_space: spaces.Space[Any]) -> Rule:
    """``rule=`` for an env's spaces: ``"auto"`` resolved, every rule checked.

    On ``ReminiscenceTherapy-v0``'s spaces a user's rules add to the paper's GiveChoice rule
    ([`with_give_choice`][crl_sb3.envs.safety.with_give_choice]): ``rule=MyRule()`` is
    ``[GiveChoiceRule(), MyRule()]`` unless the list holds a ``GiveChoiceRule`` (``GiveChoiceRule.off()``
    removes it) or an ``EnvMaskRule``; ``None`` is no rule.

    :raises TypeError: for anything but a rule, a list of rules, ``None`` or ``"auto"``.
    :raises ValueError: for a ``GiveChoiceRule`` on an env that is not ``ReminiscenceTherapy-v0``'s spaces.
    """
    rt = is_rt_spaces(observation_space, action_space)
    if isinstance(rule, str) and rule == AUTO_RULE:
        return DEFAULT_RULE if rt else EnvMaskRule()
    check_rules_for_env(rule, observation_space, action_space)  # refuses any other string
    checked = cast(Rule, rule)
    return with_give_choice(checked, DEFAULT_RULE) if rt else checked


#: Spaces as a routed model reads them: ``(observation_space, action_space)``.
Spaces = tuple[spaces.Space[Any], spaces.Discrete]


@dataclass(frozen=True)
class PriorSlot:
    """A model's prior, held once.

    :param source: the prior as given (for a table before the spaces are known: the RT env's 18
        validated action indices), or ``None``.
    :param bound: the prior bound to the model's spaces (``None``: no prior, or not bound yet).
    :param saveable: whether the model's zip carries it: tables are saved, a callable or an SB3
        model is not (pickling user code or a second model is fragile) and is given again after ``load``.
    """

    source: Prior = None
    bound: BoundPrior | None = None
    saveable: bool = True

    @classmethod
    def of(cls, prior: Prior, known: Spaces | None) -> PriorSlot:
        """The slot of ``prior`` on a model with spaces ``known`` (``None``: no env yet), validated.

        :raises ValueError: for a prior that does not fit the spaces (an RT table without them).
        """
        if known is None:
            if prior is None or callable(prior):
                return cls(prior, None, saveable=prior is None)
            return cls(prior_actions(prior))
        bound = bind_prior(prior, *known)
        return cls(prior, bound, saveable=bound is None or bound.saveable)

    @property
    def table(self) -> np.ndarray | None:
        """The prior as a table (one action per state, -1 = none) where it is one, else ``None``."""
        if self.bound is not None:
            return self.bound.table
        return self.source if self.saveable else None  # type: ignore[return-value]

    def bind(self, known: Spaces) -> PriorSlot:
        """This slot with its prior bound to ``known`` spaces (itself when bound or empty)."""
        if self.bound is not None or self.source is None:
            return self
        return PriorSlot(self.source, bind_prior(self.source, *known), self.saveable)


class RoutedSetup:
    """The CRL attributes of a routed model and the set-up that checks them; see
    [`RoutingMixin`][crl_sb3.common.routed.RoutingMixin]. Set up with ``_crl_configure``."""

    #: whether the learner makes model-generated updates (the planning methods, ``dyna``, need one that does)
    _crl_plans: bool = False

    crl_method: str
    crl_schedule: WeightSchedule
    #: the safety rule(s) as given (``"auto"`` resolved once the spaces are known)
    crl_rule: Rule | str
    crl_seed: int | None
    crl_rl_epsilon: float
    #: the free actions are ``0 .. crl_n_free - 1`` (the six robot actions on the RT env)
    crl_n_free: int | None = None
    #: the declared horizon of the dynamic schedule (``None``: not declared) and its unit
    crl_horizon: int | None = None
    crl_horizon_unit: HorizonUnit = "timesteps"
    #: with an episode budget (``harness.train(episodes=...)``), progress counts episodes
    crl_episode_budget: int | None = None
    #: the model's prior (see [`PriorSlot`][]); not saved as such: its table is, as ``crl_prior``
    _crl_prior_slot: PriorSlot = PriorSlot()
    _crl_router: Router | None = None
    _crl_rules: RuleSet | None = None
    #: the state of the last stateless ``predict`` call, per batch size (the model's own sessions)
    _crl_live_state: dict[int, Any] | None = None

    def _crl_configure(
        self,
        method: str | None,
        prior: Prior,
        schedule: WeightSchedule | None,
        rule: Rule | str,
        rl_epsilon: float,
        seed: int | None,
        horizon: int | None,
        horizon_unit: HorizonUnit,
    ) -> None:
        """Set the CRL attributes (the arguments as in [`CRLDQN`][crl_sb3.dqn.CRLDQN], whose defaults are the
        public constructors' own)."""
        if schedule is None:
            preset = get_method(method or "rl")
            schedule = preset.schedule
            if preset.planning_steps and not self._crl_plans:
                raise ValueError(
                    f"method {preset.name!r} plans with a world model, which {type(self).__name__} does not: use "
                    "crl_sb3.dyna.DynaQ (harness.make_model('dyna')) or the batch engine's RunSpec(method='dyna')"
                )
        self.crl_method = method or "custom"
        self.crl_schedule = schedule
        if not 0.0 <= float(rl_epsilon) <= 1.0:
            raise ValueError(f"rl_epsilon must be in [0, 1], got {rl_epsilon!r}")
        self.crl_rl_epsilon = float(rl_epsilon)
        self.crl_seed = seed
        self.crl_horizon, self.crl_horizon_unit = check_horizon(horizon, horizon_unit)
        known = self._crl_spaces()
        if known is not None:
            check_env_spaces(*known)
        self.crl_rule = self._crl_resolve_rule(rule)
        self._crl_router = None
        self._crl_rules = None
        self.set_prior(prior)

    def _crl_spaces(self) -> Spaces | None:
        obs_space, act_space = getattr(self, "observation_space", None), getattr(self, "action_space", None)
        return None if obs_space is None or act_space is None else (obs_space, act_space)

    def _crl_resolve_rule(self, rule: Rule | str) -> Rule | str:
        known = self._crl_spaces()
        if known is None:  # no env yet (SB3's load sets the spaces and the saved rule afterwards)
            if not (isinstance(rule, str) and rule == AUTO_RULE):
                rule_list(rule)  # checks the type now
            return rule
        self.crl_n_free = free_action_count(*known)
        return resolve_rule(rule, *known)

    # -- the prior ------------------------------------------------------------------------
    def set_prior(self, prior: Prior) -> None:
        """Give the model a (new) prior: any [`Prior`][crl_sb3.priors.types.Prior] form, checked against its spaces.

        A table prior (a table, a mapping, a ``CausalPrior``) is saved with the model; a callable or
        an SB3 model is not (pickling user code or a second model is fragile): give it again after
        ``load``, with ``Model.load(path, env, prior=...)`` or this method.

        :param prior: the prior (``None``: no prior, which only methods with w_DAG = 0 accept).
        :raises ValueError: for a prior the method needs and did not get, or one that does not fit the env.
        """
        require_prior(self.crl_schedule, prior)
        self._crl_prior_slot = PriorSlot.of(prior, self._crl_spaces())
        self._crl_router = None

    @property
    def crl_prior(self) -> np.ndarray | None:
        """The prior as a table (one action per state, -1 = none) where it is one, else ``None``."""
        return self._crl_prior_slot.table

    def _crl_prior(self) -> BoundPrior | None:
        """The bound prior (a loaded model binds its saved table at first use)."""
        slot = self._crl_prior_slot
        known = self._crl_spaces()
        if slot.bound is None and known is not None:
            slot = self._crl_prior_slot = slot.bind(known)
        if slot.bound is None and self.crl_schedule.needs_prior:
            raise PriorError(
                f"this {type(self).__name__} routes through a prior (method {self.crl_method!r}) but has none: a prior "
                "given as a callable or an SB3 model is not saved with the model; give it again with "
                f"{type(self).__name__}.load(path, env, prior=...) or model.set_prior(...)"
            )
        return slot.bound

    def _crl_states(self, obs: Any) -> np.ndarray | None:
        """State indices of a batch (table priors and the RT rule need them), or ``None``."""
        bound = self._crl_prior_slot.bound
        if bound is not None and bound.table is not None:
            return bound.states(obs)
        return None

    # -- the rule and the actions ---------------------------------------------------------
    def _crl_rule_now(self) -> Rule:
        """The rule, ``"auto"`` resolved (a model built without an env resolves it at first use)."""
        if isinstance(self.crl_rule, str):
            self.crl_rule = self._crl_resolve_rule(self.crl_rule)
        elif self.crl_n_free is None and self._crl_spaces() is not None:
            self.crl_n_free = free_action_count(*self._crl_spaces())  # type: ignore[misc]
        return self.crl_rule  # type: ignore[return-value]

    @property
    def crl_give_choice_rule(self) -> GiveChoiceRule | None:
        """The model's [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], if it has one (the RT env's paper rule)."""
        return give_choice_rule_of(self._crl_rule_now())

    def _crl_n_actions(self) -> int:
        return int(self.action_space.n)  # type: ignore[attr-defined]

    def _crl_free(self) -> int:
        self._crl_rule_now()
        return self.crl_n_free if self.crl_n_free is not None else self._crl_n_actions()

    # -- the learner ---------------------------------------------------------------------
    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q-values ``(n, n_actions)`` of a batch of observations (implemented per algorithm)."""
        raise NotImplementedError

    def learner_actions(self, observation: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
        """The learner's greedy action: its best free action (0-5 on the RT env: GiveChoice is the
        rule's), or its best allowed one under ``masks`` ``(n, n_actions)``."""
        q = np.asarray(self.q_values(observation))
        if masks is None:
            self._crl_rule_now()
            n_free = self.crl_n_free or q.shape[1]
            return q[:, :n_free].argmax(axis=1).astype(np.int64)
        return np.where(np.asarray(masks, dtype=bool), q, -np.inf).argmax(axis=1).astype(np.int64)


__all__ = [
    "AUTO_RULE",
    "CRL_ARGUMENTS",
    "HORIZON_UNITS",
    "HorizonUnit",
    "PriorSlot",
    "RoutedSetup",
    "Spaces",
    "UnsupportedSpaceError",
    "check_env_spaces",
    "check_horizon",
    "resolve_rule",
]
