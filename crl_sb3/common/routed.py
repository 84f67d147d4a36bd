"""CRL routing for Stable-Baselines3 off-policy algorithms with discrete actions.

[`RoutingMixin`][] goes in front of an off-policy algorithm class (``class CRLDQN(RoutingMixin,
DQN)``). It replaces ``_sample_action`` -- so the routed action is the action the env executes
*and* the one stored in the replay buffer, warm-up steps included, with the router's random
branch in place of the algorithm's own epsilon-greedy -- and keeps the safety rule's counters per
env in ``_store_transition``. ``predict`` is RL-only execution: the learner's greedy action with
the safety rule, whose counters travel in ``predict``'s ``state`` (as for recurrent policies), so
``evaluate_policy`` and ``EvalCallback`` apply the rule unchanged.

The dynamic schedule's progress is measured against a horizon: one declared with ``horizon=``
(timesteps or episodes), else ``harness.train``'s episode budget, else the budget of the
``learn()`` call that started counting timesteps -- so ``learn(500, reset_num_timesteps=False)``
four times with ``horizon=2000`` is the same run as ``learn(2000)``.
"""

from __future__ import annotations

import io
import os
import warnings
from typing import Any, Literal, TypeVar

import numpy as np
from gymnasium import spaces

from crl_sb3._io import read_saved_model_data, saved_zip_path
from crl_sb3.common.load_guard import LoadGuard, crl_loading
from crl_sb3.common.methods import get_method
from crl_sb3.common.prior import BoundPrior, Prior, PriorError, bind_prior, require_prior
from crl_sb3.common.routing import Router
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.safety import (
    EnvMaskRule,
    Rule,
    RuleSet,
    check_mask,
    check_rules_for_env,
    give_choice_rule_of,
    observation_row,
    rule_list,
    show_observation,
    with_give_choice,
)
from crl_sb3.envs.spaces import GIVE_CHOICE, free_action_count, is_rt_spaces, state_indices

_Routed = TypeVar("_Routed", bound="RoutingMixin")
HorizonUnit = Literal["timesteps", "episodes"]
HORIZON_UNITS: tuple[str, ...] = ("timesteps", "episodes")
#: per-session bookkeeping that a saved model must not carry (a loaded model starts afresh)
_NOT_SAVED = (
    "_crl_rules",
    "_crl_bound",
    "_crl_prior_source",
    "_crl_tracker",
    "_crl_last_branches",
    "_crl_live_state",
    "_crl_warned_horizon",
    "_crl_warned_shield",
)


def check_horizon(horizon: Any, unit: Any) -> tuple[int | None, HorizonUnit]:
    """Validate a declared horizon (``None``: not declared) and its unit."""
    if unit not in HORIZON_UNITS:
        raise ValueError(f"horizon_unit must be one of {HORIZON_UNITS}, got {unit!r}")
    if horizon is None:
        return None, unit
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer ({unit}) or None, got {horizon!r}")
    return int(horizon), unit


def _timestep_progress(num_timesteps: int, horizon: int) -> float:
    # the float arithmetic of SB3's ``_current_progress_remaining``, so that one ``learn()``
    # call routes bit for bit as it did when progress was read from SB3
    return min(1.0 - (1.0 - float(num_timesteps) / float(horizon)), 1.0)


#: saved-policy module prefix -> (what the file holds, how to load it)
_SAVED_KINDS: tuple[tuple[str, str, str], ...] = (
    ("crl_sb3.qlearning", "a tabular QLearning model (a Q-table)", "crl_sb3.QLearning.load"),
    ("stable_baselines3.dqn", "a DQN model", "crl_sb3.CRLDQN.load (or stable_baselines3.DQN.load)"),
    ("sb3_contrib.qrdqn", "a QR-DQN model", "crl_sb3.dqn.crl_qrdqn.CRLQRDQN.load (or sb3_contrib.QRDQN.load)"),
)


