"""Everything ``python -m crl_sb3.zoo`` checks before the RL Zoo runs, in one place.

The zoo reads its hyperparameter file, evaluates ``-params``, builds the env, the callbacks and
the model, and only then finds most mistakes, as a traceback (often after it made its log
folder). [`validate_train`][] and [`validate_enjoy`][] check the same inputs first, the way the
zoo will read them, and raise [`ZooConfigError`][crl_sb3.zoo.algos.ZooConfigError] with one line
that names the argument, the file, the entry and the key; the entry point prints it as
``python -m crl_sb3.zoo: error: ...`` and exits with status 2. Nothing is trained, written or
downloaded here; the env is made once (and closed) to know its spaces.

What is checked (docs/zoo.md has the table):

* the command line: ``--algo``, ``--env`` (and ``--gym-packages``), ``-params`` / ``--env-kwargs``
  values (the zoo evaluates them as Python), ``--seed``, ``-n``, ``-f``, ``-tb`` and ``-i``;
* the hyperparameter file: a file (not a folder), UTF-8 text, YAML, no key given twice, a
  mapping with an entry for the env;
* the entry: every key is the zoo's or the algorithm's, the required ones are there, the sizes
  are within the bounds below, the numbers in their ranges, the callbacks and wrappers import;
* the CRL keys (``--algo crl_dqn``, ``crl_qrdqn``, ``qlearning``): ``method``, ``prior`` (fitted to
  the env's spaces), ``rule``, ``rl_epsilon``, ``horizon``, ``horizon_unit``;
* a trained agent (``train -i``, and the model enjoy loads): a readable SB3 zip of the algorithm's kind.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import importlib.util
import inspect
import math
import os
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from crl_sb3._checks import is_finite_number, is_int, is_number
from crl_sb3.zoo.algos import (
    PRIOR_NAMES,
    ZOO_ALGOS,
    ZooConfigError,
    echo,
    one_line,
    zoo_rule,
)
from crl_sb3.zoo.conf import packaged_conf

#: ``n_timesteps`` (the file's, and ``-n``): at most a billion steps (about two months of CRLDQN on
#: the RT env on one core); more is a typo, not a run
MAX_TIMESTEPS = 10**9
#: ``buffer_size``: at most ten million transitions (about 0.4 GB on the RT env, 0.6 GB on CartPole;
#: SB3 allocates the whole buffer when the model is built)
MAX_BUFFER_SIZE = 10**7
#: ``batch_size``: at most 100,000 samples per gradient step
MAX_BATCH_SIZE = 10**5
#: ``n_envs``: at most 256 parallel envs
MAX_N_ENVS = 256
#: ``--seed``: NumPy's seeds are 0 .. 2**32 - 1 (a negative seed: the zoo picks one)
MAX_SEED = 2**32 - 1

#: the keys the zoo reads itself (the rest go to the algorithm's constructor)
ZOO_KEYS = (
    "n_timesteps",
    "n_envs",
    "normalize",
    "monitor_kwargs",
    "env_kwargs",
    "frame_stack",
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "noise_type",
    "noise_std",
)
#: constructor arguments the zoo passes itself (a file that sets them makes the call fail)
ZOO_SETS = {
    "env": "--env",
    "seed": "--seed",
    "verbose": "--verbose",
    "device": "--device",
    "tensorboard_log": "-tb / --tensorboard-log",
}
#: keys whose value the zoo evaluates as Python when it is a string
EVALUATED_KEYS = ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs", "monitor_kwargs", "normalize")
#: the schedule keys of the zoo (a number, or ``lin_<initial value>``)
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "delta_std")
#: key -> (lowest, highest, whole number needed, a float with a whole value accepted)
INTEGER_BOUNDS: dict[str, tuple[int, int, bool]] = {
    "n_timesteps": (1, MAX_TIMESTEPS, True),  # the zoo takes int() of it: 2e4 is fine
    "buffer_size": (1, MAX_BUFFER_SIZE, False),
    "batch_size": (1, MAX_BATCH_SIZE, False),
    "n_envs": (1, MAX_N_ENVS, False),
    "learning_starts": (0, MAX_TIMESTEPS, True),
    "target_update_interval": (1, MAX_TIMESTEPS, True),
}
#: keys that are probabilities or discounts
UNIT_INTERVAL_KEYS = ("gamma", "tau", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
#: the CRL keys with a fixed set of keywords (besides ``method``, ``prior`` and ``rule``)
HORIZON_UNITS = ("timesteps", "episodes")
BOOTSTRAPS = ("forced", "max")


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


# -- the command line ---------------------------------------------------------------------------


def _did_you_mean(word: Any, choices: Iterable[str]) -> str:
    """`` Did you mean 'x'?`` for a close choice, else ``""``."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word[:200], list(choices), n=1, cutoff=0.6)
    return f" Did you mean {close[0]!r}?" if close else ""


