"""Dyna-Q: Q-learning that also learns from a causal world model it refits on its own transitions.

The model side (the counts, the refit, the planning update) is
[`crl_sb3.causal.dyna_model`][]; [`DynaQ`][] is the learner.
"""

from crl_sb3.dyna.dyna_q import DynaQ

__all__ = ["DynaQ"]
