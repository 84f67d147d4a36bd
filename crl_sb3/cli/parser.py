"""The ``crl-sb3`` argument parser, assembled from one module per command."""

from __future__ import annotations

import argparse
import re
import sys
from typing import NoReturn

from crl_sb3.cli import calibration, chat, discover, override, policy, reference, reproduce, simulate, train
from crl_sb3.version import __version__

PROG = "crl-sb3"

#: the commands, in the order ``--help`` lists them; each module has ``add_parser`` and ``handle``
COMMANDS = (simulate, reference, calibration, discover, override, train, reproduce, policy, chat)

# a value one of crl_sb3.cli.arg_types refused, as argparse words it
_OUT_OF_RANGE = re.compile(r"argument (--[\w-]+): (must be .*)", re.DOTALL)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's help with each flag's default, where there is one to show: not ``None`` (the flags
    whose default is decided later say what it is in their help), not an off switch."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class CommandParser(argparse.ArgumentParser):
    """The parser of one command: a flag value out of range is one line, ``crl-sb3: error: --flag must
    be ...`` (as every error the commands raise reads); argparse's other errors keep its wording."""

    def error(self, message: str) -> NoReturn:
        """Print the usage and the error, and exit with status 2.

        :param message: argparse's message.
        """
        refused = _OUT_OF_RANGE.fullmatch(message)
        if refused is None:
            super().error(message)
        self.print_usage(sys.stderr)
        self.exit(2, f"{PROG}: error: {refused[1]} {refused[2]}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Causal RL for reminiscence therapy.", formatter_class=HelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=CommandParser)
    for command in COMMANDS:
        command.add_parser(subparsers)
    for sub in subparsers.choices.values():
        sub.formatter_class = HelpFormatter
    return parser
