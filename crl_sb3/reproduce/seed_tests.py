"""Robust statistics for small seed counts, beside the bootstrap interval of P(a > b).

A comparison "a beats b" is *shown* when the bootstrap interval of the probability of improvement lies
above 1/2 ([`crl_sb3.reproduce.stats.probability_of_improvement`][]). At 10 seeds that verdict can hang
on one seed (9 wins of 10 give [0.70, 1.00], shown; 8 of 10 give [0.50, 1.00], not), so each paired
comparison also reports:

- the exact **sign test** (``scipy.stats.binomtest`` on the wins among the untied seeds, two-sided)
  and the **Wilcoxon signed-rank** test (``scipy.stats.wilcoxon`` on the paired differences,
  two-sided) -- two-sided, as the 95% interval is;
- the **one-seed check**: does a single seed change the verdict? Each seed is left out (the
  leave-one-seed-out check) and, separately, its outcome is reversed (a win becomes a loss, a loss
  a win); the comparison is flagged when any of these changes "shown". Leaving out alone is not
  enough: dropping a winning seed from 9 of 10 leaves 8 of 9, still shown ([0.67, 1.00]), yet one
  seed going the other way (8 of 10) is not.

The paired P depends only on the seeds' outcomes (win, tie, loss), so a perturbed verdict depends only
on the three counts: it is computed once per count, on the outcomes in a canonical (sorted) order, and
the whole check is invariant to the order of the seeds. Everything is a function of the numbers; the
claims ([`crl_sb3.reproduce.claims`][]) print them and flag the claims whose verdict one seed flips.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from crl_sb3.reproduce import stats

#: the perturbations of the one-seed check, as the evidence names them: (name, d_wins, d_ties, d_losses)
PERTURBATIONS: tuple[tuple[str, int, int, int], ...] = (
    ("a winning seed left out", -1, 0, 0),
    ("a tied seed left out", 0, -1, 0),
    ("a losing seed left out", 0, 0, -1),
    ("one win reversed", -1, 0, 1),
    ("one loss reversed", 1, 0, -1),
)


@dataclass(frozen=True)
class SeedTests:
    """The robust statistics of one paired comparison of ``a`` against ``b`` (larger is better).

    :param seeds: the number of seed pairs.
    :param wins: seeds where ``a`` is better.
    :param ties: seeds where they are equal.
    :param losses: seeds where ``b`` is better.
    :param sign_p: two-sided exact sign-test p-value (1 when every seed ties).
    :param wilcoxon_p: two-sided Wilcoxon signed-rank p-value (1 when every seed ties).
    :param shown: the bootstrap verdict checked ("shown" when P's interval lies above 1/2).
    :param flipped_by: the perturbations of one seed that change ``shown`` (:data:`PERTURBATIONS`).
    """

    seeds: int
    wins: int
    ties: int
    losses: int
    sign_p: float
    wilcoxon_p: float
    shown: bool
    flipped_by: tuple[str, ...]

    @property
    def fragile(self) -> bool:
        """One seed changes the verdict."""
        return bool(self.flipped_by)

    def text(self) -> str:
        """The evidence line's addendum."""
        ties = f", {self.ties} ties" if self.ties else ""
        flips = f"one seed flips it ({', '.join(self.flipped_by)})" if self.fragile else "no single seed flips it"
        return (
            f"{self.wins}/{self.seeds} seeds better{ties}; sign test p = {self.sign_p:.3g}, "
            f"Wilcoxon p = {self.wilcoxon_p:.3g}; {flips}"
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "seeds": self.seeds,
            "wins": self.wins,
            "ties": self.ties,
            "losses": self.losses,
            "sign_p": self.sign_p,
            "wilcoxon_p": self.wilcoxon_p,
            "shown": self.shown,
            "one_seed_flips": self.fragile,
            "flipped_by": list(self.flipped_by),
        }


def _differences(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``x - y`` with infinities (never reached) ranked beyond every finite difference: equal infinities tie,
    one infinite score gives a difference larger in size than any finite one, with its sign."""
    with np.errstate(invalid="ignore"):
        d = x - y
    finite = np.isfinite(d)
    big = (np.abs(d[finite]).max() if finite.any() else 0.0) + 1.0
    d = np.where(np.isnan(d), 0.0, d)  # inf - inf: a tie
    return np.where(np.isinf(d), np.sign(d) * big, d)


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test of ``wins`` against ``losses`` (ties left out), ``scipy.stats.binomtest``."""
    from scipy.stats import binomtest

    n = wins + losses
    return 1.0 if n == 0 else float(binomtest(wins, n, 0.5).pvalue)


def wilcoxon_test(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of the paired differences (zeros left out), ``scipy.stats.wilcoxon``."""
    from scipy.stats import wilcoxon

    d = _differences(x, y)
    if not np.any(d != 0):
        return 1.0
    with warnings.catch_warnings():  # scipy warns that a few seeds are few: the p-value says so itself
        warnings.filterwarnings("ignore", "Sample size too small", UserWarning)
        return float(wilcoxon(d, zero_method="wilcox").pvalue)


@functools.lru_cache(maxsize=4096)
def _shown(wins: int, ties: int, losses: int, reps: int, confidence: float, seed: int) -> bool:
    """ "Shown" for seeds with these outcomes, in canonical order: the paired P of outcomes ``w`` in
    {0, 1/2, 1} against 1/2 is the mean of ``w``, as that of the scores they come from."""
    outcomes = np.repeat([0.0, 0.5, 1.0], [losses, ties, wins])
    if outcomes.size == 0:
        return False
    _, lo, _ = stats.probability_of_improvement(
        outcomes, np.full(outcomes.size, 0.5), reps=reps, confidence=confidence, seed=seed, paired=True
    )
    return lo > 0.5


def one_seed_flips(
    wins: int, ties: int, losses: int, shown: bool, reps: int, confidence: float, seed: int
) -> tuple[str, ...]:
    """The perturbations of one seed (:data:`PERTURBATIONS`) under which "shown" differs from ``shown``.

    :param wins: seeds won; ``ties``, ``losses`` likewise.
    :param shown: the verdict checked.
    :param reps: bootstrap replications; ``confidence`` and ``seed`` as the verdict's bootstrap.
    """
    out = []
    for name, dw, dt, dl in PERTURBATIONS:
        w, t, lo = wins + dw, ties + dt, losses + dl
        if min(w, t, lo) < 0 or w + t + lo == 0:
            continue
        if _shown(w, t, lo, reps, float(confidence), seed) != shown:
            out.append(name)
    return tuple(out)


def paired_tests(x: Any, y: Any, shown: bool, reps: int, confidence: float, seed: int) -> SeedTests:
    """Every robust statistic of the paired comparison of ``x`` against ``y`` (larger is better).

    :param x: ``(seeds,)`` scores of method a (+inf allowed: never reached, as the bootstrap ranks it).
    :param y: ``(seeds,)`` scores of method b, seed ``i`` paired with seed ``i`` of ``x``.
    :param shown: the bootstrap verdict on them.
    :param reps: bootstrap replications of the one-seed check; ``confidence`` and ``seed`` likewise.
    :raises ValueError: for unequal or empty samples.
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise ValueError(f"paired tests need two equal, non-empty 1-D samples, got shapes {a.shape} and {b.shape}")
    if np.isnan(a).any() or np.isnan(b).any():
        raise ValueError("paired tests: the scores contain NaN")
    wins, ties = int(np.sum(a > b)), int(np.sum(a == b))
    losses = a.size - wins - ties
    return SeedTests(
        a.size,
        wins,
        ties,
        losses,
        sign_test(wins, losses),
        wilcoxon_test(a, b),
        bool(shown),
        one_seed_flips(wins, ties, losses, bool(shown), reps, confidence, seed),
    )


#: the claims table's mark of a verdict one seed flips, and its legend
FLAG = " (one seed flips it)"
FLAG_LEGEND = (
    "A verdict marked *(one seed flips it)* changes when one seed is left out or goes the other way in one of "
    "its paired comparisons (the one-seed check); each claim's evidence gives the exact sign-test and Wilcoxon "
    "p-values of its paired comparisons."
)


def flag(claim: Any) -> str:
    """:data:`FLAG` for a claim whose verdict one seed flips (``claim.one_seed_flips``), else nothing."""
    return FLAG if getattr(claim, "one_seed_flips", None) else ""


__all__ = [
    "FLAG",
    "FLAG_LEGEND",
    "PERTURBATIONS",
    "SeedTests",
    "flag",
    "one_seed_flips",
    "paired_tests",
    "sign_test",
    "wilcoxon_test",
]
