"""Reading a ``--conf-file`` as the zoo reads it: a YAML file, a ``.py`` file or a Python module,
and the entry it has for the env."""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from crl_sb3.zoo.algos import ZooConfigError, echo, one_line
from crl_sb3.zoo.hints import did_you_mean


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
        hint = did_you_mean(env_id, [k for k in content if isinstance(k, str)])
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
