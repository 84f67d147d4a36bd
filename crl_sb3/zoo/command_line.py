"""The zoo's command line, read as the zoo will read it, and the checks of its arguments.

``--algo``, ``--env`` (and ``--gym-packages``), ``-params`` / ``--env-kwargs`` values (the zoo
evaluates them as Python), ``--seed``, ``-n``, ``-f`` and ``-tb``.
"""

from __future__ import annotations

import argparse
import importlib
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, echo, one_line
from crl_sb3.zoo.hints import did_you_mean
from crl_sb3.zoo.limits import MAX_SEED, MAX_TIMESTEPS


@dataclass
class ZooArgs:
    """The zoo arguments the checks read (the zoo parses them all again)."""

    command: str
    algo: str = "ppo"
    env: str = "CartPole-v1"
    conf_file: str | None = None
    hyperparams: dict[str, Any] | None = None
    env_kwargs: dict[str, Any] | None = None
    n_timesteps: int | None = None
    trained_agent: str = ""
    log_folder: str | None = None
    seed: int | None = None
    tensorboard_log: str = ""
    gym_packages: list[str] = field(default_factory=list)
    exp_id: int = 0
    load_best: bool = False
    load_checkpoint: int | None = None
    load_last_checkpoint: bool = False


def _int_or_none(text: str | None) -> int | None:
    """``int(text)``; ``None`` when it is not one (the zoo's own parser then names it)."""
    try:
        return None if text is None else int(text)
    except ValueError:
        return None


def python_values(option: str, items: Sequence[str] | None) -> dict[str, Any] | None:
    """``-params`` / ``--env-kwargs`` as the zoo reads them: ``key:value``, the value evaluated as Python.

    :param option: the option's name, for the message.
    :param items: the option's words (``None``: not given).
    :raises ZooConfigError: for a value that is not Python, naming the word and the quoting rule.
    """
    if items is None:
        return None
    from rl_zoo3 import utils

    values: dict[str, Any] = {}
    for item in items:
        key, _, text = item.partition(":")
        try:
            values[key] = eval(text, vars(utils).copy())  # what the zoo's StoreDict does
        except Exception as error:  # any error of evaluating user text is the user's
            raise ZooConfigError(
                f"{option} {echo(item)}: the zoo evaluates each value as Python and {echo(text)} is not one "
                f"({one_line(error)}); a string needs inner quotes, e.g. {key}:\"'{text}'\""
            ) from None
    return values


def parse_args(command: str, argv: Sequence[str]) -> ZooArgs:
    """The arguments of ``train`` or ``enjoy`` the checks need, read as the zoo will read them.

    :param command: ``"train"`` or ``"enjoy"``.
    :param argv: the zoo's arguments.
    :raises ZooConfigError: for a ``-params`` or ``--env-kwargs`` value that is not Python.
    """
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")  # the zoo's defaults
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-n", "--n-timesteps", default=None)
    parser.add_argument("--seed", default=None)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    parser.add_argument("--env-kwargs", nargs="+", default=None)
    if command == "train":
        parser.add_argument("-conf", "--conf-file", default=None)
        parser.add_argument("-params", "--hyperparams", nargs="+", default=None)
        parser.add_argument("-i", "--trained-agent", default="")
        parser.add_argument("-f", "--log-folder", default="logs")
        parser.add_argument("-tb", "--tensorboard-log", default="")
    else:
        parser.add_argument("-f", "--folder", dest="log_folder", default="rl-trained-agents")
        parser.add_argument("--exp-id", default="0")
        parser.add_argument("--load-best", action="store_true")
        parser.add_argument("--load-checkpoint", default=None)
        parser.add_argument("--load-last-checkpoint", action="store_true")
    known, _ = parser.parse_known_args(list(argv))
    args = ZooArgs(
        command,
        algo=known.algo,
        env=known.env,
        n_timesteps=_int_or_none(known.n_timesteps),
        seed=_int_or_none(known.seed),
        gym_packages=list(known.gym_packages),
        env_kwargs=python_values("--env-kwargs", known.env_kwargs),
        log_folder=known.log_folder,
    )
    if command == "train":
        args.conf_file = known.conf_file
        args.hyperparams = python_values("-params", known.hyperparams)
        args.trained_agent = known.trained_agent
        args.tensorboard_log = known.tensorboard_log
    else:
        args.exp_id = _int_or_none(known.exp_id) or 0
        args.load_best = known.load_best
        args.load_checkpoint = _int_or_none(known.load_checkpoint)
        args.load_last_checkpoint = known.load_last_checkpoint
    return args


def check_algo(algo: str) -> None:
    """Refuse an algorithm the zoo does not know, naming the close ones and the CRL ones."""
    from rl_zoo3.utils import ALGOS

    if algo in ALGOS:
        return
    hint = did_you_mean(algo, ALGOS, cutoff=0.5)
    raise ZooConfigError(
        f"unknown --algo {echo(algo)}.{hint} The CRL algorithms are {', '.join(ZOO_ALGOS)}; "
        f"the RL Zoo's are {', '.join(a for a in ALGOS if a not in ZOO_ALGOS)}"
    )


def check_env_id(env_id: str, gym_packages: Sequence[str]) -> None:
    """Import ``--gym-packages`` as the zoo does, and refuse an env id the registry does not have."""
    import gymnasium as gym

    for module in gym_packages:
        try:
            importlib.import_module(module)
        except Exception as error:  # a user module's import error, whatever it is
            raise ZooConfigError(f"--gym-packages {echo(module)} cannot be imported ({one_line(error)})") from None
    if env_id not in gym.envs.registry:
        hint = did_you_mean(env_id, gym.envs.registry)
        raise ZooConfigError(f"unknown --env {echo(env_id)}: no env of that id is registered.{hint}")


def check_seed(seed: int | None) -> None:
    """``--seed`` must fit NumPy's seeds (a negative one lets the zoo pick)."""
    if seed is not None and seed > MAX_SEED:
        raise ZooConfigError(f"--seed {seed}: seeds are 0 .. 2**32 - 1 = {MAX_SEED:,} (negative: a random one)")


def check_n_timesteps(n: int | None) -> None:
    """``-n`` (0 or less: the file's ``n_timesteps``) within [`MAX_TIMESTEPS`][]."""
    if n is not None and n > MAX_TIMESTEPS:
        raise ZooConfigError(f"-n {n:,}: at most {MAX_TIMESTEPS:,} timesteps (see docs/zoo.md)")


def _first_existing(path: Path) -> Path:
    for candidate in [path, *path.parents]:
        if candidate.exists():
            return candidate
    return Path(".")


def check_output_folder(option: str, folder: str) -> None:
    """A folder the zoo will create or write into: not a file, and writable."""
    path = Path(folder)
    existing = _first_existing(path)
    if not existing.is_dir():
        where = "is a file" if existing == path else f"is under {echo(os.fspath(existing))}, which is a file"
        raise ZooConfigError(f"{option} {echo(folder)} {where}: give a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ZooConfigError(f"{option} {echo(folder)}: {echo(os.fspath(existing))} is not writable")
