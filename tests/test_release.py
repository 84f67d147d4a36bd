"""Release metadata agrees with the one place the version is set (crl_sb3/version.py)."""

from __future__ import annotations

import re
from pathlib import Path

import crl_sb3

ROOT = Path(__file__).parents[1]


def test_citation_and_changelog_carry_the_package_version():
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.search(r"^version: (\S+)$", citation, re.M).group(1) == crl_sb3.__version__
    assert "Causal Reinforcement Learning based Agent-Patient Interaction" in citation
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(r"^## \[(\d+\.\d+\.\d+)\]", changelog, re.M).group(1) == crl_sb3.__version__


def test_the_license_is_the_declared_one():
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert 'license = "MIT"' in (ROOT / "pyproject.toml").read_text()
