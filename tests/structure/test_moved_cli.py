"""The old import paths of the command line's constants and the two renamed modules still work, with a warning."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

MOVED = [
    # crl_sb3/cli.py became the crl_sb3/cli/ package: its constants live beside the commands that use them
    ("crl_sb3.cli", "PRIOR_KEYWORDS", "crl_sb3.cli.train"),
    ("crl_sb3.cli", "WORLD_MODEL_KEYWORDS", "crl_sb3.cli.train"),
    ("crl_sb3.cli", "FORCE_HELP", "crl_sb3.cli.options"),
    # deploy/session.py (a name envs/session.py also has) -> deploy/conversation.py
    *[
        ("crl_sb3.deploy.session", name, "crl_sb3.deploy.conversation")
        for name in (
            "INTERRUPTED",
            "SESSION_PREFIX",
            "TRANSCRIPT_FILES",
            "Transcript",
            "interactive_session",
            "new_session_folder",
            "simulate_session",
            "summarize",
            "to_markdown",
        )
    ],
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_the_old_path_still_works(old, name, new):
    assert_moved(old, name, new)


def test_the_cli_package_still_gives_what_the_old_module_did():
    from crl_sb3 import cli

    assert callable(cli.main) and callable(cli.build_parser) and "train" in cli.COMMAND_EXTRAS
    with pytest.raises(AttributeError, match="no attribute 'SIZE_BOUNDS'"):
        cli.SIZE_BOUNDS  # noqa: B018  (the bounds are in the flags' types now)