def check_algo(algo: str) -> None:
    """Refuse an algorithm the zoo does not know, naming the close ones and the CRL ones."""
    from rl_zoo3.utils import ALGOS

    if algo in ALGOS:
        return
    close = difflib.get_close_matches(algo[:200], list(ALGOS), n=1, cutoff=0.5)
    hint = f" Did you mean {close[0]!r}?" if close else ""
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
        hint = _did_you_mean(env_id, gym.envs.registry)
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


# -- the hyperparameter file --------------------------------------------------------------------


class DuplicateKeyError(yaml.YAMLError):  # type: ignore[misc]
    """A YAML mapping with a key given twice (PyYAML keeps the last one silently)."""


class _UniqueKeyLoader(yaml.SafeLoader):  # type: ignore[misc]
    """PyYAML's safe loader (the zoo's ``yaml.safe_load``) that refuses a key given twice."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: the safe loader refuses it itself
                continue
            line = key_node.start_mark.line + 1
            if first is not None:
                raise DuplicateKeyError(f"key {echo(key)} is given twice (lines {first} and {line})")
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def read_yaml_conf(conf: str) -> dict[Any, Any]:
    """The content of a YAML hyperparameter file, as the zoo's ``yaml.safe_load`` reads it.

    :param conf: the ``--conf-file``.
    :raises ZooConfigError: for a missing file, a folder, an unreadable or binary file, text that
        is not UTF-8 or not YAML, a key given twice, and content that is not a mapping.
    """
    name = _conf_file_name(conf)
    try:
        raw = Path(conf).read_bytes()
    except OSError as error:
        raise ZooConfigError(f"{name} cannot be read ({error.strerror or error})") from None
    if b"\x00" in raw:
        raise ZooConfigError(f"{name} is a binary file (it holds NUL bytes), not YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ZooConfigError(
            f"{name} is not UTF-8 text (byte 0x{raw[error.start]:02x} at offset {error.start}): save it as UTF-8"
        ) from None
    try:
        content = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except DuplicateKeyError as error:
        raise ZooConfigError(f"{name}: {error}; the zoo would silently keep the last one") from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = error.problem or error.context or "unreadable"
        raise ZooConfigError(f"{name} is not valid YAML: {one_line(problem)}{at}") from None
    except yaml.YAMLError as error:
        raise ZooConfigError(f"{name} is not valid YAML: {one_line(error)}") from None
    if content is None:
        raise ZooConfigError(
            f"{name} is empty: it needs an entry per env id (ReminiscenceTherapy-v0: {{policy: MlpPolicy, "
            "n_timesteps: 20000, ...})"
        )
    if not isinstance(content, dict):
        raise ZooConfigError(
            f"{name} holds {_yaml_kind(content)}, not a mapping of env ids to hyperparameters "
            "(ReminiscenceTherapy-v0: {policy: MlpPolicy, n_timesteps: 20000, ...})"
        )
    return content


def _yaml_kind(value: Any) -> str:
    """``a list``, ``a string``, ``an int``, ...: what a YAML value is."""
    name = {list: "list", str: "string", bool: "boolean", int: "integer", float: "number"}.get(
        type(value), type(value).__name__
    )
    return f"an {name}" if name[0] in "aeiou" else f"a {name}"


def read_module_conf(conf: str) -> dict[Any, Any]:
    """The ``hyperparams`` of a ``--conf-file`` that names a Python module (the zoo imports it).

    :raises ZooConfigError: for a path that is not a hyperparameter file, a module that does not
        import, and one without a ``hyperparams`` mapping.
    """
    name = f"--conf-file {echo(conf)}"
    if os.path.exists(conf) or os.sep in conf:
        what = "a folder" if os.path.isdir(conf) else "not a .yml, .yaml or .py file"
        raise ZooConfigError(
            f"{name} is {what}: the zoo reads a YAML file (.yml, .yaml), a Python file (.py) or a Python "
            "module (a dotted name) that defines `hyperparams`"
        )
    try:
        module = importlib.import_module(conf)
    except Exception as error:  # a user module's import error, whatever it is
        raise ZooConfigError(
            f"{name}: no such file, and not an importable Python module ({one_line(error)}); a YAML file "
            "needs the .yml or .yaml suffix"
        ) from None
    content = getattr(module, "hyperparams", None)
    if not isinstance(content, dict):
        raise ZooConfigError(f"{name}: the module {conf} has no `hyperparams` dict")
    return content


def _conf_file_name(conf: str) -> str:
    """``--conf-file <conf>`` as messages show it, once the file is known to exist and not be a folder."""
    name = f"--conf-file {echo(conf)}"
    if os.path.isdir(conf):
        raise ZooConfigError(f"{name} is a folder, not a hyperparameter file")
    if not os.path.isfile(conf):
        raise ZooConfigError(f"{name}: no such file")
    return name


def check_py_conf(conf: str) -> None:
    """A ``.py`` ``--conf-file`` (the zoo ``exec``-s it, so it is not run here): a file of UTF-8 Python."""
    name = _conf_file_name(conf)
    try:
        compile(Path(conf).read_bytes().decode("utf-8"), conf, "exec")
    except UnicodeDecodeError:
        raise ZooConfigError(f"{name} is not UTF-8 text: save it as UTF-8") from None
    except (SyntaxError, ValueError) as error:
        raise ZooConfigError(f"{name} is not valid Python ({one_line(error)})") from None
    except OSError as error:
        raise ZooConfigError(f"{name} cannot be read ({error.strerror or error})") from None


def select_entry(content: Mapping[Any, Any], env_id: str, conf: str) -> tuple[str, dict[str, Any]]:
    """The entry the zoo takes for ``env_id``: the env's, ``atari`` for an Atari env, else ``default``.

    :return: the entry's name and the entry.
    :raises ZooConfigError: when the file has none, listing the entries it has; for an entry that is
        not a mapping of string keys.
    """
    from rl_zoo3.exp_manager import ExperimentManager

    if env_id in content:
        name = env_id
    elif "atari" in content and ExperimentManager.is_atari(env_id):
        name = "atari"
    elif "default" in content:
        name = "default"
    else:
        entries = ", ".join(echo(str(k), 40) for k in list(content)[:20]) + (", ..." if len(content) > 20 else "")
        hint = _did_you_mean(env_id, [k for k in content if isinstance(k, str)])
        raise ZooConfigError(
            f"--conf-file {echo(conf)} has no entry for --env {echo(env_id)} (nor a 'default' one).{hint} "
            f"Its entries: {entries}"
        )
    entry = content[name]
    if not isinstance(entry, dict):
        raise ZooConfigError(
            f"--conf-file {echo(conf)}: entry {echo(name)} is {_yaml_kind(entry)} ({echo(entry)}), not a mapping of "
            "hyperparameters"
        )
    for key in entry:
        if not isinstance(key, str):
            raise ZooConfigError(
                f"--conf-file {echo(conf)}: entry {echo(name)} has the key {echo(key)}: keys are names"
            )
    return name, entry


# -- the entry ----------------------------------------------------------------------------------


def constructor_keys(cls: type) -> list[str] | None:
    """The keyword arguments ``cls(...)`` takes, following ``**kwargs`` up the MRO (``None``: any)."""
    names: list[str] = []
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if klass is object:
            return None
        try:
            parameters = inspect.signature(init).parameters.values()
        except (TypeError, ValueError):
            return None
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        names += [p.name for p in parameters if p.kind in kinds and p.name != "self" and p.name not in names]
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
            return names
    return None


@dataclass
class Entry:
    """A hyperparameter entry with ``-params`` applied, and where each key comes from (for the messages)."""

    algo: str
    env_id: str
    conf: str
    name: str
    values: dict[str, Any]
    from_params: set[str]

    def where(self, key: str) -> str:
        """``hyperparameter 'key' (-params)`` or ``hyperparameter 'key' (file, entry name)``."""
        source = "-params" if key in self.from_params else f"{_cut(self.conf)}, entry {_cut(self.name)}"
        return f"hyperparameter {echo(key)} ({source})"

    def error(self, key: str, message: str) -> ZooConfigError:
        """A ``ZooConfigError`` about ``key``."""
        return ZooConfigError(f"{self.where(key)} {message}")


def _cut(text: str, limit: int = 120) -> str:
    """``text`` (a file or entry name, shown as it is) cut at ``limit`` characters."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"


