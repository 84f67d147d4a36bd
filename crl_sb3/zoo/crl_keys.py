"""The checks of the CRL keys (``--algo crl_dqn``, ``crl_qrdqn``, ``qlearning``): ``method``,
``prior`` (fitted to the env's spaces), ``rule``, ``rl_epsilon``, ``horizon``, ``horizon_unit``, ``bootstrap``."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from crl_sb3._checks import is_int, is_number
from crl_sb3.zoo.algos import PRIOR_NAMES, ZooConfigError, echo, one_line, zoo_rule
from crl_sb3.zoo.hints import did_you_mean, yaml_number_hint
from crl_sb3.zoo.hyperparameters import Entry

#: the CRL keys with a fixed set of keywords (besides ``method``, ``prior`` and ``rule``)
HORIZON_UNITS = ("timesteps", "episodes")
BOOTSTRAPS = ("forced", "max")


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
        hint = did_you_mean(method, METHODS)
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
            raise entry.error("rl_epsilon", f"must be a number in [0, 1], got {echo(value)}{yaml_number_hint(value)}")
    unit = values.get("horizon_unit", "timesteps")
    if unit not in HORIZON_UNITS:
        hint = did_you_mean(unit, HORIZON_UNITS)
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
        hint = did_you_mean(bootstrap, BOOTSTRAPS)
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
    from crl_sb3.priors import bind_prior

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
            hint = did_you_mean(path, PRIOR_NAMES)
            raise entry.error(
                "prior",
                f"{what}: {echo(path)}.{hint} Give one of {', '.join(PRIOR_NAMES)}, the path of a prior.json "
                "(written by `crl-sb3 discover`), or a list of one action per state (-1 = none)",
            )
        from crl_sb3.priors import resolve_prior

        try:
            spec = resolve_prior(path, persona=persona)
        except Exception as error:  # reading a user file: every failure is named
            raise entry.error("prior", f"the file {echo(path)} cannot be read as a prior: {one_line(error)}") from None
    try:
        bind_prior(spec, observation_space, action_space)
    except (TypeError, ValueError) as error:
        given = echo(entry.values["prior"])
        raise entry.error("prior", f"{given} does not fit --env {entry.env_id}: {one_line(error)}") from None
