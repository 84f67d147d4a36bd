"""``crl-sb3 policy``: the policy table of a trained model (state -> action), as JSON."""

from __future__ import annotations

import argparse
from pathlib import Path

from crl_sb3._outdir import check_output_file
from crl_sb3.cli.options import add_force, add_policy, is_kind, policy_table
from crl_sb3.envs.patient import make_patient


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``policy``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("policy", help="the policy table of a trained model (state -> action), as JSON")
    # --persona: the patient --policy train trains on (default: default); refused with a policy file
    add_policy(
        p, persona_default=None, persona_what="--policy train only: the patient it trains on (default: default); "
    )
    p.add_argument("--out", default="results/policy.json", help="the policy-table JSON to write")
    add_force(p, "an --out file")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``policy``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    check_output_file(args.out, _is_policy_table, args.force)  # before any training
    args.persona_given = args.persona is not None
    args.persona = args.persona or "default"
    if args.policy == "train":
        make_patient(args.persona)  # before the training
    args.on_interrupt = f"{args.out} was not written: rerun the command"
    table = policy_table(args)
    table.save(args.out)
    for state, action in table.actions.items():
        print(f"  {state:<11} -> {action}{'' if table.reachable[state] else '   (never reached)'}")
    print(f"policy table: {args.out}")
    return 0


def _is_policy_table(path: Path) -> bool:
    return is_kind(path, "a policy table")
