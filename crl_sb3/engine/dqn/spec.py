"""What a batched DQN run is: its spec, the hyperparameters the engine supports, and its result."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crl_sb3._checks import is_finite_number, is_int
from crl_sb3.common.methods import DQN_DEFAULTS, get_method, require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.engine.tabular_run import check_counts
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.priors import Prior, prior_actions

#: SB3 ``DQN`` arguments the engine implements, with SB3's defaults where ``DQN_DEFAULTS`` is silent.
SUPPORTED: dict[str, Any] = {
    "learning_rate": 1e-4,
    "buffer_size": 1_000_000,
    "learning_starts": 100,
    "batch_size": 32,
    "tau": 1.0,
    "gamma": 0.99,
    "train_freq": 4,
    "gradient_steps": 1,
    "target_update_interval": 10_000,
    "max_grad_norm": 10.0,
    "policy_kwargs": {"net_arch": [64, 64]},
}
#: ``policy_kwargs`` keys the engine implements (``normalize_images`` changes nothing on ``Discrete`` observations).
POLICY_KWARGS: tuple[str, ...] = ("net_arch", "optimizer_kwargs", "normalize_images")
#: ``optimizer_kwargs`` keys (SB3's DQN uses Adam).
ADAM_KWARGS: tuple[str, ...] = ("betas", "eps", "weight_decay", "amsgrad")
#: Arguments CRLDQN accepts and ignores (the router's random branch explores), so the engine does too.
IGNORED: tuple[str, ...] = ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
#: Arguments accepted only at the value that means "the default behaviour".
NEUTRAL: dict[str, Any] = {
    "n_steps": 1,
    "optimize_memory_usage": False,
    "replay_buffer_class": None,
    "replay_buffer_kwargs": None,
    "device": "cpu",
    "verbose": 0,
    "stats_window_size": 100,
    "tensorboard_log": None,
}


@dataclass(frozen=True)
class DQNHyperparameters:
    """The batch's DQN settings (shared: the runs step and update in lockstep).

    Built from SB3 ``DQN`` keyword arguments by [`from_kwargs`][crl_sb3.engine.dqn.spec.DQNHyperparameters.from_kwargs].
    """

    learning_rate: float
    buffer_size: int
    learning_starts: int
    batch_size: int
    tau: float
    gamma: float
    train_freq: int
    gradient_steps: int
    target_update_interval: int
    max_grad_norm: float
    net_arch: tuple[int, ...]
    #: keyword arguments of ``torch.optim.Adam`` (SB3's ``policy_kwargs["optimizer_kwargs"]``)
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_kwargs(cls, overrides: Mapping[str, Any] | None = None) -> DQNHyperparameters:
        """``DQN_DEFAULTS`` (then SB3's defaults) with ``overrides`` on top.

        :raises ValueError: naming every argument the engine does not implement or any invalid
            value -- never a silent fallback to something else.
        """
        given = {**DQN_DEFAULTS, **dict(overrides or {})}
        unknown = sorted(k for k in given if k not in SUPPORTED and k not in IGNORED and k not in NEUTRAL)
        if unknown:
            raise ValueError(
                f"the batched DQN engine does not implement {unknown}; it implements {sorted(SUPPORTED)} "
                f"(use --dqn-engine sb3 for the others)"
            )
        odd = sorted(k for k, v in given.items() if k in NEUTRAL and v != NEUTRAL[k])
        if odd:
            raise ValueError(
                f"the batched DQN engine supports only { ({k: NEUTRAL[k] for k in odd}) }, got "
                f"{ ({k: given[k] for k in odd}) } (use --dqn-engine sb3)"
            )
        v = {**SUPPORTED, **{k: given[k] for k in SUPPORTED if k in given}}
        policy_kwargs = dict(v["policy_kwargs"] or {})
        extra = sorted(set(policy_kwargs) - set(POLICY_KWARGS))
        if extra:
            raise ValueError(
                f"the batched DQN engine's networks take policy_kwargs {sorted(POLICY_KWARGS)}, got {extra} "
                "(use --dqn-engine sb3)"
            )
        adam = dict(policy_kwargs.get("optimizer_kwargs") or {})
        odd_adam = sorted(set(adam) - set(ADAM_KWARGS))
        if odd_adam:
            raise ValueError(
                f"the batched DQN engine's Adam takes optimizer_kwargs {sorted(ADAM_KWARGS)}, got {odd_adam}"
            )
        arch = policy_kwargs.get("net_arch", [64, 64])
        if not isinstance(arch, (list, tuple)) or not all((is_int(h) and h >= 1) for h in arch):
            raise ValueError(f"net_arch must be a list of positive layer sizes, got {arch!r}")
        train_freq = v["train_freq"]
        if isinstance(train_freq, (tuple, list)):
            if len(train_freq) != 2 or train_freq[1] != "step":
                raise ValueError(f"the batched DQN engine updates every n steps; train_freq {train_freq!r} is not")
            train_freq = train_freq[0]
        lr = v["learning_rate"]
        if callable(lr) or not is_finite_number(lr) or not 0 < lr < math.inf:
            raise ValueError(f"learning_rate must be a positive number (no schedules), got {lr!r}")
        bounds = (("buffer_size", 1), ("learning_starts", 0), ("batch_size", 1), ("target_update_interval", 1))
        for name, minimum in bounds:
            if not (is_int(v[name]) and v[name] >= minimum):
                raise ValueError(f"{name} must be an integer >= {minimum}, got {v[name]!r}")
        if not (is_int(train_freq) and train_freq >= 1):
            raise ValueError(f"train_freq must be a positive integer, got {train_freq!r}")
        gradient_steps = v["gradient_steps"]
        if gradient_steps == -1:
            gradient_steps = train_freq  # SB3: as many as env steps
        if not (is_int(gradient_steps) and gradient_steps >= 1):
            raise ValueError(f"gradient_steps must be a positive integer or -1, got {v['gradient_steps']!r}")
        if not is_finite_number(v["tau"]) or not 0 < v["tau"] <= 1:
            raise ValueError(f"tau must be in (0, 1], got {v['tau']!r}")
        if not is_finite_number(v["gamma"]) or not 0 <= v["gamma"] <= 1:
            raise ValueError(f"gamma must be in [0, 1], got {v['gamma']!r}")
        if not is_finite_number(v["max_grad_norm"]) or not v["max_grad_norm"] > 0:
            raise ValueError(f"max_grad_norm must be positive, got {v['max_grad_norm']!r}")
        return cls(
            float(lr),
            int(v["buffer_size"]),
            int(v["learning_starts"]),
            int(v["batch_size"]),
            float(v["tau"]),
            float(v["gamma"]),
            int(train_freq),
            int(gradient_steps),
            int(v["target_update_interval"]),
            float(v["max_grad_norm"]),
            tuple(int(h) for h in arch),
            {k: tuple(x) if k == "betas" else x for k, x in adam.items()},
        )


@dataclass(frozen=True)
class DQNRunSpec:
    """One DQN run of the epoch protocol (``crl_sb3.reproduce.dqn_protocol``'s, batched).

    :param method: a preset (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``); ignored with ``schedule``.
    :param seed: the run's seed (its env, router, replay sampling, evaluations and initial weights).
    :param prior: a [`Prior`][crl_sb3.priors.types.Prior] table; needed when w_DAG > 0.
    :param epochs: training epochs.
    :param episodes_per_epoch: training episodes per epoch.
    :param eval_episodes: Monte-Carlo evaluation episodes per epoch and mode (0: none).
    :param final_episodes: episodes per mode of the final Monte-Carlo evaluation (0: none).
    :param persona: the patient persona.
    :param reward: reward-term overrides.
    :param rule: the GiveChoice rule (``None``: off).
    :param schedule: an explicit weight schedule (overrides ``method``).
    :param n_triggers: memory triggers per session.
    :param max_rounds: the round cap.
    """

    method: str = "rl"
    seed: int = 0
    prior: Prior = None
    epochs: int = 40
    episodes_per_epoch: int = 30
    eval_episodes: int = 10
    final_episodes: int = 100
    persona: str = "default"
    reward: RewardConfig | None = None
    rule: GiveChoiceRule | None = DEFAULT_RULE
    schedule: WeightSchedule | None = None
    n_triggers: int = 15
    max_rounds: int = 50

    def resolved_schedule(self) -> WeightSchedule:
        return self.schedule if self.schedule is not None else get_method(self.method).schedule


def validate_specs(specs: Sequence[Any]) -> None:
    """Every run valid and the batch steppable in lockstep, or a clear error before any work."""
    if len(specs) == 0:
        raise ValueError("no runs given: the batch needs at least one DQNRunSpec")
    for i, spec in enumerate(specs):
        if not isinstance(spec, DQNRunSpec):
            raise TypeError(f"run {i}: expected a DQNRunSpec, got {type(spec).__name__}")
        where = f"run {i} ({spec.method}, seed {spec.seed})"
        schedule = spec.resolved_schedule()  # raises on an unknown method
        if spec.schedule is None and get_method(spec.method).planning_steps:
            raise ValueError(
                f"{where}: method {spec.method!r} plans with a tabular world model: run it on the tabular engine "
                "(crl_sb3.engine.RunSpec) or DynaQ"
            )
        check_counts(spec, where, non_negative=("eval_episodes", "final_episodes", "seed"))
        require_prior(schedule, spec.prior, where)
        if spec.prior is not None:
            prior_actions(spec.prior)  # a table the kernels can read (validated)
    epochs = {s.epochs for s in specs}
    if len(epochs) != 1:
        raise ValueError(f"all runs of a batch need the same number of epochs, got {sorted(epochs)}")
    for name in ("eval_episodes", "final_episodes"):
        values = {getattr(s, name) for s in specs}
        if len(values) != 1:
            raise ValueError(f"all runs of a batch need the same {name}, got {sorted(values)}")


@dataclass
class DQNBatchResult:
    """What [`run_dqn`][crl_sb3.engine.dqn.run_dqn] returns (the tabular ``BatchResult``'s layout).

    :param specs: the runs.
    :param evaluation: ``(runs, epochs, 2 modes, 7 metrics)``, the Monte-Carlo evaluation after each epoch.
    :param final: ``(runs, 2 modes, 7 metrics)``, the final Monte-Carlo evaluation.
    :param greedy: ``(runs, epochs, 18)``, each epoch's greedy table (the network's argmax over
        the robot actions, at the step that ended the epoch); the exact evaluation values it.
    :param final_greedy: ``(runs, 18)``, the trained network's greedy table.
    :param weights: ``(runs, epochs, 2)``, the routing weights of each epoch's evaluation.
    :param steps: training env steps per run (all stored in its replay buffer).
    :param updates: gradient steps per run.
    :param losses: ``(runs, epochs)``, the mean Huber loss of each epoch's gradient steps (NaN before learning starts).
    :param seconds: wall time of the batch.
    :param hyperparameters: the batch's settings.
    """

    specs: list[DQNRunSpec]
    evaluation: np.ndarray
    final: np.ndarray
    greedy: np.ndarray
    final_greedy: np.ndarray
    weights: np.ndarray
    steps: np.ndarray
    updates: np.ndarray
    losses: np.ndarray
    seconds: float
    hyperparameters: DQNHyperparameters
    info: dict[str, Any] = field(default_factory=dict)

    def metric(self, name: str, mode: str = "rl_only") -> np.ndarray:
        """``(runs, epochs)`` curve of one Monte-Carlo metric in one mode."""
        return self.evaluation[:, :, MODES.index(mode), METRICS.index(name)]
