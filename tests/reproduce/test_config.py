"""Config validation: every bad value gets a clear error naming its key, before any work starts."""

from __future__ import annotations

import copy
import typing

import pytest
import yaml

from crl_sb3.cli import main
from crl_sb3.common.methods import METHODS, MODEL_METHODS, PAPER_METHODS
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
        1500,
        30,
        0.05,
        0.95,
        0.1,
        100,
    )
    assert cfg.statistics.verdict_seeds == [10]  # the paper's 10 seeds: the leading 10 of our 100
    assert cfg.evaluation.exact and cfg.ablations is not None and cfg.ensemble is not None
    assert cfg.methods == ["rl", "dag", "crl_static", "crl_dynamic"]
    assert sorted(cfg.evaluation.modes) == ["rl_only", "strategy"] and cfg.evaluation.final_episodes == 100


def test_the_method_names_are_the_papers_presets():
    # the planning methods (model, crl_model, dyna) run in the world-model stage, not the paper's tracks
    assert set(typing.get_args(MethodName)) == set(PAPER_METHODS) == set(METHODS) - set(MODEL_METHODS)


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


# --- clear errors (issue 12): values that passed validation and failed stages later ---------


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        # SB3's DQN arguments, typed: "fast" used to pass and crash when the DQN stage started
        ({"learning_rate": "fast"}, "learning_rate: Input should be a valid number (got 'fast')"),
        ({"learning_rate": 0.0}, "learning_rate: Input should be greater than 0"),
        ({"learning_starts": -100}, "learning_starts: Input should be greater than or equal to 0 (got -100)"),
        ({"buffer_size": 1.5e4}, "buffer_size: Input should be a valid integer"),
        ({"batch_size": 0}, "batch_size: Input should be greater than 0"),
        ({"train_freq": [4, "episode"]}, "train_freq: Input should be a valid integer"),
        ({"gradient_steps": 0}, "gradient_steps: gradient_steps is a number of gradient steps >= 1, or -1"),
        ({"target_update_interval": True}, "target_update_interval: Input should be a valid integer"),
        ({"gamma": 1.5}, "gamma: Input should be less than or equal to 1"),
        ({"tau": 0}, "tau: Input should be greater than 0"),
        ({"max_grad_norm": -1.0}, "max_grad_norm: Input should be greater than 0"),
        ({"policy_kwargs": {"net_arch": [64, 0]}}, "policy_kwargs.net_arch.1: Input should be greater than 0"),
        ({"policy_kwargs": {"activation_fn": "relu"}}, "policy_kwargs.activation_fn: unknown key"),
        (
            {"policy_kwargs": {"optimizer_kwargs": {"betas": [0.9]}}},
            "policy_kwargs.optimizer_kwargs.betas: List should have at least 2",
        ),
        ({"policy_kwargs": "big"}, "policy_kwargs: Input should be a valid dictionary"),
        ({"exploration_final_eps": 0.2}, "['exploration_final_eps'] would be ignored: CRLDQN explores with the router"),
    ],
)
def test_dqn_hyperparameters_are_checked_against_sb3s_dqn(value, expected):
    doc = copy.deepcopy(quick_doc())
    doc["dqn"]["hyperparameters"] = value
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "bad.yaml")
    lines = str(err.value).splitlines()
    assert any(line.startswith(f"  - dqn.hyperparameters.{expected}") for line in lines) or any(
        line.startswith(f"  - dqn.hyperparameters: {expected}") for line in lines
    ), lines


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        ("dqn.hyperparameters", [1, 2], "dqn.hyperparameters: Input should be a valid dictionary"),
        (
            "dqn.hyperparameters",
            {"learning_starts": 1200},
            "hyperparameters.learning_starts (1200) is at least the most env steps of the budget "
            "(epochs x episodes_per_epoch x 50 rounds = 1200): the network would never train",
        ),
        # windows over the tabular curves longer than the curves
        ("statistics.final_epochs", 300, "statistics.final_epochs (300) exceeds tabular.epochs (200)"),
        ("statistics.jumpstart_epochs", 201, "statistics.jumpstart_epochs (201) exceeds tabular.epochs (200)"),
        ("statistics.smoothing_window", 500, "statistics.smoothing_window (500) exceeds tabular.epochs (200)"),
        ("sweep.factors", {"lambda_stop": [1e308]}, "reward term 'lambda_stop' is 1e+308; reward terms must lie in"),
    ],
)
def test_values_that_used_to_fail_late_are_refused_on_load(path, value, expected):
    doc = copy.deepcopy(quick_doc())
    _set(doc, path, value)
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "bad.yaml")
    assert expected in str(err.value)
    assert "(got {" not in str(err.value)  # a whole section is never echoed back


