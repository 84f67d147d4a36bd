"""What a prior is: the forms the CRL learners accept, and the error a misfitting one raises.

A prior says, per state, which action domain knowledge suggests (or none). Every learner that
routes through one -- [`QLearning`][crl_sb3.qlearning.QLearning], [`CRLDQN`][crl_sb3.dqn.CRLDQN],
[`wrap`][crl_sb3.dqn.crl_dqn.wrap], the batch engine's [`RunSpec`][crl_sb3.engine.tabular_run.RunSpec],
``harness.make_model`` -- accepts a [`Prior`][]:

* an object with ``as_array() -> np.ndarray`` ([`PriorLike`][]), such as
  [`CausalPrior`][crl_sb3.priors.causal_prior.CausalPrior] or a fitted world model (its planned
  prior);
* a table: one action index per state of a ``Discrete`` observation space (a NumPy array or a
  sequence of ints; -1 = no suggestion) -- 18 robot actions 0-5 on the RT env;
* a mapping state -> action (``{3: 1, 7: 0}``; on the RT env also labels and action names,
  ``{"NR_Neg_No": "Comfort"}``); states left out and ``None`` values have no suggestion;
* a callable ``obs -> action | None``, for any observation space (``Box``, ``MultiDiscrete``,
  ``Dict``): a clinical heuristic, say. It is called with one observation at a time, and what it
  returns is checked at every call, with the observation shown in the error;
* a Stable-Baselines3 model or policy: its greedy action is the suggestion (a guide policy, as
  in jump-start RL);
* ``None``: no prior, which only the methods whose DAG weight is 0 (``rl``) accept.

[`bind_prior`][crl_sb3.priors.binding.bind_prior] turns any of them into a
[`BoundPrior`][crl_sb3.priors.binding.BoundPrior] for an env's spaces.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # SB3 (torch) only for the annotation: this module imports without it
    from gymnasium import spaces
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import BasePolicy


@runtime_checkable
class PriorLike(Protocol):
    """A prior object: its suggested action per state index (-1 = no suggestion), shape ``(18,)``."""

    def as_array(self) -> np.ndarray:
        """The 18 suggested actions (robot actions 0-5, or -1)."""
        ...


class GuidePolicy(Protocol):
    """An SB3 model or policy as a guide: its spaces and its greedy ``predict``."""

    @property
    def observation_space(self) -> spaces.Space[Any]:
        """The observation space it acts in."""
        ...

    @property
    def action_space(self) -> spaces.Space[Any]:
        """The action space it acts in."""
        ...

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``: the actions of a batch of observations, and the policy's state."""
        ...


#: A state's suggested action in a mapping or from a callable: an index, an RT action name, or none.
Suggestion: TypeAlias = "int | np.integer[Any] | str | None"

#: A prior callable: one observation (of any space) -> its suggested action index, or ``None``.
PriorFunction: TypeAlias = Callable[[Any], "int | np.integer[Any] | np.ndarray | None"]

#: A prior in any of its forms (see the module docstring); [`Prior`][] also admits ``None``.
PriorForm: TypeAlias = (
    "PriorLike | np.ndarray | Sequence[int] | Mapping[int, Suggestion] | Mapping[str, Suggestion] "
    "| PriorFunction | BaseAlgorithm | BasePolicy"
)

#: What the CRL algorithms accept as a prior: any [`PriorForm`][], or ``None`` for no prior.
Prior: TypeAlias = "PriorForm | None"


class PriorError(ValueError):
    """A prior that does not fit the env, or a prior callable that failed or returned a wrong value."""


__all__ = ["GuidePolicy", "Prior", "PriorError", "PriorForm", "PriorFunction", "PriorLike", "Suggestion"]
