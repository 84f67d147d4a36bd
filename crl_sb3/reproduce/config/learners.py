"""The ``learners`` key: which Q-learning update the tabular and DQN tracks run, and the other learners' budgets.

``corrected`` bootstraps with ``Q(s', GiveChoice)`` where the GiveChoice rule fires at s' (the
agent does not choose there: ``QLearning(bootstrap="forced")``); ``paper`` is the paper's
Algorithm 1 read literally, the max over the robot actions (``bootstrap="max"``). The first
learner listed is the primary series: its tracks keep the names ``tabular``, ``tabular@n`` and
``dqn``; another learner's are ``tabular[paper]``, ``tabular[paper]@n``, ``dqn[paper]``. Without
the key the run is today's single learner: the tabular track ``corrected``, the DQN track SB3's
target (the max over all seven actions), so old configs and resumed folders are unchanged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from crl_sb3.reproduce.config.sections import Epochs, Section, Seeds

if TYPE_CHECKING:
    from crl_sb3.reproduce.config.reproduce_config import ReproduceConfig

LearnerName = Literal["corrected", "paper"]
#: each learner's bootstrap, as ``RunSpec`` / ``QLearning`` / ``run_dqn`` name it
LEARNER_BOOTSTRAP: dict[str, str] = {"corrected": "forced", "paper": "max"}
#: the DQN track's target without the ``learners`` key (SB3's max over every action)
LEGACY_DQN_BOOTSTRAP = "all"


def check_learners(value: list[str] | None) -> list[str] | None:
    """The ``learners`` list: non-empty, each named once (the names themselves are typed)."""
    if value is None:
        return value
    if not value:
        raise ValueError("list at least one learner ([corrected], [corrected, paper], ...), or leave the key out")
    if len(set(value)) != len(value):
        raise ValueError(f"a learner is listed twice: {value}")
    return value


class LearnerBudget(Section):
    """``other_learners``: the budget of every learner after the first (``null`` values: the primary's).

    The second learner's DQN track at the full budget would break the paper config's 30 minutes
    (docs/reproduction.md): it may run fewer seeds or epochs, and the report says so.
    """

    tabular_seeds: Seeds | None = None
    dqn_seeds: Seeds | None = None
    dqn_epochs: Epochs | None = None
    #: run the other learners' DQN tracks at all
    dqn: bool = True

    def problems(self, cfg: ReproduceConfig) -> list[str]:
        """What contradicts the rest of the config (a budget larger than the primary's)."""
        out = []
        if cfg.learners is None or len(cfg.learners) < 2:
            out.append("other_learners is set, but learners lists no second learner")
        if self.tabular_seeds is not None and self.tabular_seeds > cfg.tabular.seeds:
            out.append(
                f"other_learners.tabular_seeds ({self.tabular_seeds}) exceeds tabular.seeds ({cfg.tabular.seeds})"
            )
        if cfg.dqn is not None:
            if self.dqn_seeds is not None and self.dqn_seeds > cfg.dqn.seeds:
                out.append(f"other_learners.dqn_seeds ({self.dqn_seeds}) exceeds dqn.seeds ({cfg.dqn.seeds})")
            if self.dqn_epochs is not None and self.dqn_epochs > cfg.dqn.epochs:
                out.append(f"other_learners.dqn_epochs ({self.dqn_epochs}) exceeds dqn.epochs ({cfg.dqn.epochs})")
        return out


def engine_problems(cfg: ReproduceConfig) -> list[str]:
    """The SB3 DQN path has SB3's target only: another learner's DQN target needs the batched engine."""
    if cfg.learners is None or cfg.dqn is None or not cfg.dqn.enabled or cfg.dqn.engine != "sb3":
        return []
    return [
        "learners: the DQN targets of the learners ('forced', 'max') are the batched engine's "
        "(dqn.engine: batched); CRLDQN through SB3 has SB3's target only: remove learners or use the batched engine"
    ]


def learners_of(cfg: ReproduceConfig) -> list[str]:
    """The config's learners, the primary first (``[corrected]`` without the key)."""
    return list(cfg.learners) if cfg.learners else ["corrected"]


def track_name(base: str, learner: str, cfg: ReproduceConfig) -> str:
    """A track's name: ``base`` for the primary learner, ``base[learner]`` for another."""
    return base if learner == learners_of(cfg)[0] else f"{base}[{learner}]"


def tabular_bootstrap(learner: str) -> str:
    return LEARNER_BOOTSTRAP[learner]


def dqn_bootstrap(cfg: ReproduceConfig, learner: str) -> str:
    """The DQN target of ``learner``: SB3's without the ``learners`` key (today's runs unchanged)."""
    return LEGACY_DQN_BOOTSTRAP if cfg.learners is None else LEARNER_BOOTSTRAP[learner]


__all__ = [
    "LEARNER_BOOTSTRAP",
    "LEGACY_DQN_BOOTSTRAP",
    "LearnerBudget",
    "LearnerName",
    "check_learners",
    "dqn_bootstrap",
    "learners_of",
    "tabular_bootstrap",
    "track_name",
]