def test_every_window_problem_is_reported_at_once():
    doc = copy.deepcopy(quick_doc())
    doc["tabular"]["epochs"] = 20
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "c.yaml")
    for key in ("early_epochs (50)", "final_epochs (50)", "smoothing_window (30)"):
        assert f"statistics.{key} exceeds tabular.epochs (20)" in str(err.value)


def test_valid_dqn_hyperparameters_pass_and_stay_a_plain_dict():
    doc = copy.deepcopy(quick_doc())
    given = {
        "learning_rate": 5e-4,
        "gamma": 1.0,
        "buffer_size": 10_000,
        "learning_starts": 0,
        "batch_size": 32,
        "train_freq": 1,
        "gradient_steps": -1,
        "target_update_interval": 500,
        "tau": 0.5,
        "max_grad_norm": 1,
        "policy_kwargs": {
            "net_arch": [32, 32],
            "normalize_images": False,
            "optimizer_kwargs": {"betas": [0.9, 0.99], "eps": 1e-5, "weight_decay": 0.0, "amsgrad": True},
        },
    }
    doc["dqn"]["hyperparameters"] = given
    cfg = parse_config(doc)
    assert cfg.dqn is not None and cfg.dqn.hyperparameters == given and type(cfg.dqn.hyperparameters) is dict
    # a disabled DQN section is not held to its budget
    doc["dqn"].update(enabled=False, hyperparameters={"learning_starts": 10**6})
    assert parse_config(doc).dqn.enabled is False  # type: ignore[union-attr]


def test_hyperparameters_keep_the_fingerprints():
    # saved units were fingerprinted with the plain dict: typing it must not make them stale
    doc = copy.deepcopy(quick_doc())
    cfg = parse_config(doc)
    assert cfg.model_dump(mode="json")["dqn"]["hyperparameters"] == {"learning_starts": 100}


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (
            b"name: quick\nnote: caf\xe9\n",
            r"c\.yaml: is not UTF-8 text \(byte 0xe9 at offset 21\); expected a YAML config",
        ),
        (
            b"name: a\nname: b\n",
            r"c\.yaml: not valid YAML at line 2, column 1: key 'name' appears twice in one mapping",
        ),
        (b"tabular: {epochs: 5, epochs: 9}\n", r"not valid YAML at line 1, column 22: key 'epochs' appears twice"),
        (b"name: [unclosed\n", r"c\.yaml: not valid YAML at line 2, column 1: expected ',' or ']'"),
        (b"a: 1\n\tb: 2\n", r"not valid YAML at line 2, column 1: found character '\\t' that cannot start any token"),
    ],
)
def test_unreadable_configs_get_one_line_errors(tmp_path, content, expected):
    path = tmp_path / "c.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=expected) as err:
        load_config(path)
    assert "\n" not in str(err.value)


def test_a_folder_is_not_a_config(tmp_path):
    (tmp_path / "conf").mkdir()
    with pytest.raises(ConfigError, match=r"conf: is a folder, expected a YAML config file"):
        load_config(tmp_path / "conf")


def test_yaml_merge_keys_may_still_override():
    from crl_sb3.reproduce.config.loading import _unique_key_loader

    doc = yaml.load("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  x: 3\n", Loader=_unique_key_loader())
    assert doc["other"] == {"x": 3, "y": 2}


