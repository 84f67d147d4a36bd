"""Moved to [`crl_sb3.priors.discover_review`][] (the review folder's ``report.md``; this path is removed in 0.3.0)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.priors.discover_review",
    ["ACTION_TEXT", "VARIABLE_TEXT", "describe_state", "linear_section", "write_report"],
)
