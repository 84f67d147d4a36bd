import json
import subprocess
import sys

import numpy as np

from crl_sb3.cli import main
from crl_sb3.envs.spaces import ACTION_NAMES


def test_simulate_prints_the_reference_policies(capsys):
    assert main(["simulate", "--episodes", "50", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    for word in ("random", "easy", "optimal", "persona default", "GiveChoice rule on"):
        assert word in out


def test_simulate_json_is_seeded(capsys):
    main(["simulate", "--episodes", "30", "--seed", "1", "--json", "--no-rule"])
    first = json.loads(capsys.readouterr().out)
    main(["simulate", "--episodes", "30", "--seed", "1", "--json", "--no-rule"])
    second = json.loads(capsys.readouterr().out)
    assert first == second
    assert first["rule"] is False
    assert first["policies"]["optimal"]["mean_return"] > first["policies"]["random"]["mean_return"]


def test_reference_lists_both_rule_settings(capsys):
    assert main(["reference", "--persona", "mild", "--json"]) == 0
    values = json.loads(capsys.readouterr().out)["mild"]
    assert {(v["policy"], v["rule"]) for v in values} == {
        (p, r) for p in ("random", "easy", "optimal") for r in (True, False)
    }


def test_bad_persona_is_a_clear_error(capsys):
    assert main(["simulate", "--persona", "grumpy", "--episodes", "5"]) == 2
    assert "unknown persona 'grumpy'" in capsys.readouterr().err


def test_bad_episode_count_is_refused():
    out = subprocess.run(
        [sys.executable, "-m", "crl_sb3", "simulate", "--episodes", "0"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "--episodes must be at least 1" in out.stderr


def test_train_prints_both_evaluation_modes_and_logs_to_tensorboard(tmp_path, capsys):
    args = [
        "train",
        "--method",
        "crl_static",
        "--backend",
        "tabular",
        "--engine",
        "sb3",
        "--timesteps",
        "2000",
        "--prior",
        "oracle",
        "--tensorboard-log",
        str(tmp_path / "runs"),
        "--save",
        str(tmp_path / "m.zip"),
        "--eval-freq",
        "1000",
        "--eval-episodes",
        "2",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "rl_only" in out and "strategy" in out
    assert list((tmp_path / "runs").rglob("events.out.tfevents.*"))
    assert (tmp_path / "m.zip").exists()


def test_train_refuses_bad_budgets():
    out = subprocess.run([sys.executable, "-m", "crl_sb3", "train", "--timesteps", "0"], capture_output=True, text=True)
    assert out.returncode == 2 and "--timesteps must be at least 1" in out.stderr


def test_train_uses_the_compiled_engine_for_tabular_runs(tmp_path, capsys):
    args = [
        "train",
        "--method",
        "crl_dynamic",
        "--epochs",
        "20",
        "--prior",
        "oracle",
        "--tensorboard-log",
        str(tmp_path / "runs"),
        "--save",
        str(tmp_path / "q.zip"),
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "compiled engine" in out and "rl_only" in out and "strategy" in out
    assert list((tmp_path / "runs").rglob("events.out.tfevents.*"))
    from crl_sb3.qlearning import QLearning

    assert QLearning.load(tmp_path / "q.zip").q_table.any()
    assert main(["train", "--method", "rl", "--timesteps", "100"]) == 2  # a step budget needs --engine sb3
    assert "counts epochs" in capsys.readouterr().err


def test_a_missing_optional_dependency_names_the_extra_to_install(capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "vaderSentiment", None)  # as if the deploy extra were absent
    monkeypatch.setitem(sys.modules, "vaderSentiment.vaderSentiment", None)
    for name in [m for m in sys.modules if m.startswith("crl_sb3.deploy")]:
        monkeypatch.delitem(sys.modules, name)
    assert main(["chat", "--simulate", "--policy", "missing.json"]) == 2
    err = capsys.readouterr().err
    assert "`crl-sb3 chat` needs 'vaderSentiment'" in err and "pip install 'crl-sb3[deploy,engine]'" in err


def test_policy_and_chat_work_without_the_causal_extra(tmp_path):
    # a fresh interpreter in which the causal stack cannot be imported, as without crl-sb3[causal]
    code = f"""
import sys
for m in ("pandas", "dowhy", "causallearn", "lingam", "econml", "sklearn", "pyarrow"):
    sys.modules[m] = None
from crl_sb3.cli import main
assert main(["policy", "--out", {str(tmp_path / "p.json")!r}]) == 0
assert main(["chat", "--simulate", "--policy", {str(tmp_path / "p.json")!r}, "--turns", "3",
             "--out", {str(tmp_path / "chat")!r}]) == 0
assert not [m for m in sys.modules if m.startswith("crl_sb3.causal")]
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "policy table:" in result.stdout and "3 turns" in result.stdout


def _world_model_file(tmp_path):
    import warnings

    from crl_sb3.causal.dataset import collect_transitions
    from crl_sb3.causal.graph import CausalGraph
    from crl_sb3.envs.patient import make_patient
    from crl_sb3.envs.truth import ground_truth_graph
    from crl_sb3.world_model import CausalWorldModel

    truth = CausalGraph.from_truth(ground_truth_graph(make_patient("default")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = CausalWorldModel(truth).fit(collect_transitions(3000, seed=4))
    return model, model.save(tmp_path / "world_model.json")


def test_override_applies_a_clinicians_conditional_to_a_world_model(tmp_path, capsys):
    from crl_sb3.world_model import CausalWorldModel

    _, path = _world_model_file(tmp_path)
    original = path.read_bytes()
    (tmp_path / "ovr.json").write_text(json.dumps({"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.4, 0.6]}]}))
    args = ["override", "--world-model", str(path), "--overrides", str(tmp_path / "ovr.json")]
    assert main([*args, "--out", str(tmp_path / "reviewed.json")]) == 0
    out = capsys.readouterr().out
    assert "1 override(s) applied" in out and "C_t1 when {'C_t': 1, 'A_t': 'Explain'}" in out
    reviewed = CausalWorldModel.load(tmp_path / "reviewed.json")
    np.testing.assert_allclose(
        reviewed.conditional_table("C_t1").query(f"C_t == 1 and A_t == {ACTION_NAMES.index('Explain')}")[
            ["P=0", "P=1"]
        ],
        [[0.4, 0.6]],
    )
    assert path.read_bytes() == original  # --out: the original untouched
    (tmp_path / "mine.json").write_text("{}")
    assert main([*args, "--out", str(tmp_path / "mine.json")]) != 0  # a file crl-sb3 did not write
    assert (tmp_path / "mine.json").read_text() == "{}"


def test_train_runs_the_planning_methods_on_a_saved_world_model(tmp_path, capsys):
    _, path = _world_model_file(tmp_path)
    assert main(["train", "--method", "crl_model", "--prior", str(path), "--epochs", "3"]) == 0
    assert "crl_model (tabular, compiled engine)" in capsys.readouterr().out
    save = tmp_path / "dyna.zip"
    assert main(["train", "--method", "dyna", "--world-model", str(path), "--epochs", "3", "--save", str(save)]) == 0
    assert "dyna (tabular, compiled engine)" in capsys.readouterr().out
    from crl_sb3.dyna import DynaQ

    loaded = DynaQ.load(save)
    assert loaded.q_table.any() and loaded.crl_method == "dyna"
    args = ["train", "--method", "dyna", "--world-model", "unfactored", "--engine", "sb3", "--timesteps", "300"]
    assert main(args) == 0
    assert "dyna (tabular), rl_only" in capsys.readouterr().out
