"""The package's layers hold: pyproject.toml's import-linter contract (docs/architecture.md)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]
LINT = "from importlinter.cli import lint_imports; raise SystemExit(lint_imports(no_cache=True))"


def lint(where: Path) -> subprocess.CompletedProcess[str]:
    """import-linter on the package found first in ``where`` (a fresh interpreter: nothing imported yet)."""
    env = {**os.environ, "PYTHONPATH": str(where)}
    return subprocess.run([sys.executable, "-c", LINT], cwd=where, env=env, capture_output=True, text=True)


def test_no_layer_imports_from_a_layer_above_it():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "crl_sb3 layers KEPT" in result.stdout


def test_the_contract_catches_a_wrong_way_import(tmp_path):
    shutil.copytree(ROOT / "crl_sb3", tmp_path / "crl_sb3", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with open(tmp_path / "crl_sb3" / "envs" / "rule.py", "a") as fh:
        fh.write("\nfrom crl_sb3.common import schedules  # the env reaching up into the method layer\n")
    result = lint(tmp_path)
    assert result.returncode == 1
    assert "crl_sb3.envs is not allowed to import crl_sb3.common" in result.stdout
    assert "crl_sb3.envs.rule -> crl_sb3.common.schedules" in result.stdout
