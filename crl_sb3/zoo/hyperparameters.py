"""The checks of a hyperparameter entry: every key is the zoo's or the algorithm's, the sizes within
their bounds, the numbers in their ranges, the policy, callbacks and wrappers import, the env is made."""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from crl_sb3._checks import is_finite_number, is_int, is_number
from crl_sb3.zoo.algos import ZOO_ALGOS, ZooConfigError, echo, one_line
from crl_sb3.zoo.command_line import ZooArgs
from crl_sb3.zoo.hints import did_you_mean, yaml_number_hint
from crl_sb3.zoo.limits import INTEGER_BOUNDS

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
#: keys that are probabilities or discounts
UNIT_INTERVAL_KEYS = ("gamma", "tau", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps")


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


def is_plain(value: Any) -> bool:
    """Whether ``value`` is what a YAML file or a ``-params`` literal gives (not a Python object)."""
    return value is None or isinstance(value, (bool, int, float, str, list, tuple, dict))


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
                hint = did_you_mean(key, known)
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
        if key not in values or not is_plain(values[key]):
            continue
        value = values[key]
        whole = is_int(value) or (float_ok and isinstance(value, float) and value.is_integer())
        if not whole or not low <= value <= high:
            kind = "a whole number" if float_ok else "an integer"
            raise entry.error(
                key, f"must be {kind} from {low:,} to {high:,}, got {echo(value)}{yaml_number_hint(value)}"
            )
    for key in UNIT_INTERVAL_KEYS:
        if key in values and is_plain(values[key]):
            value = values[key]
            if not is_number(value) or not 0.0 <= value <= 1.0:
                raise entry.error(key, f"must be a number in [0, 1], got {echo(value)}{yaml_number_hint(value)}")
    for key in SCHEDULE_KEYS:
        if key in values and is_plain(values[key]):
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
            hint = did_you_mean(policy, aliases)
            raise entry.error(
                "policy", f"unknown policy {echo(policy)} for --algo {entry.algo}.{hint} Known: {', '.join(aliases)}"
            )
    elif is_plain(policy):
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
            if isinstance(name, str) or is_plain(name):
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
