"""The ``dqn`` section: the DQN track and the SB3 DQN arguments a config may set, checked on load."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ConfigDict, Field, field_validator, model_validator, with_config
from typing_extensions import TypedDict

from crl_sb3.common.methods import DQN_DEFAULTS
from crl_sb3.reproduce.config.sections import Episodes, Epochs, NonNegativeInt, PositiveInt, Section, Seeds


def _gradient_steps(value: int) -> int:
    if value == 0 or value < -1:
        raise ValueError("gradient_steps is a number of gradient steps >= 1, or -1 (one per env step collected)")
    return value


# The YAML-expressible arguments of SB3's DQN and their domains, checked on load: a value SB3
# would refuse (or misuse) otherwise fails only when the DQN stage starts, after the causal and
# tabular stages have run. Plain typed dicts, so only the keys given are stored (and fingerprinted).
_STRICT_DICT = ConfigDict(extra="forbid", strict=True)


@with_config(_STRICT_DICT)
class _AdamKwargs(TypedDict, total=False):
    """``policy_kwargs.optimizer_kwargs``: the arguments of SB3's default optimizer, Adam."""

    #: ``[beta1, beta2]`` (a YAML list; torch reads it as the tuple)
    betas: Annotated[list[Annotated[float, Field(ge=0.0, lt=1.0)]], Field(min_length=2, max_length=2)]
    eps: Annotated[float, Field(gt=0.0)]
    weight_decay: Annotated[float, Field(ge=0.0)]
    amsgrad: bool


@with_config(_STRICT_DICT)
class _PolicyKwargs(TypedDict, total=False):
    """``hyperparameters.policy_kwargs`` (the Q-network; classes such as ``activation_fn`` need Python)."""

    net_arch: Annotated[list[Annotated[int, Field(strict=True, gt=0, le=65_536)]], Field(max_length=64)]
    normalize_images: bool
    optimizer_kwargs: _AdamKwargs


@with_config(_STRICT_DICT)
class DQNHyperparameters(TypedDict, total=False):
    """``dqn.hyperparameters``: overrides of ``crl_sb3.common.methods.DQN_DEFAULTS``, with SB3 DQN's meanings."""

    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)]
    gamma: Annotated[float, Field(gt=0.0, le=1.0)]
    #: transitions kept (each run allocates its buffer whole)
    buffer_size: Annotated[int, Field(strict=True, gt=0, le=10_000_000)]
    learning_starts: NonNegativeInt
    batch_size: Annotated[int, Field(strict=True, gt=0, le=1_000_000)]
    #: env steps between two updates (SB3's ``(n, "episode")`` form is not available in a config)
    train_freq: PositiveInt
    target_update_interval: PositiveInt
    gradient_steps: Annotated[int, Field(strict=True), AfterValidator(_gradient_steps)]
    tau: Annotated[float, Field(gt=0.0, le=1.0)]
    max_grad_norm: Annotated[float, Field(gt=0.0)]
    policy_kwargs: _PolicyKwargs


#: DQN arguments CRLDQN accepts and ignores: a config setting them would change nothing.
_IGNORED_DQN_ARGUMENTS = ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
#: the env's round cap: an episode takes at most this many steps
_MAX_EPISODE_STEPS = 50


class DQNSection(Section):
    """The DQN track: the four methods on a Q-network, on the batched engine or through SB3.

    ``engine: batched`` (the default) trains every run of the track in lockstep in one process
    ([`crl_sb3.engine.dqn`][]: the same update as SB3's DQN, about 100x the throughput);
    ``engine: sb3`` runs [`CRLDQN`][crl_sb3.dqn.CRLDQN] through the harness, one run per worker
    (the reference path; ``crl-sb3 reproduce --dqn-engine sb3``).
    """

    enabled: bool = True
    engine: Literal["batched", "sb3"] = "batched"
    seeds: Seeds
    epochs: Epochs
    episodes_per_epoch: Episodes
    eval_episodes: Episodes
    final_episodes: Episodes
    #: overrides of ``crl_sb3.common.methods.DQN_DEFAULTS``
    hyperparameters: DQNHyperparameters = Field(default_factory=lambda: DQNHyperparameters())

    @field_validator("hyperparameters", mode="before")
    @classmethod
    def _known_hyperparameters(cls, value: Any) -> Any:
        # before the typed check: one message that lists what is allowed beats one per typo
        if not isinstance(value, dict):
            return value  # the typed check names the type
        ignored = sorted(set(value) & set(_IGNORED_DQN_ARGUMENTS))
        if ignored:
            raise ValueError(
                f"{ignored} would be ignored: CRLDQN explores with the router's random branch, "
                "not DQN's epsilon schedule"
            )
        allowed = DQNHyperparameters.__annotations__
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise ValueError(f"unknown DQN hyperparameters {unknown}; allowed: {sorted(allowed)}")
        return value

    @model_validator(mode="after")
    def _learns_at_all(self) -> DQNSection:
        if not self.enabled:
            return self
        if self.engine == "batched":  # what the batched engine does not implement fails here, by name
            from crl_sb3.engine.dqn.spec import DQNHyperparameters as EngineHyperparameters

            EngineHyperparameters.from_kwargs(dict(self.hyperparameters))
        starts = self.hyperparameters.get("learning_starts", DQN_DEFAULTS["learning_starts"])
        most = self.epochs * self.episodes_per_epoch * _MAX_EPISODE_STEPS
        if starts >= most:
            raise ValueError(
                f"hyperparameters.learning_starts ({starts}) is at least the most env steps of the budget "
                f"(epochs x episodes_per_epoch x {_MAX_EPISODE_STEPS} rounds = {most}): the network would never train"
            )
        return self
