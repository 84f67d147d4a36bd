"""The noise floor of a count table: the TV one expects from the counts' sampling noise alone."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crl_sb3.calibration.targets import PAPER_POOLED_TOTAL


@dataclass(frozen=True)
class NoiseFloor:
    """The TV one expects from the counts' sampling noise alone (a parametric bootstrap).

    :param n: counts per resample (the size of the target's sample).
    :param n_boot: resamples drawn.
    :param mean: mean TV of a resample to the distribution it was drawn from.
    :param q95: its 95th percentile: a model's TV to the counts can exceed the TV of the truth
        by this much from sampling noise alone (one time in 20).
    :param sd: the standard deviation of the resampled TVs.
    :param samples: the resampled TVs, shape ``(n_boot,)``.
    """

    n: int
    n_boot: int
    mean: float
    q95: float
    sd: float
    samples: np.ndarray = field(repr=False)

    def as_dict(self) -> dict[str, float | int]:
        """JSON-friendly figures (without the samples)."""
        return {"n": self.n, "n_boot": self.n_boot, "mean": self.mean, "q95": self.q95, "sd": self.sd}


def noise_floor(
    visitation: np.ndarray,
    n: int = PAPER_POOLED_TOTAL,
    n_boot: int = 2000,
    random_state: int | np.random.Generator = 0,
) -> NoiseFloor:
    """Parametric bootstrap of a count table: the TV of multinomial resamples to their source.

    Draws ``n_boot`` multinomial samples of ``n`` steps from ``visitation`` (a model's
    predicted unforced visitation, e.g. the best fit's) and measures the TV distance of each
    sample's empirical distribution to ``visitation``. If the model were the truth, the paper's
    counts would sit at such a TV from it: that is the floor below which a TV to the counts
    says nothing. In theory the mean is about [`expected_tv_normal`][] (the normal
    approximation of the binomial marginals).

    :param visitation: a distribution over the 18 states (normalized here).
    :param n: steps per resample (default: the pooled counts' 9,292).
    :param n_boot: resamples.
    :param random_state: a seed or a generator (a fixed seed makes the figure deterministic).
    """
    p = np.asarray(visitation, dtype=float)
    if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise ValueError("visitation must be a non-negative, non-empty 1-D distribution")
    if isinstance(n, bool) or int(n) != n or n < 1 or isinstance(n_boot, bool) or int(n_boot) != n_boot or n_boot < 2:
        raise ValueError(f"n must be >= 1 and n_boot >= 2 (integers), got {n!r}, {n_boot!r}")
    p = p / p.sum()
    rng = random_state if isinstance(random_state, np.random.Generator) else np.random.default_rng(random_state)
    counts = rng.multinomial(int(n), p, size=int(n_boot))
    tv = 0.5 * np.abs(counts / float(n) - p).sum(axis=1)
    tv.setflags(write=False)
    return NoiseFloor(
        n=int(n),
        n_boot=int(n_boot),
        mean=float(tv.mean()),
        q95=float(np.quantile(tv, 0.95)),
        sd=float(tv.std(ddof=1)),
        samples=tv,
    )


def expected_tv_normal(visitation: np.ndarray, n: int) -> float:
    """Expected TV of an ``n``-step multinomial sample to its source, normal approximation.

    Each count is binomial, ``E|X - np| ~ sqrt(2 n p (1 - p) / pi)``, so
    ``E[TV] ~ sum_i sqrt(p_i (1 - p_i) / (2 pi n))``.
    """
    p = np.asarray(visitation, dtype=float)
    p = p / p.sum()
    return float(np.sum(np.sqrt(p * (1.0 - p) / (2.0 * np.pi * n))))
