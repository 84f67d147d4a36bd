"""The paper's four methods as presets, with its hyperparameters as defaults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from crl_sb3.common.schedules import WeightSchedule


@dataclass(frozen=True)
class MethodPreset:
    """A method of the paper (its weights table).

    :param name: ``rl``, ``dag``, ``crl_static`` or ``crl_dynamic``.
    :param schedule: the (w_RL, w_DAG) schedule; the rest (0.1) is the random branch.
    :param description: one line for help texts.
    """

    name: str
    schedule: WeightSchedule
    description: str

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
}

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
