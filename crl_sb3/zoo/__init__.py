"""The RL Zoo with the CRL algorithms: ``python -m crl_sb3.zoo train --algo crl_dqn --env ReminiscenceTherapy-v0``.

Importing this package registers ``crl_dqn`` ([`CRLDQN`][crl_sb3.dqn.CRLDQN]), ``crl_qrdqn``
([`CRLQRDQN`][crl_sb3.dqn.crl_qrdqn.CRLQRDQN]) and ``qlearning`` ([`QLearning`][crl_sb3.qlearning.QLearning])
in the zoo's ``ALGOS``. Needs the ``zoo`` extra (``rl_zoo3``). See docs/zoo.md.
"""

try:
    import rl_zoo3  # noqa: F401  (checked first: it brings SB3 and sb3-contrib, which the algorithms need)
except ModuleNotFoundError as error:  # pragma: no cover - the zoo extra is in dev
    raise ModuleNotFoundError(
        f"crl_sb3.zoo needs the RL Zoo ({error}): pip install 'crl-sb3[zoo]'", name=error.name
    ) from error

from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, register

register()

__all__ = ["ZOO_ALGOS", "ZooConfigError", "register"]