def check_saved_model(cls: type, path: str | os.PathLike[str] | io.BufferedIOBase, own: str) -> None:
    """Refuse, with a ValueError naming what the file holds and what loads it, a saved model of another kind.

    Only the kinds this package knows are refused (a Q-table, a DQN, a QR-DQN); a file whose
    policy comes from elsewhere (a custom policy class) is left to SB3's own ``load``.

    :param cls: the class whose ``load`` was called.
    :param path: what was passed to ``load``.
    :param own: the policy-module prefix of the kind ``cls`` loads (one of ``_SAVED_KINDS``).
    :raises ValueError: when the file holds another known kind of model.
    """
    if isinstance(path, (str, os.PathLike)) and saved_zip_path(path) is None:
        # SB3 would name ``<path>.zip.zip`` (it tries the suffix on a name that has one)
        target = os.fspath(path)
        also = "" if target.endswith(".zip") else f" (nor {target}.zip)"
        raise FileNotFoundError(f"no saved model at {target}{also}")
    data = read_saved_model_data(path)
    policy = data.get("policy_class") if data is not None else None
    module = policy.get("__module__") if isinstance(policy, dict) else None
    if not isinstance(module, str) or module.startswith(own):
        return  # ours, or unreadable: SB3's own load reports unreadable files
    name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else "the file"
    # QLearning is always routed; a DQN-like file may or may not be
    routed = " with CRL routing" if data is not None and "crl_method" in data and "qlearning" not in module else ""
    for prefix, holds, loader in _SAVED_KINDS:
        if module.startswith(prefix):
            raise ValueError(
                f"{name} holds {holds}{routed}, which {cls.__name__}.load cannot read: load it with {loader}"
            )
    algorithm = _other_algorithm(data, module)
    if algorithm is not None:
        raise ValueError(
            f"{name} holds {algorithm} model, which {cls.__name__}.load cannot read (it loads a Q-network or "
            f"Q-table model): load it with stable_baselines3's (or sb3_contrib's) own class"
        )


#: an SB3 algorithm's saved attributes that tell it apart (SB3 does not save the class name)
_ALGORITHM_KEYS: tuple[tuple[str, str], ...] = (
    ("clip_range", "a PPO"),
    ("use_rms_prop", "an A2C"),
    ("normalize_advantage", "an A2C"),
    ("policy_delay", "a TD3"),
    ("target_entropy", "a SAC"),
)


def _other_algorithm(data: dict[str, Any] | None, module: str) -> str | None:
    """What another SB3 algorithm's file holds ("a PPO"), where its attributes tell, else ``None``."""
    if data is None or not module.startswith(("stable_baselines3", "sb3_contrib")):
        return None
    for key, name in _ALGORITHM_KEYS:
        if key in data:
            return name
    if module.startswith("stable_baselines3.common.policies"):
        return "an actor-critic (on-policy)"
    return None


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


#: ``rule=`` default: the GiveChoice rule on the RT env, the env's own mask (if any) elsewhere
AUTO_RULE = "auto"


def resolve_rule(rule: Any, observation_space: Any, action_space: Any) -> Any:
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
    check_rules_for_env(rule, observation_space, action_space)
    return with_give_choice(rule, DEFAULT_RULE) if rt else rule


