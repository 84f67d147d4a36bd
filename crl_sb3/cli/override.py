"""``crl-sb3 override``: a clinician-overrides file applied to a saved prior or world model."""

from __future__ import annotations

import argparse
from pathlib import Path

from crl_sb3._outdir import check_output_file
from crl_sb3.cli.options import add_force, is_kind


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``override``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("override", help="apply clinician overrides to a prior or a world model")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--prior", help="prior.json to update")
    target.add_argument("--world-model", help="world_model.json to update (the discover folder's)")
    p.add_argument(
        "--overrides",
        required=True,
        help='JSON file such as {"NR_Neg_Yes": "Comfort"} (a prior) or '
        '{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.4, 0.6]}]} (a world model)',
    )
    p.add_argument("--out", default=None, help="write here instead of replacing the file")
    add_force(p, "an --out file")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``override``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    from crl_sb3.priors.causal_prior import CausalPrior  # the causal extra

    target = args.out or args.world_model or args.prior
    args.on_interrupt = f"{target} is unchanged (it is replaced in one atomic step): rerun the command"
    if args.world_model is not None:
        return _override_world_model(args)
    if args.out:  # a new file: never one crl-sb3 did not write (replacing --prior itself is the default)
        check_output_file(args.out, _is_prior, args.force)
    prior = CausalPrior.load(args.prior).with_overrides(args.overrides)
    prior.save(args.out or args.prior)
    changed = dict(prior.overrides)
    print(f"{len(changed)} override(s) applied, written to {args.out or args.prior}: {changed}")
    return 0


def _override_world_model(args: argparse.Namespace) -> int:
    """``override --world-model``: a clinician's conditional distributions into a ``world_model.json``."""
    from crl_sb3.world_model import CausalWorldModel

    if args.out:
        check_output_file(args.out, _is_world_model, args.force)
    model = CausalWorldModel.load(args.world_model)
    before = len(getattr(model, "overrides_", []))
    model.apply_overrides(args.overrides)
    model.save(args.out or args.world_model)
    changed = model.overrides_[before:]
    where = ", ".join(f"{o['variable']} when {o['when']}" for o in changed)
    print(f"{len(changed)} override(s) applied, written to {args.out or args.world_model}: {where}")
    return 0


def _is_prior(path: Path) -> bool:
    return is_kind(path, "a causal prior")


def _is_world_model(path: Path) -> bool:
    return is_kind(path, "a causal world model")
