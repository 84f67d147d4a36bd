"""``python -m crl_sb3.zoo train|enjoy ...``: the RL Zoo's own train and enjoy, with the CRL
algorithms registered and the packaged hyperparameters as the default ``--conf-file``.

Every argument is the zoo's (``python -m crl_sb3.zoo train --help``). Before the zoo runs, the
entry point checks what it can name clearly: the algorithm, and a ``CRLCallback`` asked of an
algorithm without the router.
"""

from __future__ import annotations

import argparse
import difflib
import os
import sys
from collections.abc import Sequence
from typing import Any

from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, check_crl_hyperparameters, register
from crl_sb3.zoo.conf import callback_names, packaged_conf, yaml_entry

COMMANDS = ("train", "enjoy")
USAGE = (
    "usage: python -m crl_sb3.zoo {train,enjoy} [the RL Zoo's arguments]\n"
    f"  the CRL algorithms: --algo {' | '.join(ZOO_ALGOS)}; `python -m crl_sb3.zoo train --help` lists the rest"
)


def _peek(command: str, argv: Sequence[str]) -> argparse.Namespace:
    """The few zoo arguments the entry point reads (the zoo parses them all again)."""
    from rl_zoo3.utils import StoreDict

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")  # the zoo's default
    parser.add_argument("--env", default="CartPole-v1")
    if command == "train":
        parser.add_argument("-conf", "--conf-file", default=None)
        parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default=None)
    known, _ = parser.parse_known_args(list(argv))
    return known


def check_algo(algo: str) -> None:
    """Refuse an algorithm the zoo does not know, naming the close ones and the CRL ones."""
    from rl_zoo3.utils import ALGOS

    if algo in ALGOS:
        return
    close = difflib.get_close_matches(algo, list(ALGOS), n=1, cutoff=0.5)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ZooConfigError(
        f"unknown --algo {algo!r}.{hint} The CRL algorithms are {', '.join(ZOO_ALGOS)}; "
        f"the RL Zoo's are {', '.join(a for a in ALGOS if a not in ZOO_ALGOS)}"
    )


def check_callbacks(algo: str, entry: dict[str, Any]) -> None:
    """Refuse ``callback: crl_sb3.CRLCallback`` for an algorithm without the CRL router (plain DQN, ...)."""
    if algo in ZOO_ALGOS:
        return
    from rl_zoo3.utils import get_class_by_name

    from crl_sb3.common.callbacks import CRLCallback

    for name in callback_names(entry):
        try:
            cls = get_class_by_name(name)
        except (ImportError, AttributeError, ValueError):
            continue  # the zoo reports a callback it cannot import
        if isinstance(cls, type) and issubclass(cls, CRLCallback):
            raise ZooConfigError(
                f"callback {name} reads the CRL router, and --algo {algo} has none (it is the RL Zoo's plain "
                f"algorithm): train with --algo crl_dqn (or {', '.join(a for a in ZOO_ALGOS if a != 'crl_dqn')}), "
                "or drop the callback"
            )


def prepare_train(argv: Sequence[str]) -> list[str]:
    """The zoo's train arguments: ``argv`` plus the packaged ``--conf-file`` when none is given.

    The packaged file is used for a CRL algorithm (the zoo has none of its own), and for a zoo
    algorithm when it has an entry for the env (``dqn`` and ``qrdqn`` on ``ReminiscenceTherapy-v0``);
    otherwise the zoo's own file.

    :raises ZooConfigError: for an unknown algorithm, a missing YAML ``--conf-file``, a
        ``CRLCallback`` without the router, and the CRL hyperparameters that
        [`check_crl_hyperparameters`][crl_sb3.zoo.algos.check_crl_hyperparameters] refuses.
    """
    args = _peek("train", argv)
    check_algo(args.algo)
    out = list(argv)
    conf = args.conf_file
    packaged = packaged_conf(args.algo)
    if conf is None and packaged is not None and (args.algo in ZOO_ALGOS or yaml_entry(packaged, args.env)):
        conf = str(packaged)
        out += ["--conf-file", conf]
    if conf is not None and conf.endswith((".yml", ".yaml")):  # .py files and packages: left to the zoo
        if not os.path.isfile(conf):
            raise ZooConfigError(f"--conf-file {conf!r}: no such file")
        entry = yaml_entry(conf, args.env)
        if entry is not None:
            entry = {**entry, **(args.hyperparams or {})}
            check_callbacks(args.algo, entry)
            if args.algo in ZOO_ALGOS:  # before the zoo makes its log folder
                check_crl_hyperparameters(entry)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the zoo's train or enjoy with the CRL algorithms registered.

    :param argv: ``train`` or ``enjoy``, then the zoo's arguments (default: ``sys.argv[1:]``).
    :return: the exit status (2 for an error the entry point names).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"{USAGE}\npython -m crl_sb3.zoo: error: unknown command {command!r}", file=sys.stderr)
        return 2
    register()
    saved_argv = sys.argv
    try:
        if command == "train":
            rest = prepare_train(rest)
        else:
            check_algo(_peek(command, rest).algo)
        sys.argv = [f"python -m crl_sb3.zoo {command}", *rest]
        if command == "train":
            from rl_zoo3.train import train

            train()
        else:
            from rl_zoo3.enjoy import enjoy

            enjoy()
    except ZooConfigError as error:
        print(f"python -m crl_sb3.zoo {command}: error: {error}", file=sys.stderr)
        return 2
    finally:
        sys.argv = saved_argv
    return 0
