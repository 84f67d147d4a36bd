"""The methods as presets: the paper's four, with its hyperparameters as defaults, and three that
plan with a fitted [`CausalWorldModel`][crl_sb3.world_model.CausalWorldModel] (see
``docs/world-model.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.priors.types import Prior


@dataclass(frozen=True)
class MethodPreset:
    """A method of the paper (its weights table).

    :param name: ``rl``, ``dag``, ``crl_static``, ``crl_dynamic`` (the paper's), ``model``,
        ``crl_model`` or ``dyna``.
    :param schedule: the (w_RL, w_DAG) schedule; the rest is the random branch.
    :param description: one line for help texts.
    :param planning_steps: model-generated TD updates per real step (Dyna; 0: none). A method
        with planning steps needs a learner that plans ([`DynaQ`][crl_sb3.dyna.DynaQ], the
        batch engine's ``RunSpec``).
    """

    name: str
    schedule: WeightSchedule
    description: str
    planning_steps: int = 0

    @property
    def needs_prior(self) -> bool:
        """Whether the method routes through the causal prior (its schedule's w_DAG > 0)."""
        return self.schedule.needs_prior


METHODS: dict[str, MethodPreset] = {
    "rl": MethodPreset("rl", WeightSchedule.static(0.9, 0.0), "model-free Q-learning (w_RL 0.9, random 0.1)"),
    "dag": MethodPreset("dag", WeightSchedule.static(0.0, 0.9), "DAG-only: the prior's action (w_DAG 0.9, random 0.1)"),
    "crl_static": MethodPreset("crl_static", WeightSchedule.static(0.45, 0.45), "CRL-Static: w_RL 0.45, w_DAG 0.45"),
    "crl_dynamic": MethodPreset(
        "crl_dynamic", WeightSchedule(0.2, 0.7, 0.7, 0.2), "CRL-Dynamic: w_RL 0.2 -> 0.7, w_DAG 0.7 -> 0.2"
    ),
    # planning with a fitted world model (give the model, or its planned_prior(), as the prior)
    "model": MethodPreset(
        "model", WeightSchedule.static(0.0, 1.0), "the world model's planned policy: its action always (w_DAG 1)"
    ),
    "crl_model": MethodPreset(
        "crl_model",
        WeightSchedule(0.2, 0.7, 0.7, 0.2),
        "CRL-Dynamic on the world model's planned (multi-step) prior",
    ),
    "dyna": MethodPreset(
        "dyna",
        WeightSchedule.static(0.9, 0.0),
        "Dyna-Q: rl plus 10 updates per step from a world model refit every epoch",
        planning_steps=10,
    ),
}

#: The paper's four methods (its experiments and claims are about these).
PAPER_METHODS: tuple[str, ...] = ("rl", "dag", "crl_static", "crl_dynamic")
#: The methods that plan with a fitted world model.
MODEL_METHODS: tuple[str, ...] = ("model", "crl_model", "dyna")

#: The paper's training details (shared by all methods).
PAPER_HYPERPARAMETERS = {
    "learning_rate": 0.05,
    "gamma": 0.95,
    "exploration": 0.1,
    "epochs": 1500,
    "episodes_per_epoch": 30,
}


#: DQN settings for these 2-core machines (documented in docs/sb3.md): CRLDQN's through the harness, and
#: the batched DQN engine's ([`crl_sb3.engine.dqn`][]).
DQN_DEFAULTS: dict[str, Any] = {
    "learning_rate": 1e-3,
    "gamma": PAPER_HYPERPARAMETERS["gamma"],
    "buffer_size": 50_000,
    "learning_starts": 500,
    "batch_size": 64,
    "train_freq": 4,
    "target_update_interval": 1_000,
    "policy_kwargs": {"net_arch": [64, 64]},
}


def get_method(name: str) -> MethodPreset:
    """The preset called ``name``, or a clear error."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known methods are {list(METHODS)}") from None


def require_prior(method: str | MethodPreset | WeightSchedule | None, prior: Prior, where: str | None = None) -> None:
    """Refuse a missing prior where the method gives the DAG branch weight (w_DAG > 0 at any progress).

    :param method: a method name or preset, or a weight schedule (an explicit one).
    :param prior: the prior given (only its absence is checked here;
        [`bind_prior`][crl_sb3.priors.binding.bind_prior] validates it).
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
        "weight), but no prior was given: give prior= a CausalPrior, a fitted CausalWorldModel (its plan: what "
        "model and crl_model follow) or 18 action indices (-1: no suggestion), or on "
        "another env a table, a mapping, a callable obs -> action | None or an SB3 model; "
        "pass prior=None only to a method whose w_DAG is 0 (rl, dyna)"
    )
