"""The whole experiment: every section, the checks across sections, and the fingerprints of saved results."""

from __future__ import annotations

import hashlib
import json
import re
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from crl_sb3.envs.patient import known_personas
from crl_sb3.reproduce.config.dqn_section import DQNSection
from crl_sb3.reproduce.config.learners import LearnerBudget, LearnerName, check_learners, engine_problems
from crl_sb3.reproduce.config.messages import short
from crl_sb3.reproduce.config.replications_section import ReplicationSection
from crl_sb3.reproduce.config.sections import (
    MAX_RUN_EPOCHS,
    MAX_SEED,
    AblationSection,
    CausalSection,
    EnsembleSection,
    EvaluationSection,
    ExecutorSection,
    MethodName,
    Section,
    StatisticsSection,
    SweepSection,
    TabularSection,
    WorldModelSection,
)

#: a config name: one plain path component (the default output folder is ``results/<name>``)
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")


class ReproduceConfig(Section):
    """The whole experiment (see ``experiments/configs/paper.yaml`` for every key, commented)."""

    #: the run's name: the default output folder is ``results/<name>``
    name: str
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    persona: str = "default"
    prior: Literal["learned", "oracle"] = "learned"
    methods: list[MethodName] = ["rl", "dag", "crl_static", "crl_dynamic"]  # noqa: RUF012 (pydantic copies it)
    #: the tabular and DQN learners, the first the primary series (``corrected``: the forced
    #: bootstrap; ``paper``: Algorithm 1's max over the robot actions); absent: today's single learner
    learners: list[LearnerName] | None = None
    #: the other learners' budgets (``null``: the primary's): ``crl_sb3.reproduce.config.learners``
    other_learners: LearnerBudget | None = None
    causal: CausalSection
    tabular: TabularSection
    evaluation: EvaluationSection
    statistics: StatisticsSection = Field(default_factory=StatisticsSection)
    dqn: DQNSection | None = None
    sweep: SweepSection | None = None
    ablations: AblationSection | None = None
    ensemble: EnsembleSection | None = None
    world_model: WorldModelSection | None = None
    replications: ReplicationSection | None = None
    executor: ExecutorSection = Field(default_factory=ExecutorSection)
    tensorboard: bool = True
    #: draw the figures (off: statistics and report only, for quick checks)
    figures: bool = True

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        # the default --out is results/<name>: a path (../escape, /tmp/x, a/b) would write elsewhere
        if not _NAME.fullmatch(value):
            raise ValueError(
                "not a plain name: use letters, digits, '.', '_' and '-' (at most 100, "
                "not starting with '.'), no '/' or '..': the default output folder is results/<name>"
            )
        return value

    @field_validator("seed")
    @classmethod
    def _seed_fits(cls, value: int) -> int:
        if value > MAX_SEED:
            raise ValueError(f"at most {MAX_SEED}: the runs' seeds, seed x 1000 + k, must fit numpy's 32-bit seeds")
        return value

    @field_validator("persona")
    @classmethod
    def _known_persona(cls, value: str) -> str:
        if value not in known_personas():
            raise ValueError(f"unknown persona {short(value)}; known: {list(known_personas())}")
        return value

    @field_validator("methods")
    @classmethod
    def _methods(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("methods are listed twice")
        if "rl" not in value:
            raise ValueError("the statistics compare every method with 'rl': list it")
        return value

    @field_validator("learners")
    @classmethod
    def _learners(cls, value: list[str] | None) -> list[str] | None:
        return check_learners(value)

    @model_validator(mode="after")
    def _consistent(self) -> ReproduceConfig:
        # a window longer than the tabular curves: the statistics would quietly average fewer
        # epochs than the config says (the DQN track is shorter by design; the analysis clips
        # these windows to its epochs)
        epochs = self.tabular.epochs
        s = self.statistics
        windows = {
            "early_epochs": s.early_epochs,
            "jumpstart_epochs": s.jumpstart_epochs,
            "final_epochs": s.final_epochs,
            "smoothing_window": s.smoothing_window,
        }
        problems = [f"statistics.{k} ({v}) exceeds tabular.epochs ({epochs})" for k, v in windows.items() if v > epochs]
        problems += [
            f"statistics.verdict_seeds: {n} exceeds tabular.seeds ({self.tabular.seeds})"
            for n in s.verdict_seeds
            if n > self.tabular.seeds
        ]
        # the run arrays of one section are held whole: seeds x epochs bounds their memory
        budgets = {"tabular": (self.tabular.seeds, epochs)}
        if self.dqn is not None and self.dqn.enabled:
            budgets["dqn"] = (self.dqn.seeds, self.dqn.epochs)
        if self.sweep is not None and self.sweep.enabled:
            budgets["sweep"] = (self.sweep.seeds, self.sweep.epochs)
        for section in ("ablations", "ensemble", "replications"):
            part = getattr(self, section)
            if part is not None and part.enabled:
                budgets[section] = (part.seeds, epochs)
        problems += [
            f"{k}: seeds x epochs = {n:,} x {e:,} = {n * e:,} run-epochs exceeds {MAX_RUN_EPOCHS:,} "
            "(about 400 bytes of results each, held in memory)"
            for k, (n, e) in budgets.items()
            if n * e > MAX_RUN_EPOCHS
        ]
        if self.replications is not None and self.replications.enabled and self.prior == "oracle":
            problems.append("replications re-run the causal discovery: they need prior: learned (or enabled: false)")
        if self.other_learners is not None:
            problems += self.other_learners.problems(self)
        problems += engine_problems(self)
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def with_dqn_engine(self, engine: str) -> ReproduceConfig:
        """This config with ``dqn.engine`` set (validated again: the batched engine refuses what it
        does not implement)."""
        doc = self.model_dump(mode="json")
        if doc.get("dqn") is not None:
            doc["dqn"]["engine"] = engine
        return type(self).model_validate(doc)

    def unit_fingerprints(self) -> dict[str, str]:
        """The fingerprint of each kind of saved unit: the sections its results depend on."""
        causal = self.fingerprint("seed", "persona", "causal")
        base = self.fingerprint("seed", "persona", "prior") + (causal if self.prior == "learned" else "")
        return {
            "causal": causal,
            "tabular": base + self.fingerprint("tabular", "evaluation", "tensorboard"),
            "dqn": base + self.fingerprint("dqn", "tensorboard"),
            "sweep": base + self.fingerprint("tabular", "evaluation", "sweep"),
            "ablations": base + self.fingerprint("tabular", "evaluation", "ablations"),
            "ensemble": self.fingerprint("seed", "causal", "tabular", "evaluation", "ensemble"),
            "world_model": causal + self.fingerprint("world_model"),
            "world_model_ensemble": self.fingerprint(
                "seed", "causal", "tabular", "evaluation", "ensemble", "world_model"
            )
            + f":early{self.statistics.early_epochs}",
        }

    def fingerprint(self, *sections: str) -> str:
        """A hash of the named sections (all when none): results computed under another hash are stale."""
        doc = self.model_dump(mode="json")
        part = {k: doc[k] for k in sections} if sections else doc
        return hashlib.sha256(json.dumps(part, sort_keys=True).encode()).hexdigest()[:16]
