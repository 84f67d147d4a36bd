"""Dyna-Q: Q-learning that also learns from a causal world model it refits on its own transitions.

The model side (the counts, the refit, the planning update) is
[`crl_sb3.world_model.dyna_counts`][]; [`DynaQ`][] is the learner.
"""

from crl_sb3.dyna.dyna_q import DynaQ

__all__ = ["DynaQ"]
