"""Weight schedules of the router: (w_RL, w_DAG) as a function of training progress."""

from __future__ import annotations

import math
from dataclasses import dataclass


def _check_pair(w_rl: float, w_dag: float, where: str) -> None:
    for name, w in (("w_rl", w_rl), ("w_dag", w_dag)):
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
            raise ValueError(f"{where}: {name} must be a finite number, got {w!r}")
        if w < 0:
            raise ValueError(f"{where}: {name} must be >= 0, got {w}")
    if w_rl + w_dag > 1 + 1e-12:
        raise ValueError(f"{where}: w_rl + w_dag must be <= 1 (the rest is the random branch), got {w_rl + w_dag}")


@dataclass(frozen=True)
class WeightSchedule:
    """Linear from ``start`` to ``end`` over training progress 0 -> 1 (static when equal).

    :param w_rl_start: w_RL at the start of training.
    :param w_dag_start: w_DAG at the start.
    :param w_rl_end: w_RL at the end (defaults to the start value).
    :param w_dag_end: w_DAG at the end (defaults to the start value).
    """

    w_rl_start: float
    w_dag_start: float
    w_rl_end: float | None = None
    w_dag_end: float | None = None

    def __post_init__(self) -> None:
        if self.w_rl_end is None:
            object.__setattr__(self, "w_rl_end", self.w_rl_start)
        if self.w_dag_end is None:
            object.__setattr__(self, "w_dag_end", self.w_dag_start)
        _check_pair(self.w_rl_start, self.w_dag_start, "schedule start")
        assert self.w_rl_end is not None and self.w_dag_end is not None
        _check_pair(self.w_rl_end, self.w_dag_end, "schedule end")

    @classmethod
    def static(cls, w_rl: float, w_dag: float) -> WeightSchedule:
        return cls(w_rl, w_dag)

    @property
    def is_static(self) -> bool:
        return self.w_rl_start == self.w_rl_end and self.w_dag_start == self.w_dag_end

    @property
    def needs_prior(self) -> bool:
        """Whether the DAG branch has weight at some progress (then routing needs a prior)."""
        return self.w_dag_start > 0 or bool(self.w_dag_end)

    def weights(self, progress: float) -> tuple[float, float]:
        """``(w_rl, w_dag)`` at training progress in [0, 1] (clipped)."""
        p = min(max(float(progress), 0.0), 1.0)
        assert self.w_rl_end is not None and self.w_dag_end is not None
        return (
            self.w_rl_start + p * (self.w_rl_end - self.w_rl_start),
            self.w_dag_start + p * (self.w_dag_end - self.w_dag_start),
        )
