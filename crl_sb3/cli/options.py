"""What several commands share: the ``--persona``, ``--seed``, ``--policy`` and ``--force`` flags, and
how a file is recognised as one the package wrote."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from crl_sb3._io import json_kind
from crl_sb3.cli import arg_types
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.engine import RunSpec, run
from crl_sb3.envs.patient import PERSONAS
from crl_sb3.priors import resolve_prior

#: ``--force`` of the commands that write a folder (docs/outputs.md)
FORCE_HELP = "write into a non-empty folder crl-sb3 did not write (its files are never deleted or overwritten)"


def add_force(parser: argparse.ArgumentParser, file: str | None = None) -> None:
    """``--force``: write where crl-sb3 did not write before.

    :param parser: the command's parser.
    :param file: the one file the command writes, as its help names it (``"an --out file"``);
        ``None``: the command writes a folder ([`FORCE_HELP`][]).
    """
    help_text = FORCE_HELP if file is None else f"replace {file} crl-sb3 did not write"
    parser.add_argument("--force", action="store_true", help=help_text)


def add_persona(
    parser: argparse.ArgumentParser, extra: tuple[str, ...] = (), default: str | None = "default", what: str = ""
) -> None:
    """``--persona``: a persona name or a transition-table file.

    :param parser: the command's parser.
    :param extra: names the command takes beside the personas (``"all"``).
    :param default: the default persona; ``None`` when the command decides.
    :param what: a prefix of the help text.
    """
    parser.add_argument(
        "--persona",
        default=default,
        help=f"{what}persona name ({', '.join(PERSONAS + extra)}) or a table file (.json/.npz)",
    )


def add_seed(parser: argparse.ArgumentParser) -> None:
    """``--seed``: the run's random seed.

    :param parser: the command's parser.
    """
    parser.add_argument("--seed", type=arg_types.seed, default=0, help="random seed")


def add_policy(
    parser: argparse.ArgumentParser, persona_default: str | None = "default", persona_what: str = ""
) -> None:
    """``--policy`` with the ``--persona`` and ``--seed`` its ``train`` uses.

    :param parser: the command's parser.
    :param persona_default: the default of ``--persona``.
    :param persona_what: a prefix of ``--persona``'s help.
    """
    parser.add_argument(
        "--policy",
        default="train",
        help="a policy-table JSON, a saved QLearning/CRLDQN .zip, or 'train' (CRL-Dynamic)",
    )
    add_persona(parser, default=persona_default, what=persona_what)
    add_seed(parser)


def policy_table(args: argparse.Namespace) -> PolicyTable:
    """``--policy``: a policy-table JSON, a saved QLearning/CRLDQN ``.zip``, or ``train`` (CRL-Dynamic
    on the compiled engine with the oracle prior, the paper's protocol).

    :param args: the command's arguments.
    :return: the policy table.
    """
    if args.policy != "train":
        if getattr(args, "persona_given", False):
            raise ValueError(
                f"--persona {args.persona} applies to --policy train (the patient it trains on); "
                f"--policy {args.policy} is used as it was saved: leave --persona out"
            )
        return PolicyTable.load(args.policy)
    print(
        f"training CRL-Dynamic on the engine (1,500 epochs, seed {args.seed}) for the policy table ...", file=sys.stderr
    )
    prior = resolve_prior("oracle", args.persona, args.seed)
    spec = RunSpec("crl_dynamic", seed=args.seed, prior=prior, persona=args.persona, eval_episodes=0)
    q = run([spec]).q_tables[0]
    return PolicyTable.from_q_table(
        q, source=f"crl_dynamic (engine, seed {args.seed})", method="crl_dynamic", patient=args.persona
    )


def is_kind(path: Path, kind: str) -> bool:
    """Whether ``path`` is one of the package's JSON files of ``kind`` (``"a causal prior"``, ...).

    :param path: the file.
    :param kind: what [`json_kind`][crl_sb3._io.json_kind] calls the file.
    """
    try:
        return json_kind(json.loads(path.read_text(encoding="utf-8"))) == kind
    except (OSError, ValueError):
        return False
