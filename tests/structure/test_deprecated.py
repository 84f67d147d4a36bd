"""The mechanism behind the old import paths (crl_sb3._deprecated.moved)."""

from __future__ import annotations

import sys
import types
import warnings

import pytest

from crl_sb3._deprecated import REMOVED_IN, moved


@pytest.fixture
def old_module():
    module = types.ModuleType("crl_sb3_old_home_for_test")
    module.__getattr__ = moved(module.__name__, "crl_sb3._io", ["atomic_write_text"])  # type: ignore[method-assign]
    sys.modules[module.__name__] = module
    yield module
    del sys.modules[module.__name__]


def test_a_moved_name_warns_and_forwards(old_module) -> None:
    import crl_sb3._io

    with pytest.warns(DeprecationWarning, match=f"has moved to crl_sb3._io.atomic_write_text.*{REMOVED_IN}"):
        got = old_module.atomic_write_text
    assert got is crl_sb3._io.atomic_write_text


def test_from_import_warns_at_the_caller(old_module) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from crl_sb3_old_home_for_test import atomic_write_text  # noqa: F401
    assert [w.category for w in caught] == [DeprecationWarning]
    assert caught[0].filename == __file__  # stacklevel points at the importer, not at _deprecated


def test_an_unknown_name_is_an_attribute_error(old_module) -> None:
    with pytest.raises(AttributeError, match="has no attribute 'nothing_here'"):
        old_module.nothing_here  # noqa: B018
