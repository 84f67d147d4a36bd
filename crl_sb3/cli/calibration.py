"""``crl-sb3 calibration``: a persona's calibration figures, as JSON."""

from __future__ import annotations

import argparse
import json

from crl_sb3.calibration import calibration_report
from crl_sb3.cli.options import add_persona
from crl_sb3.envs.patient import make_patient


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``calibration``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("calibration", help="calibration figures of a persona")
    add_persona(p)
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``calibration``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    report = calibration_report(make_patient(args.persona))
    print(json.dumps(report.as_dict(), indent=1, default=float))
    return 0
