"""The check of a trained agent (``train -i``, and the model ``enjoy`` loads): a readable SB3 zip
of the algorithm's kind."""

from __future__ import annotations

import os
import zipfile

from crl_sb3.zoo.algos import ZooConfigError, echo, one_line

#: a saved policy's module prefix -> (what the file holds, how to train it with the zoo)
SAVED_KINDS: tuple[tuple[str, str, str], ...] = (
    ("crl_sb3.qlearning", "a tabular QLearning model (a Q-table)", "qlearning"),
    ("stable_baselines3.dqn", "a DQN model", "crl_dqn or dqn"),
    ("sb3_contrib.qrdqn", "a QR-DQN model", "crl_qrdqn or qrdqn"),
    ("stable_baselines3.common.policies", "an actor-critic model (PPO, A2C, ...)", "ppo or a2c"),
)


def saved_policy_module(option: str, path: str) -> str | None:
    """The module of the policy a saved SB3 zip holds (``None``: not named in the file).

    :raises ZooConfigError: for a file that is not a readable SB3 zip.
    """
    import json

    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            data = json.loads(archive.read("data")) if "data" in names and "policy.pth" in names else None
    except zipfile.BadZipFile:
        raise ZooConfigError(f"{option} {echo(path)} is not a zip file (corrupt or truncated?)") from None
    except (OSError, ValueError, RuntimeError, EOFError) as error:  # unreadable, bad JSON, bad compression
        raise ZooConfigError(f"{option} {echo(path)} cannot be read as a saved model ({one_line(error)})") from None
    if data is None:
        raise ZooConfigError(
            f"{option} {echo(path)} is a zip but not a saved SB3 model (it has no 'data' and 'policy.pth')"
        )
    policy = data.get("policy_class") if isinstance(data, dict) else None
    module = policy.get("__module__") if isinstance(policy, dict) else None
    return module if isinstance(module, str) else None


def check_saved_model(option: str, algo: str, path: str) -> None:
    """A saved model the zoo loads with ``ALGOS[algo].load``: a readable SB3 zip of the algorithm's kind.

    :param option: how the file was given (``-i``, or the model enjoy found).
    :param algo: the ``--algo``.
    :param path: the zip.
    :raises ZooConfigError: for a missing, corrupt or foreign file, and a model of another kind.
    """
    from rl_zoo3.utils import ALGOS

    if os.path.isdir(path):
        raise ZooConfigError(f"{option} {echo(path)} is a folder, not a saved model (.zip)")
    if not path.endswith(".zip"):
        raise ZooConfigError(f"{option} {echo(path)}: the zoo continues from a saved model, a .zip file")
    if not os.path.isfile(path):
        raise ZooConfigError(f"{option} {echo(path)}: no such file")
    module = saved_policy_module(option, path)
    cls = ALGOS[algo]
    own = {p.__module__ for p in (getattr(cls, "policy_aliases", {}) or {}).values()}
    if module is None or not own or module in own:
        return
    for prefix, holds, algos in SAVED_KINDS:
        if module.startswith(prefix):
            raise ZooConfigError(
                f"{option} {echo(path)} holds {holds}, which --algo {algo} cannot load: use --algo {algos}"
            )
