"""The mechanism behind the old import paths (crl_sb3._deprecated.moved)."""

from __future__ import annotations

import importlib.util
import subprocess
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


@pytest.fixture
def new_home():
    """A home that is not imported until someone imports it (``moved`` must wait for the first use)."""
    name = "crl_sb3_new_home_for_test"
    home = types.ModuleType(name)
    home.public = object()  # type: ignore[attr-defined]
    home.kept_out = object()  # type: ignore[attr-defined]
    home.__all__ = ["public"]  # type: ignore[attr-defined]
    imported: list[str] = []

    class Finder:
        # a meta-path finder and loader that hands out ``home`` and records each import of it
        def find_spec(self, fullname, path, target=None):
            return importlib.util.spec_from_loader(name, loader=self) if fullname == name else None

        def create_module(self, spec):
            imported.append(spec.name)
            return home

        def exec_module(self, module):
            pass

    finder = Finder()
    sys.meta_path.insert(0, finder)
    yield name, home, imported
    sys.meta_path.remove(finder)
    sys.modules.pop(name, None)


def _old(getattr_: object) -> types.ModuleType:
    module = types.ModuleType("crl_sb3_old_home_for_test")
    module.__getattr__ = getattr_  # type: ignore[method-assign]
    return module


def test_without_names_the_home_all_is_forwarded_lazily(new_home) -> None:
    name, home, imported = new_home
    old = _old(moved("crl_sb3_old_home_for_test", name))
    assert imported == []  # binding the shim imports nothing
    assert not hasattr(old, "__path__")  # the import system's questions import nothing either
    assert imported == []
    with pytest.warns(DeprecationWarning, match=f"has moved to {name}.public"):
        assert old.public is home.public
    with pytest.raises(AttributeError, match="has no attribute 'kept_out'"):
        old.kept_out  # noqa: B018  (outside __all__: not forwarded)


def test_also_forwards_names_outside_the_home_all(new_home) -> None:
    name, home, imported = new_home
    old = _old(moved("crl_sb3_old_home_for_test", name, also=["kept_out"]))
    with pytest.warns(DeprecationWarning, match=f"has moved to {name}.kept_out"):
        assert old.kept_out is home.kept_out
    with pytest.warns(DeprecationWarning, match=f"has moved to {name}.public"):
        assert old.public is home.public


def test_several_homes_each_forward_their_all_first_home_first(new_home, monkeypatch) -> None:
    name, home, imported = new_home
    second = types.ModuleType("crl_sb3_second_home_for_test")
    second.public, second.other = object(), object()  # type: ignore[attr-defined]
    second.__all__ = ["public", "other"]  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, second.__name__, second)
    old = _old(moved("crl_sb3_old_home_for_test", [name, second.__name__]))
    with pytest.warns(DeprecationWarning, match=f"has moved to {name}.public"):
        assert old.public is home.public  # listed by both: the first home's
    with pytest.warns(DeprecationWarning, match=f"has moved to {second.__name__}.other"):
        assert old.other is second.other
    with pytest.raises(AttributeError, match="has no attribute 'nothing_here'"):
        old.nothing_here  # noqa: B018
    assert imported == [name]


def test_names_and_also_need_one_home() -> None:
    with pytest.raises(TypeError, match="one new home"):
        moved("x", ["crl_sb3._io"], ["atomic_write_text"])


def test_a_shim_imports_no_new_home() -> None:
    # in a fresh interpreter: importing an old path that forwards its home's __all__ loads no home
    code = (
        "import sys, crl_sb3.envs.calibration, crl_sb3.reproduce.world_model; "
        "print(sorted(m for m in sys.modules if m.startswith(('crl_sb3.calibration', 'crl_sb3.reproduce.stages'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
