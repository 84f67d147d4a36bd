"""``crl-sb3 simulate``: the reference policies through the env (Monte Carlo), the paper's metrics
beside the exact expected values (the quickstart's main job)."""

from __future__ import annotations

import argparse
import json
import math

from crl_sb3.cli import arg_types
from crl_sb3.cli.options import add_persona, add_seed
from crl_sb3.envs.reference import (
    REFERENCE_POLICIES,
    dp_policy,
    easy_policy,
    random_policy,
    session_model,
    simulate,
    table_policy,
)
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import GiveChoiceRule


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``simulate``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("simulate", help="run the reference policies through the env")
    add_persona(p)
    p.add_argument("--episodes", type=arg_types.count(10_000_000), default=1000, help="episodes per policy")
    add_seed(p)
    p.add_argument("--no-rule", action="store_true", help="turn the GiveChoice safety rule off")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``simulate``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    model = session_model(args.persona, rule=not args.no_rule)
    solution = model.optimal()
    policies = {
        "random": (table_policy(random_policy()), model.evaluate(random_policy())),
        "easy": (table_policy(easy_policy()), model.evaluate(easy_policy())),
        "optimal": (dp_policy(solution), model.evaluate(model.policy_array(solution))),
    }
    rule = None if args.no_rule else GiveChoiceRule()
    rows = {}
    for name in REFERENCE_POLICIES:
        env = ReminiscenceTherapyEnv(persona=args.persona)
        policy, exact = policies[name]
        summary = simulate(env, policy, args.episodes, args.seed, rule).summary()
        summary["exact_return"] = exact.expected_return
        summary["exact_length"] = exact.expected_length
        rows[name] = summary
    if args.json:
        print(
            json.dumps(
                {"persona": args.persona, "rule": not args.no_rule, "seed": args.seed, "policies": rows}, indent=1
            )
        )
        return 0
    print(
        f"ReminiscenceTherapy-v0 | persona {args.persona} | GiveChoice rule {'off' if args.no_rule else 'on'} | "
        f"{args.episodes} episodes per policy, seed {args.seed}"
    )
    header = (
        f"{'policy':<8} {'mean return (±95%)':>20} {'exact':>8} {'>150':>6} {'<50':>6} "
        f"{'length':>7} {'exact':>6} {'>=40':>6} {'stops':>6}"
    )
    print(header)
    print("-" * len(header))
    for name, r in rows.items():
        half = 1.96 * r["std_return"] / math.sqrt(r["episodes"])
        print(
            f"{name:<8} {r['mean_return']:>11.1f} ± {half:<6.1f} {r['exact_return']:>8.1f} "
            f"{r['share_return_gt_150']:>6.1%} {r['share_return_lt_50']:>6.1%} {r['mean_length']:>7.1f} "
            f"{r['exact_length']:>6.1f} {r['share_length_ge_40']:>6.1%} {r['early_stop_rate']:>6.1%}"
        )
    print("\nrandom: uniform over actions 0-5; easy: always EasyPrompt; optimal: dynamic programming on the")
    print("augmented state (round, picture, streaks). 'exact' columns come from the tabular model.")
    return 0
