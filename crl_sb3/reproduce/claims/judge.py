"""Reading one track's statistics for the claims: intervals, comparisons, and the evidence lines they print.

A curve claim's test takes a [`Judge`][] and the [`Criteria`][crl_sb3.reproduce.claims.criteria.Criteria]
and returns its verdict and evidence. The two tests most claims share are here: [`Dominance`][] (one
method against every other) and [`Pair`][] (one method against another); the claims with parts of
their own are in [`crl_sb3.reproduce.claims.curve_judgments`][].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from crl_sb3.reproduce.analysis import EXACT_STATISTICS, FEWER_IS_BETTER, LOWER_IS_BETTER, Analysis
from crl_sb3.reproduce.claims.criteria import OLD, Criteria, stat_text
from crl_sb3.reproduce.claims.verdicts import NAMES, NOT, PARTLY, REPRODUCED, any_verdict, majority_verdict
from crl_sb3.reproduce.seed_tests import SeedTests, paired_tests

#: How each execution mode is named in the evidence lines.
MODE_TEXT = {"rl_only": "RL-only", "strategy": "strategy-consistent"}
#: a claim's verdict and its evidence lines
Judgement = tuple[str, list[str]]
#: one comparison: (a, b, mode, metric, statistic)
Comparison = tuple[str, str, str, str, str]


class Judge:
    """The statistics of one track of an analysis, as the claims read them.

    :param analysis: the main track's statistics.
    :param track: the track judged (``tabular``, ``tabular@10``, ``dqn``).
    """

    def __init__(self, analysis: Analysis, track: str) -> None:
        self.a, self.t = analysis, track
        t = analysis.tracks[track]
        self.methods = t.methods
        # the windows the track's statistics were computed on (analysis._track_scores)
        self.early_epochs = min(t.early_epochs, t.epochs)
        self.final_epochs = min(analysis.config.statistics.final_epochs, t.epochs)
        self._iv: dict[tuple[str, str, str, str], tuple[float, float, float]] = {}
        #: the robust statistics of each paired comparison made (seed_tests)
        self.tests: dict[Comparison, SeedTests] = {}
        #: the comparisons the current test made, in order
        self.used: list[Comparison] = []
        #: a comparison whose verdict is reversed (the one-seed check of a claim's verdict)
        self.flip: Comparison | None = None

    def text(self, stat: str) -> str:
        """A statistic's name in the evidence lines, with this track's window lengths."""
        return stat_text(stat, self.early_epochs, self.final_epochs)

    def iv(self, m: str, mode: str, metric: str, stat: str) -> tuple[float, float, float]:
        # cached: a lookup filters the summary table, and the one-seed check re-runs a claim's test
        key = (m, mode, metric, stat)
        if key not in self._iv:
            self._iv[key] = self.a.interval(self.t, m, mode, metric, stat)
        return self._iv[key]

    def fmt(self, m: str, mode: str, metric: str, stat: str) -> str:
        point, lo, hi = self.iv(m, mode, metric, stat)
        f = "{:.1%}" if metric.startswith(("share", "occupancy")) else "{:,.1f}"
        return f"{NAMES[m]} {f.format(point)} [{f.format(lo)}, {f.format(hi)}]"

    def better(self, a: str, b: str, mode: str, metric: str, stat: str) -> tuple[bool, str]:
        """Is ``a`` shown better than ``b``, and the evidence: P with its interval and, for a paired
        comparison, the sign and Wilcoxon tests and whether one seed flips it."""
        p, lo, hi = self.a.poi(self.t, a, b, mode, metric, stat)
        ok, text = lo > 0.5, f"P({NAMES[a]} > {NAMES[b]}) = {p:.2f} [{lo:.2f}, {hi:.2f}]"
        key = (a, b, mode, metric, stat)
        self.used.append(key)
        tests = self.seed_tests(key, ok)
        if tests is not None:
            text += f" ({tests.text()})"
        return (not ok if key == self.flip else ok), text

    def seed_tests(self, key: Comparison, shown: bool) -> SeedTests | None:
        """The robust statistics of a paired comparison (``None``: unpaired, as under v1)."""
        a, b, mode, metric, stat = key
        if not (self.a.tracks[self.t].paired and stat in EXACT_STATISTICS):  # as Analysis.poi pairs
            return None
        if key not in self.tests:
            x, y = self.a.score(self.t, a, mode, metric, stat), self.a.score(self.t, b, mode, metric, stat)
            if (metric in LOWER_IS_BETTER) != (stat in FEWER_IS_BETTER):
                x, y = -x, -y
            s = self.a.config.statistics
            self.tests[key] = paired_tests(x, y, shown, s.bootstrap_reps, s.confidence, self.a.config.seed)
        return self.tests[key]

    def judge(self, test: Test, c: Criteria) -> tuple[str, list[str], list[Comparison] | None]:
        """Run a claim's test, then the one-seed check of its verdict: each of its paired comparisons
        that one seed flips is reversed in turn, and kept when that changes the claim's verdict.

        :return: the verdict, the evidence (with the check's line) and the comparisons that flip the
            verdict (``None``: the claim made no paired comparison, so was not checked).
        """
        self.used, self.flip = [], None
        verdict, evidence = test(self, c)
        used = list(dict.fromkeys(self.used))
        checked = [k for k in used if k in self.tests]
        if not checked:
            return verdict, evidence, None
        flips = []
        for key in checked:
            if self.tests[key].fragile:
                self.flip = key
                if test(self, c)[0] != verdict:
                    flips.append(key)
                self.flip = None
        if flips:
            names = "; ".join(f"P({NAMES[a]} > {NAMES[b]}), {MODE_TEXT[m]} {metric}" for a, b, m, metric, _ in flips)
            evidence = [*evidence, f"one-seed check: ONE SEED FLIPS THIS VERDICT, through {names}"]
        else:
            evidence = [
                *evidence,
                f"one-seed check: no single seed flips this verdict ({len(checked)} paired comparisons checked)",
            ]
        return verdict, evidence, flips

    def listing(self, mode: str, metric: str, stat: str) -> str:
        """Every method's IQM and interval on one statistic."""
        return "; ".join(self.fmt(m, mode, metric, stat) for m in self.methods)

    def against(
        self, anchor: str, mode: str, metric: str, stat: str, anchor_better: bool
    ) -> tuple[list[bool], list[str]]:
        """``anchor`` compared with every other method: P(anchor > m), or P(m > anchor)."""
        checks, texts = [], []
        for m in self.methods:
            if m == anchor:
                continue
            ok, text = (
                self.better(anchor, m, mode, metric, stat)
                if anchor_better
                else self.better(m, anchor, mode, metric, stat)
            )
            checks.append(ok)
            texts.append(text)
        return checks, texts

    def has(self, *methods: str) -> bool:
        return all(m in self.methods for m in methods)

    def final_line(self, mode: str, metric: str) -> list[str]:
        """The final policies' exact values (reported beside the window), if computed for every seed."""
        if not all(self.a.has_score(self.t, m, mode, metric, "final_exact") for m in self.methods):
            return []
        return [f"reported, not judged -- {self.text('final_exact')}: " + self.listing(mode, metric, "final_exact")]


#: A curve claim's test: the track's judge and the criteria -> its verdict and evidence.
Test = Callable[[Judge, Criteria], Judgement]


@dataclass(frozen=True)
class Dominance:
    """``anchor`` against every other method on the return: each comparison is one check.

    :param anchor: the method compared with every other.
    :param mode: the execution mode.
    :param part: which part of the curve judges it (``early``, ``all``, ``final``).
    :param anchor_better: P(anchor > m) (else P(m > anchor)).
    :param marked: each comparison says ``(shown)`` / ``(not shown)``, and one shown comparison
        makes the claim partly reproduced (else at least half must be); under criteria with
        ``partly_needs_rl`` only the comparison with RL does.
    """

    anchor: str
    mode: str
    part: str
    anchor_better: bool = True
    marked: bool = False

    def __call__(self, j: Judge, c: Criteria) -> Judgement:
        stat = c.stat(self.part)
        checks, texts = j.against(self.anchor, self.mode, "mean_return", stat, self.anchor_better)
        if self.marked:
            texts = [t + (" (shown)" if ok else " (not shown)") for ok, t in zip(checks, texts, strict=True)]
        ev = [f"{j.text(stat)}, {MODE_TEXT[self.mode]} return: " + j.listing(self.mode, "mean_return", stat), *texts]
        if c.name != OLD and self.part == "final":
            ev += j.final_line(self.mode, "mean_return")
        if not self.marked:
            return majority_verdict(checks), ev
        if c.partly_needs_rl and self.anchor != "rl" and "rl" in j.methods:
            others = [m for m in j.methods if m != self.anchor]
            rl_shown = checks[others.index("rl")]
            verdict = REPRODUCED if all(checks) else (PARTLY if rl_shown else NOT)
            ev.append(
                f"criterion ({c.name}): partly reproduced only if the comparison with RL is shown -- "
                + ("it is" if rl_shown else "it is not")
            )
            return verdict, ev
        return any_verdict(checks), ev


@dataclass(frozen=True)
class Pair:
    """``a`` better than ``b`` on the RL-only return: one check.

    :param a: the method claimed better.
    :param b: the one it is compared with.
    :param stat: a part of the curve (``early``, ``all``, ``final``) or a statistic judged under every criteria.
    :param note: follows the statistic's name in the listing line.
    """

    a: str
    b: str
    stat: str
    note: str = ", RL-only return"

    def __call__(self, j: Judge, c: Criteria) -> Judgement:
        stat = c.stat(self.stat)
        ok, text = j.better(self.a, self.b, "rl_only", "mean_return", stat)
        return majority_verdict([ok]), [
            f"{j.text(stat)}{self.note}: " + j.listing("rl_only", "mean_return", stat),
            text,
        ]
