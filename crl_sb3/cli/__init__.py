"""The ``crl-sb3`` command line (also ``python -m crl_sb3``).

Commands, one module each (``crl_sb3/cli/<command>.py``: its ``add_parser`` and its ``handle``):

* ``simulate``: run the reference policies through the env (Monte Carlo) and print the
  paper's metrics beside the exact expected values (the quickstart's main job);
* ``reference``: exact reference values per persona, safety rule on and off;
* ``calibration``: a persona's calibration figures;
* ``discover``: the causal pipeline (data, PC, LiNGAM, CATE table, prior) into a review folder;
* ``override``: apply a clinician-overrides file to a saved prior;
* ``train``: train a method (rl, dag, crl_static, crl_dynamic) on the tabular or DQN backend;
* ``reproduce``: the paper's experiments end to end, from data to report (resumable);
* ``policy``: the policy table of a trained model (state -> action), as JSON;
* ``chat``: the policy as a dialogue agent, in the terminal or in a simulated session.

The package imports without torch and without the causal, deploy and reproduce extras: the
commands import what needs them when they run (``COMMAND_EXTRAS`` names the extra to install).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from crl_sb3._deprecated import moved
from crl_sb3.cli.parser import build_parser
from crl_sb3.deploy.dialogue import BackendError

__all__ = ["COMMAND_EXTRAS", "build_parser", "main"]

#: the extra that brings what each command imports beyond the core
COMMAND_EXTRAS = {
    "discover": "causal",
    "override": "causal",
    "train": "sb3,engine,causal",
    "reproduce": "reproduce",
    "policy": "deploy,engine",
    "chat": "deploy,engine",
    "calibration": "calibrate",
}

#: what Ctrl-C says before a command has said more (each command sets ``args.on_interrupt`` as it goes)
INTERRUPTED = {"train": "nothing was saved: rerun the command (a training run does not resume)"}


# the old cli.py's constants, now beside the commands that use them (deprecated)
__getattr__ = moved(
    __name__, {"crl_sb3.cli.train": ["PRIOR_KEYWORDS", "WORLD_MODEL_KEYWORDS"], "crl_sb3.cli.options": ["FORCE_HELP"]}
)


def _cut(message: str, limit: int = 2000) -> str:
    """Each line of ``message`` cut to ``limit`` characters (a value echoed back may be megabytes).

    :param message: the error message.
    :param limit: the most characters per line.
    """
    return "\n".join(
        line if len(line) <= limit else f"{line[: limit - 40]}... ({len(line):,} characters)"
        for line in message.split("\n")
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``crl-sb3``: every flag is checked as it is parsed, each error is one line on stderr.

    :param argv: the arguments (default ``sys.argv[1:]``).
    :return: the exit code: 0, 2 for a usage or input error, 3 when the chat backend fails, 130 on Ctrl-C.
    """
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:  # Ctrl-C (chat says its own): what was kept and how to go on, one line
        what = getattr(args, "on_interrupt", INTERRUPTED.get(args.command, "nothing was written"))
        print(f"crl-sb3: interrupted; {what}", file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:  # an optional dependency of this command is missing
        package = (exc.name or "a package").split(".")[0]
        extra = "ray" if package == "ray" else COMMAND_EXTRAS.get(args.command, "dev")
        print(
            f"crl-sb3: error: `crl-sb3 {args.command}` needs {package!r}, which is not installed: "
            f"pip install 'crl-sb3[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except (ValueError, FileNotFoundError) as exc:  # our errors are ValueError subclasses
        print(f"crl-sb3: error: {_cut(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the loaders did not anticipate (a file where a folder goes, permissions)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"crl-sb3: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        if not isinstance(exc, BackendError):
            raise
        print(f"crl-sb3: error: the chat backend failed: {exc} (the transcript so far is kept)", file=sys.stderr)
        return 3
