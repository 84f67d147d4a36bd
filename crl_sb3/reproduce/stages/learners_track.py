"""The other learners' tracks: every learner of ``learners`` after the first, tabular and DQN.

The primary learner's runs are the tabular and DQN stages'; this stage runs the others (by
default ``paper``, Algorithm 1's max over the robot actions) at the ``other_learners`` budget, as
the tracks ``tabular[<learner>]`` and ``dqn[<learner>]`` the claims are judged on too.
"""

from __future__ import annotations

from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.config.learners import learners_of, track_name
from crl_sb3.reproduce.stages.dqn_track import DQNStage, dqn_runs
from crl_sb3.reproduce.stages.protocol import Context, Results, TrackRuns
from crl_sb3.reproduce.stages.tabular_track import tabular_runs


class LearnersStage:
    """The second (and any further) learner's tabular and DQN tracks (with ``learners`` of two or more)."""

    name = "learners"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return len(learners_of(cfg)) > 1

    def run(self, ctx: Context, done: Results) -> dict[str, TrackRuns]:
        assert done.causal is not None
        cfg, prior = ctx.cfg, done.causal.prior
        out: dict[str, TrackRuns] = {}
        for learner in learners_of(cfg)[1:]:
            out[track_name("tabular", learner, cfg)] = tabular_runs(ctx.ws, prior, ctx.progress, ctx.log, learner)
            if DQNStage().enabled(cfg) and (cfg.other_learners is None or cfg.other_learners.dqn):
                out[track_name("dqn", learner, cfg)] = dqn_runs(
                    ctx.ws, prior, ctx.pool, ctx.workers, ctx.progress, ctx.log, learner
                )
        return out


__all__ = ["LearnersStage"]
