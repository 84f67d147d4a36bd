"""The substitution layer: SB3's and sb3-contrib's own tests, with a CRL class in the algorithm's place.

Each vendored upstream file (``upstream/<package>/test_*.py``, unchanged but for ruff's formatting) is
executed once per *flavour* as a module of its own, with the algorithm's name (``DQN`` or ``QRDQN``)
taken out of its ``from stable_baselines3 import ...`` / ``from sb3_contrib import ...`` line and bound to
the flavour's class instead. Everything the test builds from that name -- its ``MODEL_LIST``, its
``parametrize`` lists, its ``if model_class == DQN`` branches, ``DQN.load`` -- then uses the class under
test. The test functions are put in the flavour's test module as ``<upstream file>__<upstream test>``.

Which upstream tests are "the algorithm's tests" is SB3's own keyword selection (``pytest -k DQN``,
``pytest -k QRDQN``): see ``SELECT`` and ``conftest.py``.
"""

from __future__ import annotations

import ast
import sys
import types
from pathlib import Path
from typing import Any

import crl_sb3

HERE = Path(__file__).parent
UPSTREAM = HERE / "upstream"

#: the versions (and commits) the files in ``upstream/`` were vendored from; ``test_pinned_versions``
#: fails when the installed packages differ, so that a new release is re-vendored and re-checked
PINNED = {
    "stable-baselines3": {
        "version": "2.9.2",
        "repository": "https://github.com/DLR-RM/stable-baselines3",
        "commit": "e05d2dbe6eda0acd0ef2e316e3e4065677add3eb",
    },
    "sb3-contrib": {
        "version": "2.9.2",
        "repository": "https://github.com/Stable-Baselines-Team/stable-baselines3-contrib",
        "commit": "0ca7fdd8d1150bd3a48b86016a85db036efc3b6d",
    },
}

#: upstream package folder -> (the module its algorithm is imported from, the algorithm's name, the
#: files vendored: every file with tests of that algorithm but the slow Dict-observation, HER and
#: wall-clock ones; see README.md)
SOURCES: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "sb3": (
        "stable_baselines3",
        "DQN",
        (
            "test_run",
            "test_predict",
            "test_save_load",
            "test_deterministic",
            "test_spaces",
            "test_train_eval_mode",
            "test_identity",
            "test_cnn",
            "test_callbacks",
        ),
    ),
    "sb3_contrib": (
        "sb3_contrib",
        "QRDQN",
        ("test_run", "test_save_load", "test_deterministic", "test_train_eval_mode", "test_identity", "test_cnn"),
    ),
}

#: the keyword that selects an algorithm's tests, as ``pytest -k`` does (case-insensitive, in the test's
#: name or parameters): the CRL classes' names contain it too
SELECT = {"sb3": "dqn", "sb3_contrib": "qrdqn"}


class CRLDQN(crl_sb3.CRLDQN):
    """``crl_sb3.CRLDQN`` as the contract runs it: method ``rl`` and no safety rule by default."""

    def __init__(self, *args: Any, method: str | None = "rl", rule: Any = None, **kwargs: Any) -> None:
        super().__init__(*args, method=method, rule=rule, **kwargs)


def _crl_qrdqn() -> type:
    from crl_sb3.dqn.crl_qrdqn import CRLQRDQN as BASE

    class CRLQRDQN(BASE):  # type: ignore[misc, valid-type]
        """``CRLQRDQN`` as the contract runs it: method ``rl`` and no safety rule by default."""

        def __init__(self, *args: Any, method: str | None = "rl", rule: Any = None, **kwargs: Any) -> None:
            super().__init__(*args, method=method, rule=rule, **kwargs)

    CRLQRDQN.__module__ = __name__
    CRLQRDQN.__qualname__ = "CRLQRDQN"
    return CRLQRDQN


def flavour_class(package: str, flavour: str) -> type:
    """The class a flavour runs in the algorithm's place: ``plain`` (the control) or ``crl``."""
    if package == "sb3":
        from stable_baselines3 import DQN

        return DQN if flavour == "plain" else CRLDQN
    from sb3_contrib import QRDQN

    return QRDQN if flavour == "plain" else _crl_qrdqn()


def _without_name(tree: ast.Module, module: str, name: str, path: Path) -> ast.Module:
    """``tree`` with ``name`` removed from its ``from <module> import ...`` line (exactly one)."""
    found = 0
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == module and node.level == 0:
            kept = [alias for alias in node.names if not (alias.name == name and alias.asname is None)]
            found += len(node.names) - len(kept)
            node.names = kept or [ast.alias(name="__name__", asname="_unused_import")]
    if found != 1:
        raise RuntimeError(
            f"{path}: expected one `from {module} import {name}`, found {found}; the upstream file changed, "
            "re-vendor it (tests/sb3_contract/README.md)"
        )
    return tree


def load_upstream(package: str, stem: str, flavour: str, cls: type) -> types.ModuleType:
    """Execute ``upstream/<package>/<stem>.py`` with ``cls`` in the algorithm's place."""
    module_name, algorithm, _ = SOURCES[package]
    path = UPSTREAM / package / f"{stem}.py"
    tree = _without_name(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), module_name, algorithm, path)
    name = f"{__package__}.upstream.{package}.{stem}__{flavour}"
    module = types.ModuleType(name)
    module.__file__ = str(path)
    module.__dict__[algorithm] = cls
    sys.modules[name] = module  # so that pickles of its classes and functions load by reference
    exec(compile(tree, str(path), "exec"), module.__dict__)
    return module


def contract_tests(package: str, flavour: str) -> dict[str, Any]:
    """The test functions of every vendored file of ``package``, named ``<file>__<test>``, for one flavour."""
    cls = flavour_class(package, flavour)
    tests: dict[str, Any] = {}
    for stem in SOURCES[package][2]:
        module = load_upstream(package, stem, flavour, cls)
        for key, value in vars(module).items():
            if key.startswith("test") and callable(value) and getattr(value, "__module__", None) == module.__name__:
                tests[f"{stem}__{key}"] = value
    return tests