def test_verdict_seeds_beyond_the_runs_and_ensemble_personas():
    from crl_sb3.reproduce.config import ConfigError, parse_config

    from .conftest import quick_doc

    doc = quick_doc()
    doc["statistics"]["verdict_seeds"] = [50]
    with pytest.raises(ConfigError, match=r"verdict_seeds: 50 exceeds tabular\.seeds"):
        parse_config(doc)
    doc = quick_doc()
    doc["persona"] = "fit-03"  # an ensemble fit is a persona a reproduce config may use
    assert parse_config(doc).persona == "fit-03"


def test_the_dqn_engine_is_a_config_choice_and_the_batched_one_takes_every_config_hyperparameter():
    doc = copy.deepcopy(quick_doc())
    doc["dqn"]["hyperparameters"] = {
        "learning_starts": 100,
        "policy_kwargs": {"net_arch": [32], "normalize_images": True},
    }
    assert parse_config(doc).dqn.engine == "batched"  # what it implements passes
    doc["dqn"]["hyperparameters"] = {"gradient_steps": -1, "train_freq": 3}
    assert parse_config(doc).dqn.engine == "batched"
    cfg = parse_config(doc)
    other = cfg.with_dqn_engine("sb3")
    assert other.dqn.engine == "sb3"
    changed = {k for k, v in cfg.unit_fingerprints().items() if other.unit_fingerprints()[k] != v}
    assert changed == {"dqn"}  # only the DQN runs depend on the engine
    with pytest.raises(ConfigError, match="engine"):
        parse_config({**doc, "dqn": {**doc["dqn"], "engine": "jax"}})


# --- issue 25, section 4: names, bounds, personas and absent sections, refused or defaulted on load --------


@pytest.mark.parametrize("name", ["../escape", "/tmp/x", "a/b", "..", ".hidden", "", "x" * 101])
def test_a_name_that_is_a_path_is_refused(name):
    # before: `name: ../escape` made the default --out results/../escape, outside results/
    doc = copy.deepcopy(quick_doc())
    doc["name"] = name
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "c.yaml")
    assert (
        "  - name: not a plain name: use letters, digits, '.', '_' and '-' (at most 100, not starting with '.'), "
        in (str(err.value))
    )


def test_the_cli_refuses_an_escaping_name_before_writing_anything(tmp_path, capsys, monkeypatch):
    doc = copy.deepcopy(quick_doc())
    doc["name"] = "../escape"
    (tmp_path / "work").mkdir()
    path = tmp_path / "work" / "c.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    monkeypatch.chdir(tmp_path / "work")
    assert main(["reproduce", "--config", str(path), "--quiet"]) == 2
    assert "name: not a plain name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"] and not (tmp_path / "work" / "results").exists()


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        (
            "causal.steps",
            10**30,
            f"  - causal.steps: Input should be less than or equal to 10000000 (got {10**30}) (line {{line}})",
        ),
        (
            "tabular.seeds",
            2000,
            "  - tabular.seeds: Input should be less than or equal to 1000 (got 2000) (line {line})",
        ),
        (
            "seed",
            2**40,
            "  - seed: at most 4294965: the runs' seeds, seed x 1000 + k, must fit numpy's 32-bit seeds "
            "(got 1099511627776) (line {line})",
        ),
        (
            "ablations.transfer",
            ["severe", "fit-99"],
            "  - ablations.transfer: unknown persona(s) ['fit-99']; known: ['default', 'mild', 'moderate', 'severe', "
            "'ensemble', 'confusion-mood'] and the ensemble's 'fit-01' ... 'fit-10' (line {line})",
        ),
        (
            "ensemble.personas",
            ["fit-99"],
            "  - ensemble.personas: unknown persona(s) ['fit-99']; known: ['default', 'mild', 'moderate', 'severe', "
            "'confusion-mood'] and the ensemble's 'fit-01' ... 'fit-10' (line {line})",
        ),
        (
            "dqn.hyperparameters",
            {"learning_starts": 100, "buffer_size": 10**15},
            "  - dqn.hyperparameters.buffer_size: Input should be less than or equal to 10000000 "
            "(got 1000000000000000)",
        ),
    ],
)
def test_values_that_failed_after_work_started_name_the_key_file_and_line(tmp_path, path, value, expected):
    # before: steps 10**30 failed in the causal stage ("Maximum allowed dimension exceeded"), seed 2**40 in
    # LiNGAM's seeding, an unknown transfer persona 25 s in (after the causal and tabular stages), an unknown
    # ensemble fit when the ensemble stage reached it, a 10**15 buffer with a MemoryError
    doc = copy.deepcopy(quick_doc())
    _set(doc, path, value)
    file = tmp_path / "c.yaml"
    file.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(ConfigError) as err:
        load_config(file)
    lines = str(err.value).splitlines()
    assert lines[0] == f"{file}: 1 problem(s) in the config:"
    if path == "dqn.hyperparameters":
        assert lines[1].startswith(expected), lines
    else:
        assert lines[1] == expected.format(line=_line_of(file.read_text(), path)), lines