def _class_name(cls: type) -> str:
    """The CRL class behind a zoo class (``ZooCRLDQN`` -> ``CRLDQN``), else the class's name."""
    return next((k.__name__ for k in cls.__mro__ if not k.__name__.startswith("Zoo")), cls.__name__)


def _is_plain(value: Any) -> bool:
    """Whether ``value`` is what a YAML file or a ``-params`` literal gives (not a Python object)."""
    return value is None or isinstance(value, (bool, int, float, str, list, tuple, dict))


def _yaml_number_hint(value: Any) -> str:
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return ""
        return " (YAML reads a number like 1e5 without a dot as text: write 100000, 1.0e+5 or !!float 1e5)"
    return ""


def check_keys(entry: Entry, cls: type) -> None:
    """Every key is the zoo's or an argument of the algorithm; the required ones are there."""
    accepted = constructor_keys(cls)
    for key in entry.values:
        if key in ZOO_SETS:
            raise entry.error(key, f"is set by the zoo from {ZOO_SETS[key]}: drop it from the hyperparameters")
    if accepted is not None:
        known = [*ZOO_KEYS, *(k for k in accepted if k not in ZOO_SETS and k != "policy" and not k.startswith("_"))]
        for key in entry.values:
            if key not in known and key != "policy":
                hint = _did_you_mean(key, known)
                raise entry.error(
                    key,
                    f"is not a key of --algo {entry.algo} ({_class_name(cls)}) nor of the zoo.{hint} "
                    f"The keys: policy, {', '.join(known)}",
                )
    for key in ("policy", "n_timesteps"):
        if key not in entry.values:
            raise ZooConfigError(
                f"--conf-file {echo(entry.conf)}: entry {echo(entry.name)} has no {key!r} (the zoo needs it)"
            )


