"""``python -m crl_sb3.zoo train|enjoy ...``: the RL Zoo's own train and enjoy, with the CRL
algorithms registered and the packaged hyperparameters as the default ``--conf-file``.

Every argument is the zoo's (``python -m crl_sb3.zoo train --help``). Before the zoo runs, the
entry point checks the arguments, the hyperparameter file and the entry the zoo will read
([`crl_sb3.zoo.validate`][]): a mistake is one line, ``python -m crl_sb3.zoo: error: ...``, and
exit status 2, before anything is written. Ctrl-C in ``train`` exits with status 130 and one
line that says what was kept (the zoo saves the model trained so far) and how to continue.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, echo, register
from crl_sb3.zoo.validate import check_algo, parse_args, validate_enjoy, validate_train

COMMANDS = ("train", "enjoy")
PROG = "python -m crl_sb3.zoo"
USAGE = (
    f"usage: {PROG} {{train,enjoy}} [the RL Zoo's arguments]\n"
    f"  the CRL algorithms: --algo {' | '.join(ZOO_ALGOS)}; `{PROG} train --help` lists the rest"
)
#: the exit status of an interrupted run (128 + SIGINT, as a shell reports it)
INTERRUPTED = 130

__all__ = ["COMMANDS", "INTERRUPTED", "USAGE", "check_algo", "main", "prepare_train"]


def prepare_train(argv: Sequence[str]) -> list[str]:
    """The zoo's train arguments, checked: ``argv`` plus the packaged ``--conf-file`` when none is given.

    The packaged file is used for a CRL algorithm (the zoo has none of its own), and for a zoo
    algorithm when it has an entry for the env (``dqn`` and ``qrdqn`` on ``ReminiscenceTherapy-v0``);
    otherwise the zoo's own file.

    :param argv: the zoo's train arguments.
    :raises ZooConfigError: for any input [`validate_train`][crl_sb3.zoo.validate.validate_train] refuses.
    """
    return validate_train(argv)


def _run_folders(log_folder: str, algo: str) -> set[Path]:
    """The run folders under ``<log_folder>/<algo>/`` (the zoo makes one per run)."""
    try:
        return {p for p in (Path(log_folder) / algo).iterdir() if p.is_dir()}
    except OSError:
        return set()


def _saved_timesteps(path: Path) -> int | None:
    """The ``num_timesteps`` a saved model's zip records (``None``: not a complete saved model)."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            if "policy.pth" not in archive.namelist():
                return None
            value = json.loads(archive.read("data")).get("num_timesteps")
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, RuntimeError):
        return None
    return value if isinstance(value, int) else None


def what_was_kept(new_runs: set[Path], env_id: str, during_training: bool) -> str:
    """One line: what an interrupted ``train`` left on disk, and how to continue.

    :param new_runs: the run folders this run made (none: it was interrupted before the zoo made one).
    :param env_id: the ``--env`` (the model is ``<run>/<env>.zip``).
    :param during_training: whether the zoo's ``learn`` was interrupted (the zoo then saves the model).
    """
    if not new_runs:
        return "interrupted before training started: nothing was written"
    run = max(new_runs, key=lambda p: p.stat().st_mtime)
    name = env_id.replace("/", "-")
    model = run / f"{name}.zip"
    steps = _saved_timesteps(model) if model.is_file() else None
    if steps is not None:
        when = "" if during_training else " (interrupted again while the zoo saved the rest)"
        return (
            f"interrupted after {steps:,} timesteps: the model trained so far is saved in {model}{when}; continue "
            f"training with -i {model}"
        )
    checkpoints = sorted(run.glob("rl_model_*_steps.zip"), key=lambda p: p.stat().st_mtime)
    usable = [c for c in checkpoints if _saved_timesteps(c) is not None]
    broken = f"{model} is incomplete (interrupted while saving)" if model.exists() else "no model was saved"
    if usable:
        return f"interrupted: {broken}; the last checkpoint is {usable[-1]}: continue training with -i {usable[-1]}"
    if during_training or model.exists():
        return f"interrupted: {broken} in {run}; start the run again"
    return f"interrupted before training started: no model was saved ({run} holds the run's config only)"


@contextmanager
def _counting_interrupts() -> Iterator[list[int]]:
    """Count Ctrl-C (SIGINT) while the zoo runs; each still raises ``KeyboardInterrupt`` as Python's default does.

    The zoo's ``learn`` catches the first one and saves the model; the count is how the entry point
    knows that the run did not finish. The handler is installed only over Python's default one, in
    the main thread.
    """
    count = [0]

    def on_interrupt(signum: int, frame: Any) -> None:
        count[0] += 1
        raise KeyboardInterrupt

    try:
        previous = signal.getsignal(signal.SIGINT)
        installed = previous is signal.default_int_handler
        if installed:
            signal.signal(signal.SIGINT, on_interrupt)
    except ValueError:  # not the main thread
        installed = False
    try:
        yield count
    finally:
        if installed:
            signal.signal(signal.SIGINT, previous)


def _train(rest: list[str]) -> int:
    """Run the zoo's train; 130 with what was kept when interrupted."""
    from rl_zoo3.train import train

    args = parse_args("train", rest)
    log_folder = args.log_folder or "logs"
    before = _run_folders(log_folder, args.algo)
    with _counting_interrupts() as interrupts:
        try:
            train()
        except KeyboardInterrupt:
            new = _run_folders(log_folder, args.algo) - before
            print(f"{PROG}: {what_was_kept(new, args.env, during_training=False)}", file=sys.stderr)
            return INTERRUPTED
    if interrupts[0]:  # the zoo caught it in learn() and saved the model
        new = _run_folders(log_folder, args.algo) - before
        print(f"{PROG}: {what_was_kept(new, args.env, during_training=True)}", file=sys.stderr)
        return INTERRUPTED
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the zoo's train or enjoy with the CRL algorithms registered.

    :param argv: ``train`` or ``enjoy``, then the zoo's arguments (default: ``sys.argv[1:]``).
    :return: the exit status: 0, 2 for an error the entry point names, 130 when interrupted.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"{USAGE}\n{PROG}: error: unknown command {echo(command)}", file=sys.stderr)
        return 2
    try:
        register()
        if not any(a in ("-h", "--help") for a in rest):  # (help: the zoo's own)
            if command == "train":
                rest = validate_train(rest)
            else:
                validate_enjoy(rest)
        return _run_zoo(command, rest)
    except ZooConfigError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted before {command} started: nothing was written", file=sys.stderr)
        return INTERRUPTED


def _run_zoo(command: str, rest: list[str]) -> int:
    """The zoo's ``train`` or ``enjoy`` on ``rest`` (``sys.argv`` set for its parser)."""
    saved_argv = sys.argv
    sys.argv = [f"{PROG} {command}", *rest]
    try:
        if command == "train":
            return _train(rest)
        from rl_zoo3.enjoy import enjoy

        try:
            enjoy()  # (the zoo's enjoy loop catches Ctrl-C itself and prints its summary)
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted: enjoy writes nothing", file=sys.stderr)
            return INTERRUPTED
        return 0
    finally:
        sys.argv = saved_argv
