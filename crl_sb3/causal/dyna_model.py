"""Moved to ``crl_sb3.world_model.dyna_counts`` (this path is deprecated)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.world_model.dyna_counts",
    ["UNIFORM_GIVE_CHOICE", "DynaModel", "WorldModelSpec", "give_choice_outcome", "template"],
)
