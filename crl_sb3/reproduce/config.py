"""The experiment config: a YAML file, every value validated on load, before any work starts.

``load_config(path)`` returns a [`ReproduceConfig`][]; anything wrong -- a missing key, an
unknown key or method, a negative number, a string where a number belongs -- raises
[`ConfigError`][] naming the file and every offending key.
"""

from __future__ import annotations

import hashlib
import json
import os
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from crl_sb3.envs.patient import PERSONAS
from crl_sb3.envs.reward import RewardConfig

PositiveInt = Annotated[int, Field(strict=True, gt=0)]
NonNegativeInt = Annotated[int, Field(strict=True, ge=0)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
MethodName = Literal["rl", "dag", "crl_static", "crl_dynamic"]
#: Configs that ship with the package (``--config quick`` works from an installed wheel).
BUILTIN_CONFIGS = ("paper", "quick")


class ConfigError(ValueError):
    """A config file that cannot be used, with every problem in the message."""


class _Section(BaseModel):
    # unknown keys are typos; strict types so that "10" or true is not read as a number
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class CausalSection(_Section):
    """The causal stage: data, discovery, CATE and prior (``crl_sb3.causal.run_discovery``)."""

    steps: PositiveInt
    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    refute_simulations: NonNegativeInt = 5
    identify_with: Literal["pc", "lingam"] = "pc"
    #: the DAG figure; the paper draws LiNGAM's graph
    figure_graph: Literal["pc", "lingam"] = "lingam"


class TabularSection(_Section):
    """Tabular Q-learning on the compiled engine (the paper's protocol)."""

    seeds: PositiveInt
    epochs: PositiveInt
    episodes_per_epoch: PositiveInt
    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    gamma: Probability = 0.95
    exploration: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1


class DQNSection(_Section):
    """CRLDQN on Stable-Baselines3 at a budget these machines can afford."""

    enabled: bool = True
    seeds: PositiveInt
    epochs: PositiveInt
    episodes_per_epoch: PositiveInt
    eval_episodes: PositiveInt
    final_episodes: PositiveInt
    #: overrides of ``crl_sb3.harness.DQN_DEFAULTS``
    hyperparameters: dict[str, Any] = Field(default_factory=dict)

    @field_validator("hyperparameters")
    @classmethod
    def _known_hyperparameters(cls, value: dict[str, Any]) -> dict[str, Any]:
        allowed = {
            "learning_rate",
            "gamma",
            "buffer_size",
            "learning_starts",
            "batch_size",
            "train_freq",
            "target_update_interval",
            "gradient_steps",
            "tau",
            "policy_kwargs",
            "max_grad_norm",
        }
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise ValueError(f"unknown DQN hyperparameters {unknown}; allowed: {sorted(allowed)}")
        return value


class EvaluationSection(_Section):
    """Per-epoch evaluation of the epoch's final policy, and a final evaluation."""

    modes: list[Literal["rl_only", "strategy"]] = ["rl_only", "strategy"]
    episodes_per_epoch: PositiveInt
    final_episodes: PositiveInt

    @field_validator("modes")
    @classmethod
    def _both_modes(cls, value: list[str]) -> list[str]:
        if sorted(set(value)) != ["rl_only", "strategy"]:
            raise ValueError("the paper's claims need both modes: [rl_only, strategy]")
        return value


class StatisticsSection(_Section):
    """IQM and stratified-bootstrap intervals over seeds (after rliable) and the sample-efficiency figures."""

    bootstrap_reps: PositiveInt = 2000
    confidence: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.95
    smoothing_window: PositiveInt = 30
    early_epochs: PositiveInt = 200
    jumpstart_epochs: PositiveInt = 10
    threshold_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9
    final_epochs: PositiveInt = 100


class SweepSection(_Section):
    """The robustness sweep: one factor at a time around the paper's settings, every method and seed.

    Reward factors are [`RewardConfig`][crl_sb3.envs.reward.RewardConfig] fields; ``dynamic_start`` and
    ``dynamic_end`` are CRL-Dynamic's ``[w_rl, w_dag]`` endpoints.
    """

    enabled: bool = True
    seeds: PositiveInt
    epochs: PositiveInt
    factors: dict[str, list[Any]]

    @field_validator("factors")
    @classmethod
    def _known_factors(cls, value: dict[str, list[Any]]) -> dict[str, list[Any]]:
        reward_fields = set(RewardConfig.__dataclass_fields__)
        known = reward_fields | {"learning_rate", "gamma", "exploration", "dynamic_start", "dynamic_end"}
        if not value:
            raise ValueError("give at least one factor")
        for name, values in value.items():
            if name not in known:
                raise ValueError(f"unknown sweep factor {name!r}; known: {sorted(known)}")
            if not values:
                raise ValueError(f"factor {name!r} has no values")
            for v in values:
                _check_factor_value(name, v)
        return value


def _check_factor_value(name: str, v: Any) -> None:
    if name in ("dynamic_start", "dynamic_end"):
        ok = isinstance(v, list) and len(v) == 2 and all(_is_number(x) and x >= 0 for x in v) and sum(v) <= 1
        if not ok:
            raise ValueError(f"{name} values are [w_rl, w_dag] pairs, each >= 0, summing to <= 1; got {v!r}")
        return
    if not _is_number(v):
        raise ValueError(f"factor {name!r}: values must be numbers, got {v!r}")
    bounds = {"learning_rate": (0.0, 1.0), "gamma": (0.0, 1.0), "exploration": (0.0, 1.0)}
    if name in bounds:
        lo, hi = bounds[name]
        if not lo < v <= hi or (name == "exploration" and v >= 1):
            raise ValueError(f"factor {name!r}: {v!r} is outside ({lo}, {hi}]")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class ExecutorSection(_Section):
    """Where the sweep's tasks run: local processes, or a Ray cluster (``address``; null starts a local one)."""

    kind: Literal["local", "ray"] = "local"
    workers: PositiveInt = 2
    address: str | None = None


class ReproduceConfig(_Section):
    """The whole experiment (see ``experiments/configs/paper.yaml`` for every key, commented)."""

    name: str
    seed: NonNegativeInt = 0
    persona: str = "default"
    prior: Literal["learned", "oracle"] = "learned"
    methods: list[MethodName] = ["rl", "dag", "crl_static", "crl_dynamic"]
    causal: CausalSection
    tabular: TabularSection
    evaluation: EvaluationSection
    statistics: StatisticsSection = Field(default_factory=StatisticsSection)
    dqn: DQNSection | None = None
    sweep: SweepSection | None = None
    executor: ExecutorSection = Field(default_factory=ExecutorSection)
    tensorboard: bool = True
    #: draw the figures (off: statistics and report only, for quick checks)
    figures: bool = True

    @field_validator("persona")
    @classmethod
    def _known_persona(cls, value: str) -> str:
        if value not in PERSONAS:
            raise ValueError(f"unknown persona {value!r}; known: {sorted(PERSONAS)}")
        return value

    @field_validator("methods")
    @classmethod
    def _methods(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("methods are listed twice")
        if "rl" not in value:
            raise ValueError("the statistics compare every method with 'rl': list it")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> ReproduceConfig:
        if self.statistics.early_epochs > self.tabular.epochs:
            early, epochs = self.statistics.early_epochs, self.tabular.epochs
            raise ValueError(f"statistics.early_epochs ({early}) exceeds tabular.epochs ({epochs})")
        return self

    def unit_fingerprints(self) -> dict[str, str]:
        """The fingerprint of each kind of saved unit: the sections its results depend on."""
        causal = self.fingerprint("seed", "persona", "causal")
        base = self.fingerprint("seed", "persona", "prior") + (causal if self.prior == "learned" else "")
        return {
            "causal": causal,
            "tabular": base + self.fingerprint("tabular", "evaluation", "tensorboard"),
            "dqn": base + self.fingerprint("dqn", "tensorboard"),
            "sweep": base + self.fingerprint("tabular", "evaluation", "sweep"),
        }

    def fingerprint(self, *sections: str) -> str:
        """A hash of the named sections (all when none): results computed under another hash are stale."""
        doc = self.model_dump(mode="json")
        part = {k: doc[k] for k in sections} if sections else doc
        return hashlib.sha256(json.dumps(part, sort_keys=True).encode()).hexdigest()[:16]


def _format_errors(where: str, err: ValidationError) -> str:
    lines = [f"{where}: {err.error_count()} problem(s) in the config:"]
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "missing":
            msg = "missing (required)"
        elif "input" in e and e["type"] != "extra_forbidden":
            msg = f"{msg} (got {e['input']!r})"
        elif e["type"] == "extra_forbidden":
            msg = "unknown key (a typo?)"
        lines.append(f"  - {key}: {msg}")
    return "\n".join(lines)


def parse_config(doc: Any, where: str = "config") -> ReproduceConfig:
    """Validate a config already read into Python objects."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: the config must be a mapping of keys to values, got {type(doc).__name__}")
    try:
        return ReproduceConfig.model_validate(doc)
    except ValidationError as err:
        raise ConfigError(_format_errors(where, err)) from None


def resolve_config_path(path: str | os.PathLike[str]) -> Path:
    """A file path, or the name of a built-in config (``paper``, ``quick``)."""
    p = Path(path)
    if not p.exists() and str(path) in BUILTIN_CONFIGS:
        return Path(str(resources.files("crl_sb3.reproduce") / "configs" / f"{path}.yaml"))
    return p


def load_config(path: str | os.PathLike[str]) -> ReproduceConfig:
    """Read and validate a YAML config (or a built-in one by name)."""
    import yaml

    p = resolve_config_path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(f"{p}: cannot read the config ({err.strerror or err})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: not valid YAML: {err}") from None
    return parse_config(doc, str(p))
