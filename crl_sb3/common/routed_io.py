"""Saving and loading a routed model: what its zip carries, and the refusal of another kind of file."""

from __future__ import annotations

import io
import os
from typing import Any, TypeVar

from crl_sb3._io import read_saved_model_data, saved_zip_path
from crl_sb3.common.load_guard import LoadGuard, crl_loading
from crl_sb3.common.routing_setup import PriorSlot, RoutedSetup
from crl_sb3.envs.safety import rule_list

_Routed = TypeVar("_Routed", bound="RoutedIO")
#: per-session bookkeeping that a saved model must not carry (a loaded model starts afresh)
NOT_SAVED = (
    "_crl_rules",
    "_crl_prior_slot",
    "_crl_last_branches",
    "_crl_live_state",
    "_crl_warned_horizon",
    "_crl_warned_shield",
)
#: the name the zip keeps the prior's table under (``None``: no table prior), as every release did
SAVED_PRIOR = "crl_prior"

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


class RoutedIO(RoutedSetup):
    """``save`` and ``load`` of a routed model: its zip carries the rule, the prior's table and a guard."""

    #: the policy-module prefix of the saved kind ``load`` reads (``None``: no check)
    _crl_loads: str | None = None
    #: how a saved model of this class is loaded (what a plain SB3 loader's refusal names)
    _crl_loader_name: str | None = None

    def _excluded_save_params(self) -> list[str]:
        excluded = [*super()._excluded_save_params(), *NOT_SAVED]  # type: ignore[misc]
        if not self._crl_prior_slot.saveable:
            excluded.append("_crl_router")  # it holds the callable or model prior, which is not saved
        return excluded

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
            self.__dict__["_crl_guard"] = LoadGuard(cls.__name__, loader, self.crl_method, repr(rule))
        # the zip holds the attributes in __dict__: the prior's table goes in under its saved name
        self.__dict__[SAVED_PRIOR] = self.crl_prior
        try:
            super().save(path, exclude=exclude, include=include)  # type: ignore[misc]
        finally:
            # both live in the zip only: the model itself stays copyable and picklable
            self.__dict__.pop("_crl_guard", None)
            self.__dict__.pop(SAVED_PRIOR, None)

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
            (a callable or model prior is not saved), as
            [`set_prior`][crl_sb3.common.routing_setup.RoutedSetup.set_prior].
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
        # the saved table (bound to the spaces at first use); a callable prior was not saved
        loaded._crl_prior_slot = PriorSlot(loaded.__dict__.pop(SAVED_PRIOR, None))
        if prior is not None:
            loaded.set_prior(prior)
        return loaded
