"""Everything ``python -m crl_sb3.zoo`` checks before the RL Zoo runs, in one place.

The zoo reads its hyperparameter file, evaluates ``-params``, builds the env, the callbacks and
the model, and only then finds most mistakes, as a traceback (often after it made its log
folder). [`validate_train`][] and [`validate_enjoy`][] check the same inputs first, the way the
zoo will read them, and raise [`ZooConfigError`][crl_sb3.zoo.algos.ZooConfigError] with one line
that names the argument, the file, the entry and the key; the entry point prints it as
``python -m crl_sb3.zoo: error: ...`` and exits with status 2. Nothing is trained, written or
downloaded here; the env is made once (and closed) to know its spaces.

What is checked (docs/zoo.md has the table), each part in its own module of ``crl_sb3.zoo``:

* ``command_line``: ``--algo``, ``--env`` (and ``--gym-packages``), ``-params`` / ``--env-kwargs``
  values (the zoo evaluates them as Python), ``--seed``, ``-n``, ``-f``, ``-tb`` and ``-i``;
* ``conf_reader``, the hyperparameter file: a file (not a folder), UTF-8 text, YAML, no key given
  twice, a mapping with an entry for the env;
* ``hyperparameters``, the entry: every key is the zoo's or the algorithm's, the required ones are
  there, the sizes within the bounds of ``limits``, the numbers in their ranges, the callbacks and
  wrappers import;
* ``crl_keys``, the CRL keys (``--algo crl_dqn``, ``crl_qrdqn``, ``qlearning``): ``method``,
  ``prior`` (fitted to the env's spaces), ``rule``, ``rl_epsilon``, ``horizon``, ``horizon_unit``;
* ``saved_model``, a trained agent (``train -i``, and the model enjoy loads): a readable SB3 zip of
  the algorithm's kind.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, echo, one_line
from crl_sb3.zoo.command_line import (
    ZooArgs,
    check_algo,
    check_env_id,
    check_n_timesteps,
    check_output_folder,
    check_seed,
    parse_args,
)
from crl_sb3.zoo.conf import packaged_conf
from crl_sb3.zoo.conf_reader import check_py_conf, read_module_conf, read_yaml_conf, select_entry
from crl_sb3.zoo.crl_keys import check_crl_keys
from crl_sb3.zoo.hyperparameters import (
    Entry,
    check_classes,
    check_evaluated,
    check_keys,
    check_policy,
    check_sizes_and_numbers,
    env_kwargs_of,
    env_spaces,
)
from crl_sb3.zoo.limits import MAX_BATCH_SIZE, MAX_BUFFER_SIZE, MAX_N_ENVS, MAX_SEED, MAX_TIMESTEPS
from crl_sb3.zoo.saved_model import check_saved_model


def default_conf(args: ZooArgs) -> tuple[str, bool]:
    """The ``--conf-file`` the zoo reads, and whether it is the packaged one the entry point adds.

    The packaged file is used for a CRL algorithm (the zoo has none of its own), and for a zoo
    algorithm when it has an entry for the env; otherwise the zoo's own file.
    """
    if args.conf_file is not None:
        return args.conf_file, False
    packaged = packaged_conf(args.algo)
    if packaged is not None and (args.algo in ZOO_ALGOS or args.env in read_yaml_conf(str(packaged))):
        return str(packaged), True
    import rl_zoo3

    return str(Path(rl_zoo3.__file__).parent / "hyperparams" / f"{args.algo}.yml"), False


def read_entry(args: ZooArgs, conf: str) -> Entry | None:
    """The entry the zoo will train with (``None``: a ``.py`` file, which only the zoo runs)."""
    if conf.endswith((".yml", ".yaml")):
        content = read_yaml_conf(conf)
    elif conf.endswith(".py"):
        check_py_conf(conf)
        return None
    else:
        content = read_module_conf(conf)
    name, values = select_entry(content, args.env, conf)
    params = args.hyperparams or {}
    return Entry(args.algo, args.env, conf, name, {**values, **params}, set(params))


def check_entry(args: ZooArgs, entry: Entry) -> None:
    """Every check of a hyperparameter entry, in the order the zoo meets them."""
    from rl_zoo3.utils import ALGOS

    cls = ALGOS[args.algo]
    check_keys(entry, cls)
    check_sizes_and_numbers(entry)
    check_policy(entry, cls)
    check_evaluated(entry)
    check_classes(entry)
    observation_space, action_space, persona = env_spaces(args.env, env_kwargs_of(args, entry), entry)
    if args.algo in ZOO_ALGOS:
        check_crl_keys(entry, cls, observation_space, action_space, persona)


def validate_train(argv: Sequence[str]) -> list[str]:
    """Check ``train``'s arguments and hyperparameters; the zoo's arguments (the packaged ``--conf-file`` added).

    :param argv: the zoo's train arguments.
    :return: ``argv``, plus ``--conf-file <the packaged file>`` when that is the one to read.
    :raises ZooConfigError: for the first input the zoo cannot use (the module docstring lists them).
    """
    args = parse_args("train", argv)
    check_algo(args.algo)
    check_env_id(args.env, args.gym_packages)
    check_seed(args.seed)
    check_n_timesteps(args.n_timesteps)
    check_output_folder("-f", args.log_folder or "logs")
    if args.tensorboard_log:
        check_output_folder("-tb", args.tensorboard_log)
    if args.trained_agent:
        check_saved_model("-i", args.algo, args.trained_agent)
    conf, packaged = default_conf(args)
    entry = read_entry(args, conf)
    if entry is not None:
        check_entry(args, entry)
    return [*argv, "--conf-file", conf] if packaged else list(argv)


def validate_enjoy(argv: Sequence[str]) -> None:
    """Check ``enjoy``'s arguments: the algorithm, the env, the log folder and the model it holds.

    :param argv: the zoo's enjoy arguments.
    :raises ZooConfigError: for an unknown algorithm or env, a missing log folder or model, and a
        model that is corrupt or of another kind.
    """
    from huggingface_sb3 import EnvironmentName  # type: ignore[import-untyped]
    from rl_zoo3.utils import get_model_path

    args = parse_args("enjoy", argv)
    check_algo(args.algo)
    check_env_id(args.env, args.gym_packages)
    folder = args.log_folder or "rl-trained-agents"
    if "rl-trained-agents" in folder:
        return  # the zoo downloads a missing model from the Hugging Face hub there
    if not os.path.isdir(folder):
        raise ZooConfigError(
            f"-f {echo(folder)}: no such log folder (train first: python -m crl_sb3.zoo train --algo {args.algo} "
            f"--env {args.env} -f {folder})"
        )
    runs = os.path.join(folder, args.algo)
    if not os.path.isdir(runs):
        held = sorted(d for d in os.listdir(folder) if os.path.isdir(os.path.join(folder, d)))
        others = f" (it holds runs of: {', '.join(held)})" if held else ""
        raise ZooConfigError(f"-f {echo(folder)} has no --algo {args.algo} runs: no folder {echo(runs)}{others}")
    try:
        _, model_path, _ = get_model_path(
            args.exp_id,
            folder,
            args.algo,
            EnvironmentName(args.env),
            args.load_best,
            None if args.load_checkpoint is None else str(args.load_checkpoint),
            args.load_last_checkpoint,
        )
    except (AssertionError, ValueError) as error:
        raise ZooConfigError(f"-f {echo(folder)}: {one_line(str(error))}") from None
    check_saved_model("the model", args.algo, model_path)


# the public home of the checks: what callers import from here
__all__ = [
    "MAX_BATCH_SIZE",
    "MAX_BUFFER_SIZE",
    "MAX_N_ENVS",
    "MAX_SEED",
    "MAX_TIMESTEPS",
    "Entry",
    "ZooArgs",
    "check_algo",
    "check_entry",
    "default_conf",
    "parse_args",
    "read_entry",
    "validate_enjoy",
    "validate_train",
]
