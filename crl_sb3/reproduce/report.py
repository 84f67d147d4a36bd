"""Moved: ``report.md`` is written by [`crl_sb3.reproduce.paper_report`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.reproduce.paper_report", ["BADGE", "scorecard", "write_report"])
