"""``crl-sb3 reproduce``: the paper's experiments end to end, from data to report (resumable)."""

from __future__ import annotations

import argparse
from pathlib import Path

from crl_sb3.cli import arg_types
from crl_sb3.cli.options import add_force


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``reproduce``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("reproduce", help="the paper's experiments end to end: data to report (resumable)")
    p.add_argument(
        "--config",
        default="quick",
        help="a YAML config, or a built-in one: 'quick' (minutes) or 'paper' (the full protocol)",
    )
    p.add_argument("--out", default=None, help="output folder (default results/<config name>); reruns resume")
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default=None,
        help="where DQN runs and the sweep run (default: the config's, local processes)",
    )
    p.add_argument(
        "--workers",
        type=arg_types.int_at_least(1),
        default=None,
        help="worker processes / Ray CPUs (default: the config's)",
    )
    p.add_argument(
        "--dqn-engine",
        choices=("batched", "sb3"),
        default=None,
        help="the DQN track on the batched engine (all runs in lockstep) or through SB3's DQN, one run per "
        "worker (the reference path); default: the config's dqn.engine (batched)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(p)
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``reproduce``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    # the reproduce extra (pydantic, yaml, and the sb3, causal and engine extras)
    from crl_sb3.reproduce.config import load_config
    from crl_sb3.reproduce.driver import reproduce

    cfg = load_config(args.config)  # every value checked before any work starts
    if args.dqn_engine is not None and cfg.dqn is not None:
        cfg = cfg.with_dqn_engine(args.dqn_engine)  # re-validated; the DQN units' fingerprint follows
    out = Path(args.out or f"results/{cfg.name}")
    args.on_interrupt = (
        f"the finished units are kept in {out}: rerun the same command to resume (the finished units are skipped)"
    )
    summary = reproduce(
        cfg, out, executor=args.executor, workers=args.workers, progress=not args.quiet, force=args.force
    )
    from crl_sb3.reproduce.scoreboard import scoreboard, smoke_size

    size = smoke_size(cfg)
    if size is not None:
        print(size.replace("**", ""))
    board = scoreboard(summary["claims"], cfg.tabular.seeds)  # the report's headline: the same function
    print(f"{cfg.name}: {board.headline} ({summary['timings_s']['total']:.0f} s)")
    print(f"every verdict ({board.total}: each claim per track and criteria):")
    for line in board.terminal():
        print(line)
    print(f"report:      {out / 'report.md'}")
    print(f"figures:     {out / 'figures'}/ (PNG and SVG)")
    print(f"statistics:  {out / 'stats'}/")
    if cfg.tensorboard:
        print(f"TensorBoard: tensorboard --logdir {out / 'tensorboard'}")
    return 0
