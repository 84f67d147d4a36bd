"""``crl_sb3.reproduce.claims`` and ``crl_sb3.reproduce.config`` became packages: every public name
stays importable from the package (no warning: the package is the public path) and is its home's object."""

from __future__ import annotations

import importlib
import warnings

import pytest

_CLAIMS, _CONFIG = "crl_sb3.reproduce.claims", "crl_sb3.reproduce.config"

KEPT = [
    (_CLAIMS, "assess_claims", f"{_CLAIMS}.assess"),
    (_CLAIMS, "CRITERIA", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "Criteria", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "NEW", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "OLD", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "STAT_TEXT", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "COMPARABLE", f"{_CLAIMS}.criteria"),
    (_CLAIMS, "track_claims", f"{_CLAIMS}.curve_table"),
    (_CLAIMS, "missing_claims", f"{_CLAIMS}.curve_table"),
    (_CLAIMS, "generalization_claim", f"{_CLAIMS}.studies"),
    (_CLAIMS, "causal_claims", f"{_CLAIMS}.studies"),
    (_CLAIMS, "robustness_claim", f"{_CLAIMS}.studies"),
    (_CLAIMS, "Claim", f"{_CLAIMS}.verdicts"),
    (_CLAIMS, "NAMES", f"{_CLAIMS}.verdicts"),
    (_CLAIMS, "REPRODUCED", f"{_CLAIMS}.verdicts"),
    (_CLAIMS, "track_label", f"{_CLAIMS}.verdicts"),
    (_CONFIG, "ReproduceConfig", f"{_CONFIG}.reproduce_config"),
    (_CONFIG, "load_config", f"{_CONFIG}.loading"),
    (_CONFIG, "parse_config", f"{_CONFIG}.loading"),
    (_CONFIG, "ConfigError", f"{_CONFIG}.loading"),
    (_CONFIG, "BUILTIN_CONFIGS", f"{_CONFIG}.presets"),
    (_CONFIG, "resolve_config_path", f"{_CONFIG}.presets"),
    (_CONFIG, "DQNSection", f"{_CONFIG}.dqn_section"),
    (_CONFIG, "DQNHyperparameters", f"{_CONFIG}.dqn_section"),
    (_CONFIG, "AblationSection", f"{_CONFIG}.sections"),
    (_CONFIG, "StatisticsSection", f"{_CONFIG}.sections"),
    (_CONFIG, "WORLD_MODEL_SIZES", f"{_CONFIG}.sections"),
    (_CONFIG, "MethodName", f"{_CONFIG}.sections"),
]


@pytest.mark.parametrize(("package", "name", "home"), KEPT)
def test_the_package_keeps_its_public_names(package: str, name: str, home: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        via_package = getattr(importlib.import_module(package), name)
    assert via_package is getattr(importlib.import_module(home), name)
    assert name in importlib.import_module(package).__all__
