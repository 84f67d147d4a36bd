"""Reading a config: YAML (a key given twice refused), validation, and every problem in one message with its line.

``load_config(path)`` returns a [`ReproduceConfig`][crl_sb3.reproduce.config.reproduce_config.ReproduceConfig];
anything wrong -- a missing key, an unknown key or method, a negative number, a size beyond its upper
bound, a string where a number belongs -- raises [`ConfigError`][] naming the file, every offending
key and its line.
"""

from __future__ import annotations

import os
from collections.abc import Hashable
from functools import lru_cache
from typing import Any

import yaml
from pydantic import ValidationError

from crl_sb3._io import read_text_file
from crl_sb3.reproduce.config.messages import short, short_message
from crl_sb3.reproduce.config.presets import BUILTIN_CONFIGS, resolve_config_path
from crl_sb3.reproduce.config.reproduce_config import ReproduceConfig


class ConfigError(ValueError):
    """A config file that cannot be used, with every problem in the message."""


def _format_errors(where: str, err: ValidationError, lines_of: dict[tuple[Any, ...], int] | None = None) -> str:
    """Every problem on a line of its own, naming the key (and its line of the file, when known).

    :param where: the file.
    :param err: pydantic's errors.
    :param lines_of: the line of each key path (``_key_lines``), for a config read from a file.
    """
    lines = [f"{where}: {err.error_count()} problem(s) in the config:"]
    for e in err.errors():
        loc = tuple(e["loc"])
        key = ".".join(str(p) for p in loc) or "(top level)"
        msg = short_message(e["msg"].removeprefix("Value error, "))
        if e["type"] == "missing":
            msg = "missing (required)"
        elif e["type"] == "value_error" and isinstance(e.get("input"), (dict, list)):
            pass  # our own checks name the values; a whole section echoed back would bury them
        elif "input" in e and e["type"] != "extra_forbidden":
            msg = f"{msg} (got {short(e['input'])})"
        elif e["type"] == "extra_forbidden":
            msg = "unknown key (a typo?)"
        line = _line_of(loc, lines_of or {})
        lines.append(f"  - {key}: {msg}" + (f" (line {line})" if line is not None else ""))
    return "\n".join(lines)


def _line_of(loc: tuple[Any, ...], lines_of: dict[tuple[Any, ...], int]) -> int | None:
    """The line of the deepest key of ``loc`` the file has (a missing key: its section's line)."""
    for n in range(len(loc), 0, -1):
        if loc[:n] in lines_of:
            return lines_of[loc[:n]]
    return None


def _key_lines(text: str) -> dict[tuple[Any, ...], int]:
    """The 1-based line of every key path of a YAML document (``("causal", "steps") -> 11``); ``{}`` if
    it does not compose (its parse error is reported instead).

    :param text: the YAML text.
    """
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    out: dict[tuple[Any, ...], int] = {}

    def walk(node: Any, path: tuple[Any, ...]) -> None:
        if isinstance(node, yaml.MappingNode):
            for key_node, value_node in node.value:
                if isinstance(key_node, yaml.ScalarNode):
                    sub = (*path, key_node.value)
                    out[sub] = key_node.start_mark.line + 1
                    walk(value_node, sub)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                sub = (*path, i)
                out[sub] = item.start_mark.line + 1
                walk(item, sub)

    walk(root, ())
    return out


def parse_config(doc: Any, where: str = "config", text: str | None = None) -> ReproduceConfig:
    """Validate a config already read into Python objects.

    :param doc: the parsed config.
    :param where: names the config in errors (its file).
    :param text: the YAML text ``doc`` was read from: errors then give each key's line.
    """
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: the config must be a mapping of keys to values, got {type(doc).__name__}")
    try:
        return ReproduceConfig.model_validate(doc)
    except ValidationError as err:
        raise ConfigError(_format_errors(where, err, _key_lines(text) if text is not None else None)) from None


def load_config(path: str | os.PathLike[str]) -> ReproduceConfig:
    """Read and validate a YAML config (or a built-in one by name)."""
    p = resolve_config_path(path)
    try:
        text = read_text_file(p, "a YAML config file", ConfigError)
    except FileNotFoundError:
        raise ConfigError(f"{p}: cannot read the config (no such file; built-in configs: {BUILTIN_CONFIGS})") from None
    try:
        doc = yaml.load(text, Loader=_unique_key_loader())  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: not valid YAML{_yaml_problem(err)}") from None
    return parse_config(doc, str(p), text)


@lru_cache(maxsize=1)
def _unique_key_loader() -> Any:
    """PyYAML's ``SafeLoader``, refusing a key given twice in one mapping (it keeps the last silently:
    a second ``tabular:`` section would replace the first one whole). Merge keys (``<<``) may still
    be overridden, as YAML intends."""

    class UniqueKeyLoader(yaml.SafeLoader):  # type: ignore[misc]  # PyYAML ships no stubs here
        def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=deep)
                if isinstance(key, Hashable) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {key!r} appears twice in one mapping (remove one)", key_node.start_mark
                    )
                if isinstance(key, Hashable):
                    seen.add(key)
            mapping: dict[Any, Any] = super().construct_mapping(node, deep=deep)
            return mapping

    return UniqueKeyLoader


def _yaml_problem(err: Exception) -> str:
    """PyYAML's several-line message, on one line: where, what, and while doing what.

    :param err: the ``yaml.YAMLError``.
    """
    mark, problem = getattr(err, "problem_mark", None), getattr(err, "problem", None)
    if mark is None or problem is None:
        return f": {err}"
    context = getattr(err, "context", None)
    return f" at line {mark.line + 1}, column {mark.column + 1}: {problem}" + (f" ({context})" if context else "")
