"""A saved CRL model refuses to load into a plain SB3 class, which would drop its safety rule.

SB3's ``load`` builds the class it is called on: ``stable_baselines3.DQN.load(<a CRLDQN zip>)``
would give a plain ``DQN`` that predicts without the GiveChoice override, silently. Every CRL
model's zip therefore carries a [`LoadGuard`][]: an object whose unpickling raises
[`SafetyRuleLostError`][] unless a CRL loader (``CRLDQN.load``, ``QLearning.load``, ...) is reading
the file. SB3 deserializes saved objects with ``cloudpickle`` and lets this error through, so
the refusal names the right loader before any model is built. Only the weights go into a plain
model, explicitly: ``DQN("MlpPolicy", env).set_parameters(path)`` (it does not read the guard;
the shielded ``gym.make("ReminiscenceTherapy-v0")`` still applies the rule around it).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from typing import Any

_CRL_LOADING: ContextVar[bool] = ContextVar("crl_sb3_loading", default=False)


class SafetyRuleLostError(ValueError):
    """Loading a CRL model with a loader that would drop its safety rule."""


class LoadGuard:
    """What a CRL model's zip says about itself, and the refusal a plain loader meets.

    :param model_class: the class that saved the model (``"CRLDQN"``).
    :param loader: how to load it (``"crl_sb3.CRLDQN.load"``).
    :param method: its CRL method.
    :param rule: its safety rule(s), as text.
    """

    def __init__(self, model_class: str, loader: str, method: str, rule: str) -> None:
        self.model_class = model_class
        self.loader = loader
        self.method = method
        self.rule = rule

    def __reduce__(self) -> tuple[Any, tuple[str, str, str, str]]:
        return _restore, (self.model_class, self.loader, self.method, self.rule)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LoadGuard) and vars(self) == vars(other)

    def __hash__(self) -> int:
        return hash(tuple(vars(self).values()))

    def __repr__(self) -> str:
        return f"LoadGuard({self.model_class}, method={self.method!r}, rule={self.rule})"


def _restore(model_class: str, loader: str, method: str, rule: str) -> LoadGuard:
    """Unpickling a guard: allowed inside a CRL loader, refused anywhere else."""
    if not _CRL_LOADING.get():
        raise SafetyRuleLostError(
            f"this file holds a {model_class} model with CRL routing (method {method!r}, safety rule {rule}); a "
            f"plain Stable-Baselines3 load would build a model without the rule, which would act unsafely without "
            f"a word. Load it with {loader + '(path, env)' if loader.endswith('.load') else loader}. (To take "
            "only its weights into a plain model: "
            "model.set_parameters(path); the rule then holds only behind a Shield, e.g. "
            "gym.make('ReminiscenceTherapy-v0').)"
        )
    return LoadGuard(model_class, loader, method, rule)


@contextlib.contextmanager
def crl_loading() -> Iterator[None]:
    """Inside: a CRL loader is reading a file, so its guard lets it through."""
    token = _CRL_LOADING.set(True)
    try:
        yield
    finally:
        _CRL_LOADING.reset(token)


__all__ = ["LoadGuard", "SafetyRuleLostError", "crl_loading"]
