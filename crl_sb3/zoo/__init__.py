"""The RL Zoo with the CRL algorithms: ``python -m crl_sb3.zoo train --algo crl_dqn --env ReminiscenceTherapy-v0``.

Importing this package registers ``crl_dqn`` ([`CRLDQN`][crl_sb3.dqn.CRLDQN]), ``crl_qrdqn``
([`CRLQRDQN`][crl_sb3.dqn.crl_qrdqn.CRLQRDQN]) and ``qlearning`` ([`QLearning`][crl_sb3.qlearning.QLearning])
in the zoo's ``ALGOS``. Needs the ``zoo`` extra (``rl_zoo3``). See docs/zoo.md.
"""

import sys


def _started_as_entry_point() -> bool:
    """Whether this import is ``python -m crl_sb3.zoo`` locating its ``__main__`` (``sys.argv[0]`` is ``-m`` then)."""
    argv = list(getattr(sys, "orig_argv", []))
    return sys.argv[:1] == ["-m"] and "-m" in argv and argv[argv.index("-m") + 1 :][:1] == ["crl_sb3.zoo"]


try:
    try:
        import rl_zoo3  # noqa: F401  (checked first: it brings SB3 and sb3-contrib, which the algorithms need)
    except ModuleNotFoundError as error:  # pragma: no cover - the zoo extra is in dev
        raise ModuleNotFoundError(
            f"crl_sb3.zoo needs the RL Zoo ({error}): pip install 'crl-sb3[zoo]'", name=error.name
        ) from error

    from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, register

    register()
except KeyboardInterrupt:  # Ctrl-C while `python -m crl_sb3.zoo` loads the zoo: one line, not a traceback
    if not _started_as_entry_point():
        raise
    print("python -m crl_sb3.zoo: interrupted while starting: nothing was written", file=sys.stderr)
    raise SystemExit(130) from None

__all__ = ["ZOO_ALGOS", "ZooConfigError", "register"]
