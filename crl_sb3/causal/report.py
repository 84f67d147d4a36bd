"""Moved to [`crl_sb3.causal.review`][] (the review folder's ``report.md``); this path is deprecated."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.causal.review",
    ["ACTION_TEXT", "VARIABLE_TEXT", "describe_state", "linear_section", "write_report"],
)