class RoutingMixin:
    """See the module docstring. Set up with ``_crl_configure``."""

    #: whether the learner makes model-generated updates (the planning methods, ``dyna``, need one that does)
    _crl_plans: bool = False

    crl_method: str
    crl_schedule: WeightSchedule
    #: the prior as a table (one action per state, -1 = none) where it is one, else ``None``
    crl_prior: np.ndarray | None
    #: the safety rule(s) as given (``"auto"`` resolved once the spaces are known)
    crl_rule: Rule | str
    crl_seed: int | None
    crl_rl_epsilon: float
    #: the free actions are ``0 .. crl_n_free - 1`` (the six robot actions on the RT env)
    crl_n_free: int | None = None
    #: SB3's step counter (the algorithm class the mixin goes in front of defines it)
    num_timesteps: int
    #: the declared horizon of the dynamic schedule (``None``: not declared) and its unit
    crl_horizon: int | None = None
    crl_horizon_unit: HorizonUnit = "timesteps"
    #: with an episode budget (``harness.train(episodes=...)``), progress counts episodes
    crl_episode_budget: int | None = None
    #: the policy-module prefix of the saved kind ``load`` reads (``None``: no check)
    _crl_loads: str | None = None
    _crl_router: Router | None = None
    _crl_rules: RuleSet | None = None
    _crl_bound: BoundPrior | None = None
    #: a prior that is not a table (a callable, a model): used, not saved
    _crl_prior_source: Any = None
    _crl_last_branches: np.ndarray | None = None
    #: the progress the router used at the last step (what the callback and the logger report)
    _crl_last_progress: float | None = None
    #: the budget of the learn() call that started counting timesteps (the default horizon)
    _crl_implicit_horizon: int | None = None
    _crl_warned_horizon: bool = False
    _crl_warned_shield: bool = False
    #: the state of the last stateless ``predict`` call, per batch size (the model's own sessions)
    _crl_live_state: dict[int, tuple[Any, ...]] | None = None

    def _crl_configure(
        self,
        method: str | None = "rl",
        prior: Prior = None,
        schedule: WeightSchedule | None = None,
        rule: Rule | str = AUTO_RULE,
        rl_epsilon: float = 0.0,
        seed: int | None = None,
        horizon: int | None = None,
        horizon_unit: HorizonUnit = "timesteps",
    ) -> None:
        """Set the CRL attributes (the arguments as in [`CRLDQN`][crl_sb3.dqn.CRLDQN])."""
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
        spaces_known = self._crl_spaces() is not None
        if spaces_known:
            check_env_spaces(*self._crl_spaces())  # type: ignore[misc]
        self.crl_rule = self._crl_resolve_rule(rule)
        self._crl_router = None
        self._crl_rules = None
        self.set_prior(prior)

    def _crl_spaces(self) -> tuple[Any, Any] | None:
        obs_space, act_space = getattr(self, "observation_space", None), getattr(self, "action_space", None)
        return None if obs_space is None or act_space is None else (obs_space, act_space)

    def _crl_resolve_rule(self, rule: Any) -> Any:
        known = self._crl_spaces()
        if known is None:  # no env yet (SB3's load sets the spaces and the saved rule afterwards)
            if not (isinstance(rule, str) and rule == AUTO_RULE):
                rule_list(rule)  # checks the type now
            return rule
        self.crl_n_free = free_action_count(*known)
        return resolve_rule(rule, *known)

    def set_prior(self, prior: Prior) -> None:
        """Give the model a (new) prior: any [`Prior`][crl_sb3.common.prior.Prior] form, checked against its spaces.

        A table prior (a table, a mapping, a ``CausalPrior``) is saved with the model; a callable or
        an SB3 model is not (pickling user code or a second model is fragile): give it again after
        ``load``, with ``Model.load(path, env, prior=...)`` or this method.

        :param prior: the prior (``None``: no prior, which only methods with w_DAG = 0 accept).
        :raises ValueError: for a prior the method needs and did not get, or one that does not fit the env.
        """
        require_prior(self.crl_schedule, prior)
        known = self._crl_spaces()
        if known is None:
            from crl_sb3.common.prior import prior_actions

            self.crl_prior = None if prior is None or callable(prior) else prior_actions(prior)
            self._crl_prior_source = prior if callable(prior) else None
            self._crl_bound = None
        else:
            bound = bind_prior(prior, *known)
            self._crl_bound = bound
            self.crl_prior = bound.table if bound is not None else None
            self._crl_prior_source = prior if bound is not None and bound.table is None else None
            # builds the router now so that a schedule without its prior fails at construction
            Router(self.crl_schedule, bound, self.crl_seed, n_free=self.crl_n_free or 1)
        self._crl_router = None

    def _crl_prior(self) -> BoundPrior | None:
        """The bound prior (a loaded model binds its saved table at first use)."""
        if self._crl_bound is None:
            known = self._crl_spaces()
            source = self._crl_prior_source if self._crl_prior_source is not None else self.crl_prior
            if source is not None and known is not None:
                self._crl_bound = bind_prior(source, *known)
        if self._crl_bound is None and self.crl_schedule.needs_prior:
            raise PriorError(
                f"this {type(self).__name__} routes through a prior (method {self.crl_method!r}) but has none: a prior "
                "given as a callable or an SB3 model is not saved with the model; give it again with "
                f"{type(self).__name__}.load(path, env, prior=...) or model.set_prior(...)"
            )
        return self._crl_bound

    def _crl_rule_now(self) -> Any:
        """The rule, ``"auto"`` resolved (a model built without an env resolves it at first use)."""
        if isinstance(self.crl_rule, str):
            self.crl_rule = self._crl_resolve_rule(self.crl_rule)
        elif self.crl_n_free is None and self._crl_spaces() is not None:
            self.crl_n_free = free_action_count(*self._crl_spaces())  # type: ignore[misc]
        return self.crl_rule

    @property
    def crl_give_choice_rule(self) -> GiveChoiceRule | None:
        """The model's [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], if it has one (the RT env's paper rule)."""
        return give_choice_rule_of(self._crl_rule_now())

    # -- saving and loading ----------------------------------------------------------------
    def _excluded_save_params(self) -> list[str]:
        excluded = [*super()._excluded_save_params(), *_NOT_SAVED]  # type: ignore[misc]
        if self._crl_prior_source is not None:
            excluded.append("_crl_router")  # it holds the callable or model prior, which is not saved
        return excluded

    #: how a saved model of this class is loaded (what a plain SB3 loader's refusal names)
    _crl_loader_name: str | None = None

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's ``save``; the zip also carries a [`LoadGuard`][crl_sb3.common.load_guard.LoadGuard], so that a
        plain SB3 ``load`` (``DQN.load``), which would drop the safety rule, refuses it and names the loader."""
        cls = type(self)
        rule = self._crl_rule_now() if self._crl_spaces() is not None else self.crl_rule
        if isinstance(rule, str) or rule_list(rule):  # no rule, nothing a plain loader could lose
            if cls._crl_loader_name is not None:
                loader = cls._crl_loader_name
            else:  # a class wrap() built: its base class's loader, inside crl_loading, then wrap
                base = next(c for c in cls.__mro__[1:] if not c.__module__.startswith("crl_sb3"))
                loader = (
                    f"`with crl_sb3.common.load_guard.crl_loading(): model = {base.__name__}.load(path, env)`, "
                    "then crl_sb3.wrap(model, ...)"
                )
            self._crl_guard = LoadGuard(cls.__name__, loader, self.crl_method, repr(rule))
        try:
            super().save(path, exclude=exclude, include=include)  # type: ignore[misc]
        finally:
            # the guard lives in the zip only: the model itself stays copyable and picklable
            self.__dict__.pop("_crl_guard", None)

    @classmethod
    def load(
        cls: type[_Routed],
        path: str | os.PathLike[str] | io.BufferedIOBase,
        env: Any = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> _Routed:
        """SB3's ``load``, refusing with a clear ``ValueError`` a file that holds another kind of model.

        (SB3 would fail later with an ``AttributeError`` or a parameter-name mismatch.) The
        arguments are SB3's ``BaseAlgorithm.load``'s.

        :param path: the saved zip (a path, with or without ``.zip``, or a file object).
        :param env: the env to run the loaded model on.
        :param device: the torch device.
        :param custom_objects: objects to use instead of the saved ones.
        :param print_system_info: print the saving and the current system's versions.
        :param force_reset: reset the env before training.
        :param kwargs: attributes to set on the loaded model; ``prior=`` gives the model its prior again
            (a callable or model prior is not saved), as [`set_prior`][].
        :raises ValueError: when the file holds another kind of model (the message names it and its loader).
        """
        if cls._crl_loads is not None:
            check_saved_model(cls, path, cls._crl_loads)
        prior = kwargs.pop("prior", None)
        with crl_loading():  # the file's LoadGuard lets a CRL loader through
            loaded: _Routed = super().load(  # type: ignore[misc]
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        loaded.__dict__.pop("_crl_guard", None)  # read; the loaded model stays copyable and picklable
        if prior is not None:
            loaded.set_prior(prior)
        return loaded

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

    def crl_progress(self) -> float:
        """Training progress in [0, 1] (what the dynamic schedule reads).

        Measured against, in this order: the declared ``horizon`` (timesteps or episodes done);
        the episode budget of ``harness.train(episodes=...)``; the budget of the ``learn()`` call
        that started counting timesteps (``reset_num_timesteps=True``, or the first one).
        """
        if self.crl_horizon is not None:
            if self.crl_horizon_unit == "episodes":
                return min(getattr(self, "_episode_num", 0) / self.crl_horizon, 1.0)
            return _timestep_progress(getattr(self, "num_timesteps", 0), self.crl_horizon)
        if self.crl_episode_budget:
            return min(getattr(self, "_episode_num", 0) / self.crl_episode_budget, 1.0)
        if self._crl_implicit_horizon:
            return _timestep_progress(getattr(self, "num_timesteps", 0), self._crl_implicit_horizon)
        # never trained (or saved before horizons existed): SB3's own progress
        return float(1.0 - getattr(self, "_current_progress_remaining", 1.0))

    def crl_weights(self) -> tuple[float, float]:
        """(w_RL, w_DAG) now."""
        return self.crl_schedule.weights(self.crl_progress())

    def crl_exploration_rate(self, progress: float | None = None) -> float:
        """The probability that an unforced step takes a uniformly random action.

        The router's random branch (``1 - w_RL - w_DAG``) plus ``rl_epsilon`` inside the RL
        branch; what ``rollout/exploration_rate`` reports (DQN's own epsilon is not used).

        :param progress: training progress (default: the one the router used at the last step).
        """
        if progress is None:
            progress = self._crl_last_progress if self._crl_last_progress is not None else self.crl_progress()
        w_rl, w_dag = self.crl_schedule.weights(progress)
        return max(0.0, 1.0 - w_rl - w_dag) + w_rl * self.crl_rl_epsilon

    # -- training-time routing (SB3 hooks) -------------------------------------------------
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> Any:
        env_reset = reset_num_timesteps or getattr(self, "_last_obs", None) is None
        from_zero = reset_num_timesteps or getattr(self, "num_timesteps", 0) == 0
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)  # type: ignore[misc]
        if env_reset:  # SB3 reset the env: new sessions, so fresh streak counters
            self._crl_tracker = None
            self._crl_live_state = None
        if from_zero or self._crl_implicit_horizon is None:
            # SB3 counts timesteps from here: this call's budget is the default horizon
            self._crl_implicit_horizon = int(self._total_timesteps)  # type: ignore[attr-defined]
        else:
            self._crl_warn_implicit_horizon()
        return out

    def _crl_warn_implicit_horizon(self) -> None:
        """Warn (once) when a continued ``learn()`` starts past the default horizon of a dynamic schedule."""
        if (
            self.crl_horizon is not None
            or self.crl_episode_budget
            or self.crl_schedule.is_static
            or self._crl_warned_horizon
            or self._crl_implicit_horizon is None
            or self.num_timesteps < self._crl_implicit_horizon
        ):
            return
        self._crl_warned_horizon = True
        warnings.warn(
            f"the {self.crl_method} weight schedule ended at the budget of the first learn() call "
            f"({self._crl_implicit_horizon:,} timesteps): this learn(reset_num_timesteps=False) continues at the "
            f"end weights. To spread the schedule over several learn() calls, declare the whole horizon, e.g. "
            f"{type(self).__name__}(..., horizon=<total timesteps>) or crl_sb3.wrap(model, ..., horizon=...).",
            UserWarning,
            stacklevel=4,
        )

    def _crl_ensure(self, n_envs: int) -> tuple[Router, RuleSet]:
        router, rules = self._crl_router, self._crl_rules
        if router is not None and rules is not None and rules.n_envs == n_envs and router.bound is self._crl_bound:
            return router, rules  # every step but the first: nothing to build or check
        rule = self._crl_rule_now()
        bound = self._crl_prior()
        if self._crl_router is None:
            self._crl_router = Router(self.crl_schedule, bound, self.crl_seed, n_free=self._crl_free())
        elif self._crl_router.bound is None and bound is not None:
            self._crl_router.bound = bound  # a router saved before priors were bound (an older zip)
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

    def _crl_n_actions(self) -> int:
        return int(self.action_space.n)  # type: ignore[attr-defined]

    def _crl_free(self) -> int:
        self._crl_rule_now()
        return self.crl_n_free if self.crl_n_free is not None else self._crl_n_actions()

    def _crl_states(self, obs: Any) -> np.ndarray | None:
        """State indices of a batch (table priors and the RT rule need them), or ``None``."""
        bound = self._crl_bound
        if bound is not None and bound.table is not None:
            return bound.states(obs)
        return None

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
        next_obs = _reached_observations(new_obs, dones, infos)
        reset_infos = getattr(getattr(self, "env", None), "reset_infos", None)
        forced_next, allowed_next = rules.advance(
            self._last_obs,  # type: ignore[attr-defined]
            buffer_action,
            next_obs,
            dones,
            infos,
            new_obs,
            reset_infos,
        )
        self._crl_forced_next = forced_next
        self._crl_fires_next = forced_next >= 0
        self._crl_allowed_next = allowed_next
        self._crl_next_obs = next_obs
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]

    # -- RL-only execution -------------------------------------------------------------------
    def predict(
        self,
        observation: Any,
        state: tuple[Any, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[Any, ...] | None]:
        """The learner's greedy action with the safety rules (RL-only execution).

        Safe in any loop. The rules' state (the GiveChoice streaks, a user rule's session)
        travels in ``state``, as for recurrent policies: pass back what the previous call
        returned and ``episode_start`` (as ``evaluate_policy`` does). A call **without** ``state``
        continues the model's own sessions instead: the model keeps the state of its last
        stateless call per batch size and advances it with the action it returned, so the SB3
        loop ``action, _ = model.predict(obs)`` applies the rule with nothing to carry.
        ``episode_start`` (per env) starts a session afresh; on the RT env a new session's first
        state also zeroes the streaks by itself. (A look at the greedy table that must not count
        as a step: ``predict(obs, episode_start=np.ones(n, bool))``.) ``action_masks``
        (sb3-contrib's convention, one row per observation) is the env's mask for this step,
        combined with the model's rules; a mask that leaves one action forces it. A stateless
        call with ``action_masks`` takes the mask as this step's truth and leaves the model's own
        sessions alone. The sessions assume the env executed what ``predict`` returned; a loop
        that executes something else (its own exploration) should pass ``state`` or the mask.
        ``deterministic`` is accepted for API compatibility: execution is greedy.

        :param observation: one observation or a batch (one per env).
        :param state: what the previous call returned (``None``: the model's own sessions).
        :param episode_start: per env, whether this observation starts a new session.
        :param deterministic: ignored (execution is greedy).
        :param action_masks: the allowed actions now, shape ``(n_actions,)`` or ``(n, n_actions)``.
        :return: the actions (an array: shape ``()`` for one observation, ``(n,)`` for a batch, as
            SB3's) and the new state.
        :raises ValueError: for a mask of the wrong shape or dtype, conflicting rules, or no allowed action.
        """
        rule = self._crl_rule_now()
        batch, single = self._crl_batch(observation)
        n = _batch_len(batch)
        # the model's own sessions serve a call that gives neither state nor the env's mask (a mask
        # is this step's truth, whatever was executed before)
        stateless = state is None and action_masks is None
        if stateless:
            live = self._crl_live_state
            if live is None:
                live = self._crl_live_state = {}
            state = live.get(n)
        n_actions = self._crl_n_actions()
        rules = RuleSet(rule, n, n_actions, self._crl_free(), give_choice=GIVE_CHOICE)
        gc = rules.tracker
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(n)
        sessions: _PredictSessions | None = None
        if state is not None and gc is not None:
            # advance the counters with the previous action and the state it led to; a new
            # episode (or no previous action) starts them at zero
            gc.neg, gc.conf, last = (np.array(x, dtype=np.int64).reshape(n) for x in state[:3])
            gc.update(np.maximum(last, 0), state_indices(batch), starts | (last < 0))
        if rules.templates:
            previous = state[3] if state is not None and len(state) > 3 else None
            sessions = previous if isinstance(previous, _PredictSessions) else _PredictSessions(rules)
            last_actions = np.array(state[2], dtype=np.int64).reshape(n) if state is not None else np.full(n, -1)
            sessions.observe(batch, last_actions, starts)
            rules = sessions.rules
            if gc is not None:
                rules.tracker = gc
        forced, allowed = rules.constraints(batch)
        if action_masks is not None:
            forced, allowed = _with_env_masks(forced, allowed, action_masks, n, n_actions, rules.free_mask, batch)
        greedy = self.learner_actions(batch, allowed)
        actions = np.where(forced >= 0, forced, greedy).astype(np.int64)
        zeros = np.zeros(n, dtype=np.int64)
        neg = gc.neg.copy() if gc is not None else zeros
        conf = gc.conf.copy() if gc is not None else zeros
        new_state: tuple[Any, ...] = (neg, conf, actions.copy())
        if sessions is not None:
            new_state = (*new_state, sessions)
        if stateless:
            self._crl_live_state[n] = new_state  # type: ignore[index]
        return (actions.reshape(()) if single else actions), new_state

    def _crl_batch(self, observation: Any) -> tuple[Any, bool]:
        """``observation`` as a batch, and whether it was a single observation."""
        space = self.observation_space  # type: ignore[attr-defined]
        if isinstance(observation, dict):
            first = next(iter(space.spaces.values())) if isinstance(space, spaces.Dict) else None
            key = next(iter(observation))
            one = first is not None and np.asarray(observation[key]).shape == first.shape
            return ({k: np.asarray(v)[None] for k, v in observation.items()} if one else observation), one
        obs = np.asarray(observation)
        shape = getattr(space, "shape", None) or ()
        single = obs.shape == tuple(shape)
        return (obs[None] if single else obs), single


class _PredictSessions:
    """The per-env rule sessions ``predict`` carries in its ``state`` (rules that are not GiveChoiceRule)."""

    def __init__(self, rules: RuleSet) -> None:
        self.rules = rules
        self.previous: Any = None

    def observe(self, batch: Any, last_actions: np.ndarray, starts: np.ndarray) -> None:
        """Advance each env's rules to ``batch``: reset at a session start, else update with the last step."""
        for i, session in enumerate(self.rules.sessions):
            obs = observation_row(batch, i)
            if self.previous is None or starts[i] or last_actions[i] < 0:
                for r in session:
                    r.reset(obs, {})
            else:
                prev = observation_row(self.previous, i)
                for r in session:
                    r.update(prev, int(last_actions[i]), obs, {})
        self.previous = batch
        self.rules._obs = batch

    def __repr__(self) -> str:
        return f"<rule sessions of {self.rules.n_envs} env(s)>"


def _fires_where_other_does_not(rule: GiveChoiceRule, other: GiveChoiceRule | None) -> bool:
    """Whether ``rule`` can fire at streaks where ``other`` (``None``: no rule) stays quiet."""

    def looser(mine: int | None, theirs: int | None) -> bool:
        return mine is not None and (theirs is None or theirs > mine)

    if other is None:
        return not rule.is_off
    return looser(rule.k_neg, other.k_neg) or looser(rule.k_conf, other.k_conf)


def _batch_len(batch: Any) -> int:
    if isinstance(batch, dict):
        return len(next(iter(batch.values())))
    return len(batch)


def _with_env_masks(
    forced: np.ndarray,
    allowed: np.ndarray | None,
    action_masks: Any,
    n: int,
    n_actions: int,
    free_mask: np.ndarray,
    batch: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """The rules' constraints with the env's mask of this step (``predict(action_masks=...)``) on top."""
    masks = np.asarray(action_masks)
    if masks.ndim == 1:
        masks = masks[None]
    if masks.shape[0] != n:
        raise ValueError(
            f"action_masks has {masks.shape[0]} rows for {n} observation(s); give one mask per observation"
        )
    forced = forced.copy()
    out = np.zeros((n, n_actions), dtype=bool)
    for i in range(n):
        m = check_mask(masks[i], n_actions, "action_masks")
        obs = show_observation(observation_row(batch, i))
        if forced[i] >= 0:
            if not m[forced[i]]:
                raise ValueError(
                    f"safety rules conflict at observation {obs}: the model's rule forces action {int(forced[i])}, "
                    f"which action_masks excludes (allowed: {np.flatnonzero(m).tolist()})"
                )
            out[i, forced[i]] = True
            continue
        if int(m.sum()) == 1:  # one allowed action: forced (sb3-contrib's semantics)
            forced[i] = int(np.flatnonzero(m)[0])
            out[i, forced[i]] = True
            continue
        base = free_mask if allowed is None else allowed[i]
        out[i] = base & m
        if not out[i].any():
            raise ValueError(
                f"no action is allowed at observation {obs}: action_masks {m.astype(int).tolist()} and the rules "
                f"leave nothing among the allowed actions {np.flatnonzero(base).tolist()}"
            )
    return forced, out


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
