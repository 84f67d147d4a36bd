"""The CRL algorithms as RL Zoo algorithms: the zoo's hyperparameters in, the CRL classes out.

The zoo builds a model with ``ALGOS[algo](env=env, seed=..., **hyperparameters)`` and loads one
with ``ALGOS[algo].load(path, ...)``. Its hyperparameter files hold plain YAML values, so the
classes here turn the two CRL arguments that are objects into objects before the real
constructor runs: ``prior`` (``"oracle"``, ``"discover"`` or the path of a ``prior.json``,
resolved with [`resolve_prior`][crl_sb3.harness.resolve_prior]) and ``rule`` (``"default"``,
``"auto"``, ``null`` or ``{k_neg: ..., k_conf: ...}``). They are thin subclasses: a model saved
through the zoo is a plain CRL model (SB3 saves no class name), so ``crl_sb3.CRLDQN.load`` reads
it too.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from crl_sb3.common.methods import METHODS
from crl_sb3.dqn.crl_dqn import CRLDQN
from crl_sb3.dqn.crl_qrdqn import CRLQRDQN
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.priors import resolve_prior
from crl_sb3.qlearning import QLearning

_Zoo = TypeVar("_Zoo", bound="ZooArguments")

#: the named priors (anything else given as a string must be a prior.json file)
PRIOR_NAMES = ("oracle", "discover")
#: ``rule: auto``, the constructors' default (passed on as it is)
AUTO = "auto"
#: the CRL keys of a hyperparameter file (the constructor's CRL arguments)
CRL_KEYS = ("method", "prior", "rule", "rl_epsilon", "horizon", "horizon_unit")


#: the longest echo of a value in a message (a longer one is cut, with its length)
ECHO_LIMIT = 80


class ZooConfigError(ValueError):
    """A hyperparameter (or command-line argument) of the zoo entry point that cannot be used."""


def echo(value: Any, limit: int = ECHO_LIMIT) -> str:
    """``repr(value)`` for a one-line message: control characters escaped, cut at ``limit`` characters.

    :param value: what to show (a 5 MB string shows as its first characters and its length).
    :param limit: the longest result.
    """
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if isinstance(value, str) and len(value) > limit:
        return f"{value[:limit]!r}... ({len(value):,} characters)"
    try:
        text = repr(value)
    except Exception:  # a user object whose repr fails still gets a message
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())  # one line
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"


def one_line(error: BaseException | str, limit: int = 300) -> str:
    """An error (or text) as one line of at most ``limit`` characters: its first line, ``Type: message``."""
    text = error if isinstance(error, str) else str(error)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    first = lines[0] if lines else ""
    if not isinstance(error, str):
        name = type(error).__name__
        first = f"{name}: {first}" if first and not isinstance(error, (ValueError, ZooConfigError)) else first or name
    return first if len(first) <= limit else f"{first[:limit]}... ({len(first):,} characters)"


def env_persona(env: Any) -> str:
    """The persona the zoo's training env was made with (``env_kwargs: {persona: ...}``), else ``"default"``.

    :param env: the env or VecEnv the zoo passes to the algorithm (``None``: ``"default"``).
    """
    if env is None or isinstance(env, str):
        return "default"
    try:  # a VecEnv (the zoo's) or a Gymnasium env
        spec = env.get_attr("spec")[0] if hasattr(env, "get_attr") else env.spec
    except (AttributeError, IndexError):
        return "default"
    persona = getattr(spec, "kwargs", {}).get("persona", "default") if spec is not None else "default"
    if not isinstance(persona, (str, os.PathLike)):
        raise ZooConfigError(
            f"hyperparameter 'prior': the env's persona is a {type(persona).__name__}, which a named prior "
            "cannot be computed for; give the prior as the path of a prior.json or as 18 action indices"
        )
    return os.fspath(persona)


def check_prior_spec(spec: str | os.PathLike[str]) -> str | Path:
    """A prior named by a string: one of [`PRIOR_NAMES`][], or the path of an existing file.

    :raises ZooConfigError: for anything else.
    """
    if isinstance(spec, str) and spec in PRIOR_NAMES:
        return spec
    if not os.path.isfile(spec):  # (False for a name too long to be a path)
        what = "file not found" if os.fspath(spec).endswith(".json") else "unknown prior"
        raise ZooConfigError(
            f"hyperparameter 'prior': {what}: {echo(spec)}. Give 'oracle', 'discover', the path of a "
            "prior.json (written by `crl-sb3 discover`), or a list of 18 action indices (0-5, -1 = none)"
        )
    return Path(spec)


def zoo_prior(spec: Any, persona: str, seed: int | None) -> Any:
    """The prior a hyperparameter file names, as the CRL constructors take it.

    :param spec: ``None``, ``"oracle"``, ``"discover"``, the path of a ``prior.json``, or anything
        the constructors take (a list of 18 action indices, ...), which is passed on as it is.
    :param persona: the persona ``"oracle"`` and ``"discover"`` are computed for.
    :param seed: the causal pipeline's seed (``"discover"``; ``None``: 0).
    :raises ZooConfigError: for a string that is neither a prior name nor an existing file, and
        an unreadable file.
    """
    if not isinstance(spec, (str, os.PathLike)):
        return spec  # the constructor validates lists, arrays and None
    named = check_prior_spec(spec)
    try:
        return resolve_prior(named, persona=persona, seed=0 if seed is None else seed)
    except ValueError as error:
        raise ZooConfigError(f"hyperparameter 'prior' {echo(spec)}: {one_line(error)}") from error


def zoo_rule(spec: Any) -> Any:
    """The safety rule a hyperparameter file names, as the CRL constructors take it.

    :param spec: ``"default"`` (the GiveChoice rule, k = 2 for both streaks), ``"auto"`` (the
        constructors' default: that rule on ``ReminiscenceTherapy-v0``, the env's own mask
        elsewhere), ``None`` (no rule), a mapping with ``k_neg`` / ``k_conf`` (a GiveChoice rule),
        or a rule object (passed on).
    :raises ZooConfigError: for another string, and a mapping the rule refuses.
    """
    if spec == "default":
        return DEFAULT_RULE
    if isinstance(spec, Mapping):
        try:
            return GiveChoiceRule(**spec)
        except (TypeError, ValueError) as error:
            raise ZooConfigError(f"hyperparameter 'rule': {error}") from error
    if isinstance(spec, str) and spec != AUTO:
        raise ZooConfigError(
            "hyperparameter 'rule' must be 'default', 'auto', null (no rule) or {k_neg: 2, k_conf: 2}, "
            f"got {echo(spec)}"
        )
    return spec  # "auto", None or a rule object: the constructor checks it


def check_method(method: Any) -> None:
    """Refuse an unknown ``method`` before the env is wrapped and the networks are built."""
    if method is not None and method not in METHODS:
        raise ZooConfigError(
            f"hyperparameter 'method': unknown method {echo(method)}; known methods are {list(METHODS)}"
        )


def _is_yaml_value(value: Any) -> bool:
    """Whether ``value`` can come from a hyperparameter file (as opposed to a Python object)."""
    return value is None or isinstance(value, (str, os.PathLike, int, float, list, tuple, Mapping))


class ZooArguments:
    """Goes in front of a CRL algorithm class: resolves ``prior`` and ``rule`` (see the module docstring).

    A key the file leaves out is left out here too: the constructor's default applies.
    """

    def __init__(self, policy: Any, env: Any = None, *args: Any, **kwargs: Any) -> None:
        if "method" in kwargs:
            check_method(kwargs["method"])
        if "rule" in kwargs:
            kwargs["rule"] = zoo_rule(kwargs["rule"])
        if isinstance(kwargs.get("prior"), (str, os.PathLike)):  # only a named prior needs the env's persona
            kwargs["prior"] = zoo_prior(kwargs["prior"], env_persona(env), kwargs.get("seed"))
        super().__init__(policy, env, *args, **kwargs)  # type: ignore[call-arg]

    @classmethod
    def load(cls: type[_Zoo], path: str | os.PathLike[str] | io.BufferedIOBase, *args: Any, **kwargs: Any) -> _Zoo:
        """The CRL class's ``load``, without the CRL keys of a hyperparameter file.

        The zoo passes the file's hyperparameters to ``load`` when it continues training (``train
        -i``): the saved model keeps its method, prior and rule (a warning says so when the file
        names another method). A prior that is a Python object (a callable, a model: not saved) is
        passed on, as to the CRL class's ``load``.

        :param path: the saved zip.
        :param args: the rest of the CRL class's ``load`` arguments (``env``, ``device``, ...), as there.
        :param kwargs: those arguments by name, and attributes to set on the loaded model (the CRL keys dropped).
        """
        given = {key: kwargs.pop(key) for key in CRL_KEYS if key in kwargs}
        if "prior" in given and not _is_yaml_value(given["prior"]):
            kwargs["prior"] = given.pop("prior")
        loaded: _Zoo = super().load(path, *args, **kwargs)  # type: ignore[misc]
        saved = getattr(loaded, "crl_method", None)
        if "method" in given and given["method"] != saved:
            warnings.warn(
                f"the loaded model was trained with method {saved!r}; it continues with it, not with the "
                f"hyperparameter method {given['method']!r}",
                UserWarning,
                stacklevel=2,
            )
        return loaded


class ZooCRLDQN(ZooArguments, CRLDQN):
    """[`CRLDQN`][crl_sb3.dqn.CRLDQN] for the RL Zoo (``--algo crl_dqn``)."""


class ZooCRLQRDQN(ZooArguments, CRLQRDQN):
    """[`CRLQRDQN`][crl_sb3.dqn.crl_qrdqn.CRLQRDQN] for the RL Zoo (``--algo crl_qrdqn``)."""


class ZooQLearning(ZooArguments, QLearning):
    """[`QLearning`][crl_sb3.qlearning.QLearning] for the RL Zoo (``--algo qlearning``, policy ``TabularPolicy``)."""


#: the zoo's names of the CRL algorithms
ZOO_ALGOS: dict[str, type[Any]] = {"crl_dqn": ZooCRLDQN, "crl_qrdqn": ZooCRLQRDQN, "qlearning": ZooQLearning}


def register() -> None:
    """Add [`ZOO_ALGOS`][] to the RL Zoo's ``ALGOS`` (the one dict its train, enjoy and experiment manager read)."""
    from rl_zoo3.utils import ALGOS

    ALGOS.update(ZOO_ALGOS)
