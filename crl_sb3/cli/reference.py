"""``crl-sb3 reference``: the exact reference values per persona, safety rule on and off."""

from __future__ import annotations

import argparse
import json

from crl_sb3.cli.options import add_persona
from crl_sb3.envs.patient import PERSONAS
from crl_sb3.envs.reference import reference_values


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``reference``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("reference", help="exact reference values, rule on and off")
    add_persona(p, ("all",))
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``reference``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    personas = PERSONAS if args.persona == "all" else (args.persona,)
    out = {p: [vars(v) for v in reference_values(p)] for p in personas}
    if args.json:
        print(json.dumps(out, indent=1, default=float))
        return 0
    print(f"{'persona':<9} {'rule':<4} {'policy':<8} {'E[return]':>10} {'E[length]':>10} {'P(stop)':>8}")
    for persona, values in out.items():
        for v in values:
            print(
                f"{persona:<9} {'on' if v['rule'] else 'off':<4} {v['policy']:<8} {v['expected_return']:>10.1f} "
                f"{v['expected_length']:>10.1f} {v['p_stop']:>8.1%}"
            )
    return 0