def check_sizes_and_numbers(entry: Entry) -> None:
    """The sizes within their bounds, the numbers in their ranges (documented in docs/zoo.md)."""
    values = entry.values
    for key, (low, high, float_ok) in INTEGER_BOUNDS.items():
        if key not in values or not _is_plain(values[key]):
            continue
        value = values[key]
        whole = is_int(value) or (float_ok and isinstance(value, float) and value.is_integer())
        if not whole or not low <= value <= high:
            kind = "a whole number" if float_ok else "an integer"
            raise entry.error(
                key, f"must be {kind} from {low:,} to {high:,}, got {echo(value)}{_yaml_number_hint(value)}"
            )
    for key in UNIT_INTERVAL_KEYS:
        if key in values and _is_plain(values[key]):
            value = values[key]
            if not is_number(value) or not 0.0 <= value <= 1.0:
                raise entry.error(key, f"must be a number in [0, 1], got {echo(value)}{_yaml_number_hint(value)}")
    for key in SCHEDULE_KEYS:
        if key in values and _is_plain(values[key]):
            check_schedule(entry, key, values[key])


def check_schedule(entry: Entry, key: str, value: Any) -> None:
    """A zoo schedule key: a positive number, or ``lin_<initial value>`` (a linear schedule to 0)."""
    if isinstance(value, str):
        _, sep, initial = value.partition("_")
        try:
            start = float(initial) if sep and "_" not in initial else math.nan
        except ValueError:
            start = math.nan
        if not math.isfinite(start):
            raise entry.error(key, f"must be a number or 'lin_<initial value>' (e.g. lin_0.001), got {echo(value)}")
        value = start
    if not is_finite_number(value) or (key == "learning_rate" and value <= 0):
        raise entry.error(key, f"must be a positive number or 'lin_<initial value>', got {echo(value)}")
    if key == "learning_rate" and entry.algo == "qlearning" and value > 1:
        raise entry.error(key, f"must be in (0, 1] for qlearning (the TD step size alpha), got {echo(value)}")


