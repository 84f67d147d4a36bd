"""The causal prior as the CRL machinery takes it: one type, one conversion, one check.

A prior suggests one robot action (0-5) per state of the 18-state observation, or none (-1).
Everything that routes through it -- [`QLearning`][crl_sb3.qlearning.QLearning],
[`CRLDQN`][crl_sb3.dqn.CRLDQN], [`wrap`][crl_sb3.dqn.crl_dqn.wrap], the batch engine's
[`RunSpec`][crl_sb3.engine.engine.RunSpec], ``harness.make_model`` -- accepts a [`Prior`][]:

* an object with ``as_array() -> np.ndarray`` ([`PriorLike`][]), such as the causal pipeline's
  [`CausalPrior`][crl_sb3.causal.prior.CausalPrior] (it satisfies the protocol structurally, so
  this module needs nothing of the causal extra);
* 18 action indices (a NumPy array or a sequence of ints);
* ``None``: no prior, which only the methods whose DAG weight is 0 (``rl``) accept.

[`prior_actions`][] turns any of them into the validated ``(18,)`` int64 array the router reads;
[`require_prior`][] is the one "this method needs a prior" check.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, TypeAlias, overload, runtime_checkable

import numpy as np

from crl_sb3.common.methods import MethodPreset, get_method
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS, N_STATES


@runtime_checkable
class PriorLike(Protocol):
    """A prior object: its suggested action per state index (-1 = no suggestion), shape ``(18,)``."""

    def as_array(self) -> np.ndarray:
        """The 18 suggested actions (robot actions 0-5, or -1)."""
        ...


#: What the CRL algorithms accept as a prior (see the module docstring).
Prior: TypeAlias = PriorLike | np.ndarray | Sequence[int] | None


def check_prior_actions(prior_actions: np.ndarray) -> np.ndarray:
    """A prior as 18 action indices (-1 = no suggestion), validated.

    :raises ValueError: for another shape, a non-integer array or an action outside -1..5.
    """
    arr = np.asarray(prior_actions)
    if arr.shape != (N_STATES,):
        raise ValueError(f"a prior must give one action per state, shape (18,), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer) or arr.min() < -1 or arr.max() >= N_ROBOT_ACTIONS:
        raise ValueError("prior actions must be robot actions 0-5, or -1 for no suggestion")
    return arr.astype(np.int64)


@overload
def prior_actions(prior: None) -> None: ...


@overload
def prior_actions(prior: PriorLike | np.ndarray | Sequence[int]) -> np.ndarray: ...


def prior_actions(prior: Prior) -> np.ndarray | None:
    """Any [`Prior`][] as 18 validated action indices (int64, -1 = no suggestion); ``None`` stays ``None``.

    :raises ValueError: as [`check_prior_actions`][].
    """
    if prior is None:
        return None
    if isinstance(prior, PriorLike):
        return check_prior_actions(prior.as_array())
    return check_prior_actions(np.asarray(prior))


def require_prior(method: str | MethodPreset | WeightSchedule | None, prior: Prior, where: str | None = None) -> None:
    """Refuse a missing prior where the method gives the DAG branch weight (w_DAG > 0 at any progress).

    :param method: a method name or preset, or a weight schedule (an explicit one).
    :param prior: the prior given (only its absence is checked here; [`prior_actions`][] validates it).
    :param where: what the message starts with (e.g. ``"run 3 (dag, seed 0)"``).
    :raises ValueError: when the method needs a prior and ``prior`` is ``None``.
    """
    if prior is not None or method is None:
        return
    if isinstance(method, WeightSchedule):
        schedule, subject = method, "this schedule"
    else:
        preset = method if isinstance(method, MethodPreset) else get_method(method)
        schedule, subject = preset.schedule, f"method {preset.name!r}"
    if not schedule.needs_prior:
        return
    raise ValueError(
        f"{where + ': ' if where else ''}{subject} routes through the causal prior (it gives the DAG branch "
        "weight), but no prior was given: give prior= a CausalPrior or 18 action indices (-1: no suggestion); "
        "pass prior=None only to a method whose w_DAG is 0 (rl)"
    )


__all__ = ["Prior", "PriorLike", "check_prior_actions", "prior_actions", "require_prior"]
