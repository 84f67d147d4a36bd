"""A claim as the report shows it, the verdict words and the rules that turn checks into a verdict."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from crl_sb3.reproduce.claims.criteria import HEADLINE

REPRODUCED, PARTLY, NOT = "reproduced", "partly reproduced", "not reproduced"
#: How each method is named in titles and evidence lines.
NAMES = {"rl": "RL", "dag": "DAG-only", "crl_static": "CRL-Static", "crl_dynamic": "CRL-Dynamic"}


@dataclass
class Claim:
    """One claim: the paper's words, our verdict, the evidence (one line per criterion) and its figures."""

    key: str
    title: str
    paper: str
    verdict: str
    evidence: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    track: str = "tabular"
    criteria: str = HEADLINE
    #: one seed flips the verdict (``None``: not checked -- no paired comparison, e.g. v1's unpaired ones)
    one_seed_flips: bool | None = None
    #: the paired comparisons' robust statistics (sign test, Wilcoxon, one-seed check): ``SeedTests.as_dict``
    seed_tests: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "one_seed_flips": self.one_seed_flips,
            "seed_tests": self.seed_tests,
            "key": self.key,
            "title": self.title,
            "track": self.track,
            "criteria": self.criteria,
            "paper": self.paper,
            "verdict": self.verdict,
            "evidence": self.evidence,
            "figures": self.figures,
        }


def majority_verdict(checks: list[bool]) -> str:
    """Reproduced when every check holds, partly when at least half (and one) do."""
    met = sum(checks)
    return REPRODUCED if met == len(checks) else (PARTLY if met * 2 >= len(checks) and met > 0 else NOT)


def any_verdict(checks: list[bool]) -> str:
    """Reproduced when every check holds, partly when any does."""
    return REPRODUCED if all(checks) else (PARTLY if any(checks) else NOT)


def track_label(track: str) -> str:
    """`` (DQN track)``, `` (10 seeds)`` or nothing, for a claim's title."""
    if track.startswith("dqn"):
        return " (DQN track)"
    if "@" in track:
        return f" ({track.split('@')[1]} seeds)"
    return ""


def figure_path(track: str, name: str) -> str:
    """A track's figure, as the report links it (every seed count shares the full track's figures)."""
    return f"figures/{track.split('@')[0]}_{name}.png"