def check_policy(entry: Entry, cls: type) -> None:
    """``policy``: one of the algorithm's policy names, or an importable ``module.Class``."""
    policy = entry.values["policy"]
    aliases = list(getattr(cls, "policy_aliases", {}) or {})
    if isinstance(policy, str) and "." in policy:
        _import_class(entry, "policy", policy)
    elif isinstance(policy, str):
        if aliases and policy not in aliases:
            hint = _did_you_mean(policy, aliases)
            raise entry.error(
                "policy", f"unknown policy {echo(policy)} for --algo {entry.algo}.{hint} Known: {', '.join(aliases)}"
            )
    elif _is_plain(policy):
        raise entry.error("policy", f"must be a policy name ({', '.join(aliases)}) or module.Class, got {echo(policy)}")


def _import_class(entry: Entry, key: str, name: Any) -> Any:
    from rl_zoo3.utils import get_class_by_name

    if not isinstance(name, str) or "." not in name:
        raise entry.error(key, f"must name a class as module.Class, got {echo(name)}")
    try:
        return get_class_by_name(name)
    except Exception as error:  # a user module's import error, whatever it is
        raise entry.error(key, f"{echo(name)} cannot be imported ({one_line(error)})") from None


def _named_items(entry: Entry, key: str) -> list[tuple[Any, dict[str, Any]]]:
    """The zoo's forms of ``callback`` / ``env_wrapper``: a name, ``{name: kwargs}``, or a list of them."""
    value = entry.values.get(key)
    items = value if isinstance(value, list) else [] if value is None else [value]
    out: list[tuple[Any, dict[str, Any]]] = []
    for item in items:
        if isinstance(item, dict):
            if len(item) != 1:
                raise entry.error(key, f"{echo(item)}: give one {{module.Class: {{keyword: value}}}} per item")
            [(name, kwargs)] = item.items()
            if not isinstance(kwargs, dict):
                raise entry.error(key, f"{echo(name)}: its keyword arguments must be a mapping, got {echo(kwargs)}")
            out.append((name, kwargs))
        else:
            out.append((item, {}))
    return out


def check_classes(entry: Entry) -> None:
    """``callback``, ``env_wrapper``, ``vec_env_wrapper``: each imports; each callback is built (as the zoo will)."""
    from stable_baselines3.common.callbacks import BaseCallback

    for key in ("env_wrapper", "vec_env_wrapper"):
        for name, _ in _named_items(entry, key):
            if isinstance(name, str) or _is_plain(name):
                _import_class(entry, key, name)
    for name, kwargs in _named_items(entry, "callback"):
        if isinstance(name, BaseCallback):
            continue
        cls = _import_class(entry, "callback", name)
        if not (isinstance(cls, type) and issubclass(cls, BaseCallback)):
            raise entry.error("callback", f"{echo(name)} is not an SB3 callback class (a BaseCallback)")
        try:
            cls(**kwargs)
        except Exception as error:  # a user callback's constructor, whatever it raises
            raise entry.error("callback", f"{echo(name)}({echo(kwargs)}) fails: {one_line(error)}") from None
    check_crl_callback(entry)


def check_crl_callback(entry: Entry) -> None:
    """Refuse ``callback: crl_sb3.CRLCallback`` for an algorithm without the CRL router (plain DQN, ...)."""
    if entry.algo in ZOO_ALGOS:
        return
    from rl_zoo3.utils import get_class_by_name

    from crl_sb3.common.callbacks import CRLCallback

    for name, _ in _named_items(entry, "callback"):
        try:
            cls = get_class_by_name(name) if isinstance(name, str) else type(name)
        except (ImportError, AttributeError, ValueError):
            continue
        if isinstance(cls, type) and issubclass(cls, CRLCallback):
            raise ZooConfigError(
                f"callback {name} reads the CRL router, and --algo {entry.algo} has none (it is the RL Zoo's plain "
                f"algorithm): train with --algo crl_dqn (or {', '.join(a for a in ZOO_ALGOS if a != 'crl_dqn')}), "
                "or drop the callback"
            )


