"""Moved to [`crl_sb3.deploy.conversation`][] (sessions and their transcripts); this path is deprecated."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.deploy.conversation")
