"""The scoreboard: the verdict counts and the claim x track table, computed once for the report and the terminal.

A run judges every claim several times (the tabular track at its full seed count and at the paper's
seed count, the DQN track, under the current and the first reproduction's criteria): 61 verdicts
in the quick run. The **headline** counts one verdict per claim: the current criteria on the tabular
track at its full seed count, with the causal, sweep and generalization claims (which have one
track). Every other verdict is a labelled column of the table beside it, never a second count.
``report.md``'s headline and ``crl-sb3 reproduce``'s summary both print [`scoreboard`][]'s numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from crl_sb3.reproduce.claims import HEADLINE, NOT, PARTLY, REPRODUCED, Claim, track_label
from crl_sb3.reproduce.config import ReproduceConfig, load_config

#: the tracks the headline counts (the tabular track at its full seed count, and the one-track claims)
HEADLINE_TRACKS = ("tabular", "causal", "sweep", "transfer")
#: the tracks whose claims have a single verdict, shown in the table's "other study" column
SINGLE_TRACKS = ("causal", "sweep", "transfer")
#: a verdict in one letter, for the terminal's table
SHORT = {REPRODUCED: "R", PARTLY: "P", NOT: "N"}


@dataclass
class Scoreboard:
    """The headline counts and the full table of one run's verdicts.

    :param what: what the headline counts, in words.
    :param counts: ``{verdict: number of headline claims}``.
    :param columns: the table's column labels (track and criteria), the headline's first.
    :param headline_columns: how many of the first columns the headline counts.
    :param rows: ``(claim title, {column label: verdict})`` per claim.
    :param total: how many verdicts the run has in all (every track and criteria).
    """

    what: str
    counts: dict[str, int]
    columns: list[str]
    headline_columns: int = 0
    rows: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    total: int = 0

    @property
    def headline(self) -> str:
        """One sentence: the counts and what they count."""
        n = sum(self.counts.values())
        return (
            f"{n} claims ({self.what}): {self.counts[REPRODUCED]} reproduced, {self.counts[PARTLY]} partly "
            f"reproduced, {self.counts[NOT]} not reproduced"
        )

    def terminal(self) -> list[str]:
        """The table as plain text (R / P / N), one line per claim, with its legend."""
        codes = [chr(ord("a") + i) for i in range(len(self.columns))]
        lines = [
            f"  ({k}) {c}" + ("  <- the headline" if i < self.headline_columns else "")
            for i, (k, c) in enumerate(zip(codes, self.columns))
        ]
        lines.append("  " + " ".join(f"{k:>1}" for k in codes) + "  claim")
        for title, cells in self.rows:
            lines.append("  " + " ".join(SHORT.get(cells.get(c, ""), ".") for c in self.columns) + f"  {title}")
        lines.append("  R reproduced, P partly, N not reproduced, . not judged on that track")
        return lines

    def as_dict(self) -> dict[str, Any]:
        """For ``summary.json``."""
        return {
            "headline": self.headline,
            "what": self.what,
            "counts": self.counts,
            "columns": self.columns,
            "rows": [{"claim": t, "verdicts": cells} for t, cells in self.rows],
            "total": self.total,
        }


def _get(claim: Claim | Mapping[str, Any], key: str) -> str:
    return str(claim[key] if isinstance(claim, Mapping) else getattr(claim, key))


def _column(track: str, criteria: str, seeds: int) -> str:
    if track in SINGLE_TRACKS:
        return f"other study, {criteria} criteria"
    if track.startswith("dqn"):
        return f"DQN, {criteria} criteria"
    n = track.split("@")[1] if "@" in track else str(seeds)
    return f"tabular {n} seeds, {criteria} criteria"


def scoreboard(claims: Sequence[Claim | Mapping[str, Any]], seeds: int) -> Scoreboard:
    """The headline counts and the claim x track table of ``claims``.

    :param claims: every judged claim ([`Claim`][crl_sb3.reproduce.claims.Claim] or its ``as_dict()``).
    :param seeds: the tabular track's full seed count (``tabular.seeds``).
    """
    counts = {REPRODUCED: 0, PARTLY: 0, NOT: 0}
    columns: dict[str, tuple[bool, int, int]] = {}  # label -> sort key
    rows: dict[str, tuple[str, dict[str, str]]] = {}
    for c in claims:
        key, track, crit, verdict = (_get(c, k) for k in ("key", "track", "criteria", "verdict"))
        col = _column(track, crit, seeds)
        # the headline's columns first; then by criteria (current first), then in the order judged
        headline = crit == HEADLINE and track in HEADLINE_TRACKS
        columns.setdefault(col, (not headline, 0 if crit == HEADLINE else 1, len(columns)))
        if headline:
            counts[verdict] += 1
        title = _get(c, "title").removesuffix(track_label(track))
        rows.setdefault(key, (title, {}))[1][col] = verdict
    what = f"{HEADLINE} criteria, tabular track at {seeds} seeds, with the causal, sweep and generalization claims"
    n_headline = sum(not key[0] for key in columns.values())
    ordered = sorted(columns, key=columns.__getitem__)
    return Scoreboard(what, counts, ordered, n_headline, list(rows.values()), len(claims))


def report_head(cfg: ReproduceConfig, claims: Sequence[Claim | Mapping[str, Any]]) -> list[str]:
    """``report.md``'s first lines: the smoke-size notice (when it is one) and the headline.

    :param cfg: the run's config.
    :param claims: every judged claim.
    """
    board = scoreboard(claims, cfg.tabular.seeds)
    size = smoke_size(cfg)
    lines = [f"> {size}", ""] if size is not None else []
    return [
        *lines,
        f"**Verdicts**: {board.headline}. The scorecard below gives all {board.total} verdicts (each claim per "
        "track and criteria); the terminal prints the same numbers.",
        "",
    ]


def smoke_size(cfg: ReproduceConfig) -> str | None:
    """The report's first line when ``cfg``'s budgets are below the ``paper`` config's (else ``None``).

    A config is smoke-size when its tabular seeds, epochs or episodes per epoch are below the paper
    config's: its verdicts then test that the pipeline runs, not the paper's claims.
    """
    if cfg.name == "paper":
        return None
    paper = load_config("paper").tabular
    t = cfg.tabular
    if t.seeds >= paper.seeds and t.epochs >= paper.epochs and t.episodes_per_epoch >= paper.episodes_per_epoch:
        return None
    return (
        f"**Smoke-size run**: the `{cfg.name}` config ({t.seeds} seeds x {t.epochs} epochs; the `paper` config "
        f"runs {paper.seeds} x {paper.epochs}). These verdicts check that the pipeline runs end to end, not the "
        "paper's claims: the paper config's verdicts are in `docs/reproduction.md`."
    )


__all__ = ["HEADLINE_TRACKS", "Scoreboard", "report_head", "scoreboard", "smoke_size"]