def _line_of(text: str, path: str) -> int:
    """The 1-based line of the key ``path`` (``section.key`` or ``key``) in a block-style YAML text."""
    *section, key = path.split(".")
    rows = text.splitlines()
    start = next(i for i, row in enumerate(rows) if row.startswith(f"{section[0]}:")) + 1 if section else 0
    indent = "  " if section else ""
    return next(i for i in range(start, len(rows)) if rows[i].startswith(f"{indent}{key}:")) + 1


def test_a_five_megabyte_value_is_not_echoed_whole():
    # before: the 5 MB persona was echoed twice (10 MB on stderr)
    doc = copy.deepcopy(quick_doc())
    doc["persona"] = "x" * 5_000_000
    doc["tabular"]["epochs"] = "y" * 5_000_000
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "c.yaml")
    message = str(err.value)
    assert len(message) < 2_000
    assert "... (5,000,002 characters)" in message


def test_a_huge_run_budget_is_refused_on_load():
    doc = copy.deepcopy(quick_doc())
    doc["tabular"].update(seeds=1000, epochs=10_000)
    doc["statistics"]["verdict_seeds"] = []
    with pytest.raises(ConfigError) as err:
        parse_config(doc, "c.yaml")
    assert (
        "tabular: seeds x epochs = 1,000 x 10,000 = 10,000,000 run-epochs exceeds 5,000,000 (about 400 bytes of "
        "results each, held in memory)"
    ) in str(err.value)


OPTIONAL_SECTIONS = ("statistics", "dqn", "sweep", "ablations", "ensemble", "world_model", "executor")


@pytest.mark.parametrize("section", OPTIONAL_SECTIONS)
def test_every_optional_section_may_be_absent(section):
    from crl_sb3.reproduce.config import ExecutorSection, StatisticsSection

    doc = copy.deepcopy(quick_doc())
    del doc[section]
    if section == "statistics":  # its default windows (200 early epochs) need curves that long
        doc["tabular"]["epochs"] = 200
    cfg = parse_config(doc, "c.yaml")
    defaults = {"statistics": StatisticsSection(), "executor": ExecutorSection()}
    assert getattr(cfg, section) == defaults.get(section)
    cfg.unit_fingerprints()  # every unit's fingerprint is defined without it


def test_without_an_ablations_section_the_transfer_uses_its_default_personas():
    # before: AttributeError: 'NoneType' object has no attribute 'transfer', after the statistics stage
    from crl_sb3.envs.patient import ENSEMBLE_PERSONAS
    from crl_sb3.reproduce.stages.transfer import transfer_personas

    doc = copy.deepcopy(quick_doc())
    del doc["ablations"]
    cfg = parse_config(doc)
    logged: list[str] = []
    assert transfer_personas(cfg, logged.append) == ["default", "mild", "moderate", "severe", *ENSEMBLE_PERSONAS]


@pytest.mark.slow  # ~90 s: the causal stage and 4 x 2 tabular runs
def test_a_config_of_only_the_required_sections_runs_end_to_end(tmp_path, capsys):
    doc = {
        "name": "minimal",
        "causal": {"steps": 2000, "refute_simulations": 0},
        "tabular": {"seeds": 2, "epochs": 200, "episodes_per_epoch": 5},
        "evaluation": {"episodes_per_epoch": 5, "final_episodes": 10},
        "figures": False,
    }
    path = tmp_path / "minimal.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "report.md").exists() and (out / "summary.json").exists()