def check_evaluated(entry: Entry) -> None:
    """The keys the zoo evaluates as Python when they are strings (``policy_kwargs: "dict(...)"``, ...)."""
    from rl_zoo3 import exp_manager

    for key in EVALUATED_KEYS:
        value = entry.values.get(key)
        if not isinstance(value, str):
            continue
        try:
            result = eval(value, vars(exp_manager).copy())  # as the zoo does, in its module's names
        except Exception as error:  # any error of evaluating user text is the user's
            raise entry.error(
                key, f"{echo(value)} is not a Python expression the zoo can evaluate ({one_line(error)})"
            ) from None
        if key.endswith("kwargs") and not isinstance(result, dict):
            raise entry.error(key, f"must give a dict, {echo(value)} gives a {type(result).__name__}")


def env_kwargs_of(args: ZooArgs, entry: Entry) -> dict[str, Any]:
    """The env's keyword arguments as the zoo picks them: ``--env-kwargs``, else the entry's ``env_kwargs``."""
    if args.env_kwargs:
        return args.env_kwargs
    kwargs = entry.values.get("env_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise entry.error("env_kwargs", f"must be a mapping of the env's keyword arguments, got {echo(kwargs)}")
    return kwargs


def env_spaces(env_id: str, env_kwargs: Mapping[str, Any], entry: Entry | None) -> tuple[Any, Any, str]:
    """Make the env once (with the entry's ``env_wrapper``) for its spaces and persona, and close it.

    :return: the observation space, the action space, and the persona (``"default"`` unless given).
    :raises ZooConfigError: when the env or a wrapper cannot be made.
    """
    import gymnasium as gym

    try:
        env = gym.make(env_id, **env_kwargs)
    except Exception as error:  # the env's constructor, whatever it raises
        given = f" with --env-kwargs {echo(dict(env_kwargs))}" if env_kwargs else ""
        raise ZooConfigError(f"--env {echo(env_id)} cannot be made{given}: {one_line(error)}") from None
    try:
        if entry is not None and entry.values.get("env_wrapper") is not None:
            from rl_zoo3.utils import get_wrapper_class

            try:
                wrap = get_wrapper_class(dict(entry.values))
                env = wrap(env) if wrap is not None else env
            except Exception as error:  # a user wrapper, whatever it raises
                raise entry.error("env_wrapper", f"cannot wrap --env {env_id}: {one_line(error)}") from None
        return env.observation_space, env.action_space, str(env_kwargs.get("persona", "default"))
    finally:
        env.close()


def check_crl_keys(entry: Entry, cls: type, observation_space: Any, action_space: Any, persona: str) -> None:
    """The CRL keys: ``method``, ``prior`` (fitted to the env), ``rule``, ``rl_epsilon``, ``horizon``, ``horizon_unit``.

    :param entry: the entry.
    :param cls: the zoo's CRL class.
    :param observation_space: the env's (wrapped) observation space.
    :param action_space: the env's action space.
    :param persona: the persona the env is made with (for a named prior).
    """
    from crl_sb3.common.methods import METHODS
    from crl_sb3.common.routed import check_env_spaces, resolve_rule
    from crl_sb3.common.schedules import WeightSchedule
    from crl_sb3.envs.spaces import is_rt_spaces

    values = entry.values
    try:
        check_env_spaces(observation_space, action_space)
    except ValueError as error:
        raise ZooConfigError(f"--algo {entry.algo} on --env {entry.env_id}: {one_line(error)}") from None
    method = values.get("method", "rl")
    if method is not None and (not isinstance(method, str) or method not in METHODS):
        hint = _did_you_mean(method, METHODS)
        raise entry.error("method", f"unknown method {echo(method)}.{hint} Known methods: {', '.join(METHODS)}")
    preset = METHODS[method or "rl"]
    if preset.planning_steps and not getattr(cls, "_crl_plans", False):
        raise entry.error(
            "method",
            f"{method!r} plans with a world model, which --algo {entry.algo} does not: use crl_sb3.dyna.DynaQ "
            "outside the zoo, or another method",
        )
    if "schedule" in values and not isinstance(values["schedule"], WeightSchedule):
        raise entry.error(
            "schedule", f"must be a WeightSchedule object (set method instead), got {echo(values['schedule'])}"
        )
    schedule = values["schedule"] if isinstance(values.get("schedule"), WeightSchedule) else preset.schedule
    check_rule(entry, observation_space, action_space, resolve_rule)
    rt = is_rt_spaces(observation_space, action_space)
    check_prior(entry, schedule.needs_prior, observation_space, action_space, persona, rt)
    if "rl_epsilon" in values:
        value = values["rl_epsilon"]
        if not is_number(value) or not 0.0 <= value <= 1.0:
            raise entry.error("rl_epsilon", f"must be a number in [0, 1], got {echo(value)}{_yaml_number_hint(value)}")
    unit = values.get("horizon_unit", "timesteps")
    if unit not in HORIZON_UNITS:
        hint = _did_you_mean(unit, HORIZON_UNITS)
        raise entry.error(
            "horizon_unit", f"must be one of {', '.join(HORIZON_UNITS)}, got {echo(unit)}.{hint}".rstrip(".")
        )
    horizon = values.get("horizon")
    if horizon is not None and (not is_int(horizon) or horizon < 1):
        raise entry.error(
            "horizon", f"must be a positive integer ({unit}) or null (the run's length), got {echo(horizon)}"
        )
    bootstrap = values.get("bootstrap", "forced")
    if "bootstrap" in values and bootstrap not in BOOTSTRAPS:
        hint = _did_you_mean(bootstrap, BOOTSTRAPS)
        raise entry.error(
            "bootstrap", f"must be one of {', '.join(BOOTSTRAPS)}, got {echo(bootstrap)}.{hint}".rstrip(".")
        )


def check_rule(entry: Entry, observation_space: Any, action_space: Any, resolve: Callable[..., Any]) -> None:
    """``rule``: a form [`zoo_rule`][crl_sb3.zoo.algos.zoo_rule] takes, that fits the env."""
    if "rule" not in entry.values:
        return
    spec = entry.values["rule"]
    try:
        rule = zoo_rule(spec)
        resolve(rule, observation_space, action_space)
    except ZooConfigError as error:
        message = str(error).removeprefix("hyperparameter 'rule'").removeprefix(":").strip()
        raise entry.error("rule", message) from None
    except (TypeError, ValueError) as error:
        raise entry.error("rule", f"{echo(spec)} does not fit --env {entry.env_id}: {one_line(error)}") from None


def check_prior(entry: Entry, needed: bool, observation_space: Any, action_space: Any, persona: str, rt: bool) -> None:
    """``prior``: a named prior on the RT env, a readable prior file, or a table that fits the env's spaces."""
    from crl_sb3.common.prior import bind_prior

    spec = entry.values.get("prior")
    method = entry.values.get("method", "rl")
    if spec is None:
        if needed:
            raise entry.error(
                "prior",
                f"is missing: method {method!r} routes through a prior; give prior: oracle, discover, the "
                "path of a prior.json, or a list of one action per state (or use method: rl)",
            )
        return
    if isinstance(spec, str) and spec in PRIOR_NAMES:
        if not rt:
            raise entry.error(
                "prior",
                f"{spec!r} is computed for ReminiscenceTherapy-v0 (one robot action per state of its 18 states); "
                f"--env {entry.env_id} has observation space {echo(observation_space)} and action space "
                f"{echo(action_space)}: give a list of one action per state (a Discrete observation space), or use "
                "method: rl without a prior",
            )
        return
    if isinstance(spec, (str, os.PathLike)):
        path = os.fspath(spec)
        if not os.path.isfile(path):
            what = "no such file" if path.endswith(".json") else "unknown prior"
            hint = _did_you_mean(path, PRIOR_NAMES)
            raise entry.error(
                "prior",
                f"{what}: {echo(path)}.{hint} Give one of {', '.join(PRIOR_NAMES)}, the path of a prior.json "
                "(written by `crl-sb3 discover`), or a list of one action per state (-1 = none)",
            )
        from crl_sb3.harness import resolve_prior

        try:
            spec = resolve_prior(path, persona=persona)
        except Exception as error:  # reading a user file: every failure is named
            raise entry.error("prior", f"the file {echo(path)} cannot be read as a prior: {one_line(error)}") from None
    try:
        bind_prior(spec, observation_space, action_space)
    except (TypeError, ValueError) as error:
        given = echo(entry.values["prior"])
        raise entry.error("prior", f"{given} does not fit --env {entry.env_id}: {one_line(error)}") from None


# -- trained agents -----------------------------------------------------------------------------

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


# -- the two commands ---------------------------------------------------------------------------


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
