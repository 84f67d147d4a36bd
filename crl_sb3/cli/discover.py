"""``crl-sb3 discover``: the causal pipeline (data, PC, LiNGAM, CATE table, prior) into a review folder."""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from crl_sb3._outdir import BOOKKEEPING, check_output_dir, folder_lock
from crl_sb3.cli import arg_types
from crl_sb3.cli.options import add_force, add_persona, add_seed


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``discover``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("discover", help="causal pipeline: data, graphs, CATE table, prior, review folder")
    add_persona(p)
    p.add_argument("--out", default="results/discover", help="review folder")
    # the dataset is held in memory
    p.add_argument("--steps", type=arg_types.count(10_000_000), default=20_000, help="transitions to collect")
    add_seed(p)
    p.add_argument("--data", default=None, help="use this dataset (.parquet/.csv) instead of collecting")
    p.add_argument("--alpha", type=arg_types.open_probability, default=0.01, help="PC significance level")
    p.add_argument(
        "--min-count", type=arg_types.int_at_least(1), default=15, help="smallest CATE cell that gets an estimate"
    )
    p.add_argument(
        "--refute-simulations", type=arg_types.int_at_least(0), default=5, help="per refuter and action; 0 skips them"
    )
    p.add_argument("--graph", choices=("pc", "lingam"), default="pc", help="graph DoWhy identifies on")
    p.add_argument("--overrides", default=None, help="clinician overrides JSON applied to the prior")
    p.add_argument(
        "--jobs", type=arg_types.int_at_least(1), default=os.cpu_count() or 1, help="parallel jobs for the refuters"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_force(p)
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``discover``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    from crl_sb3.priors.discover import OUTPUTS, run_discovery  # the causal extra

    # the folder checked and locked before any work, as reproduce does (run_discovery checks it again and
    # takes the same lock for its final write: it shares this one): a second discover on it is refused now
    folder = check_output_dir(
        args.out, "discover", force=args.force, inputs=(args.data, args.overrides), outputs=OUTPUTS
    )
    created = not folder.root.exists()
    args.on_interrupt = (
        f"nothing was written to {args.out} (discover writes its files only at the end): rerun the command"
    )
    try:
        with folder_lock(folder.root, "discover", reentrant=True):
            summary = _run_discovery(args, run_discovery)
    except BaseException:
        if created:  # the folder the lock created, holding nothing but the lock: removed again
            _remove_if_only_bookkeeping(folder.root)
        raise
    print(f"review folder written to {args.out}: open {args.out}/report.md")
    for name, score in summary["scores"].items():
        print(f"  {name}: recall {score['recall']:.2f}, precision {score['precision']:.2f}, SHD {score['shd']}")
    print(f"  {summary['masked_cells']} masked CATE cells; timings (s): {summary['timings_s']}")
    return 0


def _remove_if_only_bookkeeping(root: Path) -> None:
    """Remove ``root`` if it holds nothing but crl-sb3's lock files (a run that created it and failed).

    :param root: the folder.
    """
    with contextlib.suppress(OSError):
        if all(e.name in BOOKKEEPING for e in root.iterdir()):
            for e in root.iterdir():
                e.unlink()
            root.rmdir()


def _run_discovery(args: argparse.Namespace, run_discovery: Callable[..., dict[str, Any]]) -> dict[str, Any]:
    """``run_discovery`` with the command's arguments."""
    return run_discovery(
        args.out,
        persona=args.persona,
        steps=args.steps,
        seed=args.seed,
        data=args.data,
        alpha=args.alpha,
        min_count=args.min_count,
        refute_simulations=args.refute_simulations,
        identify_with=args.graph,
        overrides=args.overrides,
        n_jobs=args.jobs,
        progress=not args.quiet,
        force=args.force,
    )
