"""Config validation: every bad value gets a clear error naming its key, before any work starts."""

from __future__ import annotations

import copy
import typing

import pytest
import yaml

from crl_sb3.cli import main
from crl_sb3.common.methods import METHODS
from crl_sb3.reproduce.config import BUILTIN_CONFIGS, ConfigError, MethodName, load_config, parse_config
from tests.reproduce.conftest import quick_doc


@pytest.mark.parametrize("name", BUILTIN_CONFIGS)
def test_builtin_configs_load_and_match_the_experiments_folder(name):
    from pathlib import Path

    cfg = load_config(name)
    assert cfg.name == name
    repo_copy = Path(__file__).parents[2] / "experiments" / "configs" / f"{name}.yaml"
    assert load_config(repo_copy) == cfg


def test_paper_config_is_the_papers_protocol():
    cfg = load_config("paper")
    t = cfg.tabular
    assert (t.epochs, t.episodes_per_epoch, t.learning_rate, t.gamma, t.exploration, t.seeds) == (
        1500, 30, 0.05, 0.95, 0.1, 10)  # fmt: skip
    assert cfg.methods == ["rl", "dag", "crl_static", "crl_dynamic"]
    assert sorted(cfg.evaluation.modes) == ["rl_only", "strategy"] and cfg.evaluation.final_episodes == 100


def test_the_method_names_are_the_presets():
    assert set(typing.get_args(MethodName)) == set(METHODS)


def _set(doc, path, value):
    *parents, last = path.split(".")
    for p in parents:
        doc = doc[p]
    if value is KeyError:
        del doc[last]
    else:
        doc[last] = value


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        ("tabular.epochs", -5, "tabular.epochs: Input should be greater than 0 (got -5)"),
        ("tabular.epochs", "ten", "tabular.epochs: Input should be a valid integer"),
        ("tabular.epochs", 10.5, "tabular.epochs: Input should be a valid integer"),
        ("tabular.seeds", True, "tabular.seeds: Input should be a valid integer"),
        ("methods", ["rl", "magic"], "methods.1: Input should be 'rl', 'dag', 'crl_static' or 'crl_dynamic'"),
        ("methods", ["dag", "crl_static"], "list it"),
        ("methods", ["rl", "rl"], "listed twice"),
        ("causal.steps", KeyError, "causal.steps: missing (required)"),
        ("tabular", KeyError, "tabular: missing (required)"),
        ("tabular.gamma", 1.5, "tabular.gamma: Input should be less than or equal to 1"),
        ("tabular.learning_rate", 0, "tabular.learning_rate: Input should be greater than 0"),
        ("tabular.exploration", 1.0, "tabular.exploration: Input should be less than 1"),
        ("causal.identify_with", "ges", "causal.identify_with: Input should be 'pc' or 'lingam'"),
        ("persona", "nobody", "unknown persona 'nobody'"),
        ("evaluation.modes", ["rl_only"], "need both modes"),
        ("tabular.epocs", 3, "tabular.epocs: unknown key (a typo?)"),
        ("sweep.factors", {"lambda_stopp": [1.0]}, "unknown sweep factor 'lambda_stopp'"),
        ("sweep.factors", {"gamma": [1.5]}, "outside (0.0, 1.0]"),
        ("sweep.factors", {"dynamic_end": [[0.9, 0.3]]}, "summing to <= 1"),
        ("sweep.factors", {"delta": ["big"]}, "values must be numbers"),
        ("sweep.factors", {"delta": []}, "has no values"),
        ("dqn.hyperparameters", {"lr": 1e-3}, "unknown DQN hyperparameters ['lr']"),
        ("executor.kind", "slurm", "executor.kind: Input should be 'local' or 'ray'"),
        ("statistics.early_epochs", 500, "exceeds tabular.epochs"),
        ("statistics.confidence", 1.2, "statistics.confidence: Input should be less than 1"),
    ],
)
def test_bad_values_get_clear_errors(path, value, expected):
    doc = copy.deepcopy(quick_doc())
    _set(doc, path, value)
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "bad.yaml")
    assert str(err.value).startswith("bad.yaml: ")
    assert expected in str(err.value)


def test_every_problem_is_reported_at_once():
    doc = copy.deepcopy(quick_doc())
    doc["tabular"]["epochs"] = -1
    doc["tabular"]["seeds"] = "x"
    del doc["causal"]["steps"]
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "c.yaml")
    msg = str(err.value)
    assert "3 problem(s)" in msg and "tabular.epochs" in msg and "tabular.seeds" in msg and "causal.steps" in msg


@pytest.mark.parametrize(
    ("text", "expected"),
    [("name: [unclosed", "not valid YAML"), ("- just\n- a list\n", "must be a mapping"), ("", "must be a mapping")],
)
def test_unreadable_files(tmp_path, text, expected):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected):
        load_config(path)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_the_cli_refuses_a_bad_config_before_any_work(tmp_path, capsys):
    doc = quick_doc()
    doc["tabular"]["epochs"] = -3
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "tabular.epochs: Input should be greater than 0 (got -3)" in err
    assert not out.exists()  # nothing was started


def test_fingerprints_follow_the_sections():
    a = load_config("quick")
    doc = quick_doc()
    doc["statistics"]["bootstrap_reps"] = 10
    b = parse_config(doc)
    assert a.fingerprint("tabular") == b.fingerprint("tabular")
    assert a.fingerprint("statistics") != b.fingerprint("statistics")
    assert a.fingerprint() != b.fingerprint()
