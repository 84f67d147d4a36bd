"""``python -m crl_sb3.zoo``: the RL Zoo trains and enjoys the CRL algorithms (the real zoo, run as a
subprocess); its errors name the fix."""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rl_zoo3", reason="the RL Zoo is in the zoo extra")

import crl_sb3
from crl_sb3.dqn.crl_qrdqn import CRLQRDQN
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import GIVE_CHOICE
from crl_sb3.priors import oracle_prior
from crl_sb3.zoo import ZOO_ALGOS, ZooConfigError
from crl_sb3.zoo.algos import ZooCRLDQN, zoo_rule
from crl_sb3.zoo.conf import HYPERPARAMS, yaml_entry
from crl_sb3.zoo.entry import main, prepare_train
from crl_sb3.zoo.validate import validate_train
from tests.zoo.recorder import STEP_LOG

ROOT = Path(__file__).resolve().parents[2]
ENV = "ReminiscenceTherapy-v0"
#: records the steps of enjoy (through the saved hyperparameters, as any env_wrapper)
WRAPPER = "env_wrapper:'tests.zoo.recorder.StepLog'"
#: a tiny run: no evaluation, a fixed seed
TINY = ("--env", ENV, "--eval-freq", "-1", "--seed", "0")


def zoo(cwd: Path, *args: str, step_log: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m crl_sb3.zoo <args>`` in a fresh interpreter (``tests`` importable, for the wrapper)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    if step_log is not None:
        env[STEP_LOG] = str(step_log)
    cmd = [sys.executable, "-m", "crl_sb3.zoo", *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600, env=env)


def saved_model(folder: Path, algo: str) -> Path:
    [path] = (folder / algo).glob(f"{ENV}_*/{ENV}.zip")
    return path


def must_fire_actions(step_log: Path) -> list[int]:
    """The actions enjoy executed where the rule had to fire (the env's streaks before the step)."""
    steps = json.loads(step_log.read_text())
    assert len(steps["actions"]) > 0
    return [a for a, (neg, conf) in zip(steps["actions"], steps["streaks_before"]) if DEFAULT_RULE.fires(neg, conf)]


def test_importing_the_package_registers_the_crl_algorithms():
    from rl_zoo3 import ALGOS

    assert issubclass(ALGOS["crl_dqn"], crl_sb3.CRLDQN)
    assert issubclass(ALGOS["crl_qrdqn"], CRLQRDQN)
    assert issubclass(ALGOS["qlearning"], crl_sb3.QLearning)
    assert set(ZOO_ALGOS) <= set(ALGOS)
    assert ALGOS["dqn"].__name__ == "DQN"  # the zoo's own are left alone


def test_crl_dqn_trains_with_crl_callback_and_enjoy_respects_the_rule(tmp_path):
    out = zoo(tmp_path, "train", "--algo", "crl_dqn", *TINY, "-n", "600", "-f", str(tmp_path), "-params", WRAPPER,
              "callback:'crl_sb3.CRLCallback'")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    # the callback ran on the routed model (SB3's console table shows crl/override_rate under "crl/")
    assert "| crl/" in out.stdout and "override_rate" in out.stdout
    model = crl_sb3.CRLDQN.load(saved_model(tmp_path, "crl_dqn"))  # the real class reads what the zoo saved
    assert model.crl_method == "crl_dynamic"  # the packaged file's
    np.testing.assert_array_equal(model.crl_prior, oracle_prior("default"))
    assert model.crl_rule == DEFAULT_RULE

    log = tmp_path / "steps.json"
    out = zoo(tmp_path, "enjoy", "--algo", "crl_dqn", "--env", ENV, "-f", str(tmp_path), "--no-render", "-n", "300",
              step_log=log)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Mean reward" in out.stdout
    forced = must_fire_actions(log)
    assert len(forced) >= 5  # enough to mean something
    assert forced == [GIVE_CHOICE] * len(forced)


@pytest.mark.slow
def test_qlearning_trains_with_the_packaged_tabular_values(tmp_path):
    out = zoo(tmp_path, "train", "--algo", "qlearning", *TINY, "-n", "300", "-f", str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    model = crl_sb3.QLearning.load(saved_model(tmp_path, "qlearning"))
    assert model.crl_method == "crl_dynamic"
    assert model.gamma == 0.95
    assert float(model.lr_schedule(1.0)) == 0.05
    assert np.abs(model.q_table).sum() > 0  # it learned from the 300 steps


@pytest.mark.slow
def test_crl_qrdqn_trains_and_enjoys(tmp_path):
    out = zoo(tmp_path, "train", "--algo", "crl_qrdqn", *TINY, "-n", "600", "-f", str(tmp_path), "-params", WRAPPER)
    assert out.returncode == 0, out.stderr[-3000:]
    model = CRLQRDQN.load(saved_model(tmp_path, "crl_qrdqn"))
    assert model.crl_method == "crl_dynamic"
    log = tmp_path / "steps.json"
    out = zoo(tmp_path, "enjoy", "--algo", "crl_qrdqn", "--env", ENV, "-f", str(tmp_path), "--no-render", "-n", "300",
              step_log=log)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    forced = must_fire_actions(log)
    assert len(forced) >= 5
    assert forced == [GIVE_CHOICE] * len(forced)


@pytest.mark.slow
def test_plain_zoo_dqn_ignores_the_rule(tmp_path):
    """What docs/zoo.md says of ``--algo dqn``: SB3's DQN has no rule, so the actions enjoy *sends* miss
    must-fire steps (the StepLog is outside the shield; what the env executed: tests/safety/test_zoo_enjoy.py)."""
    out = zoo(tmp_path, "train", "--algo", "dqn", *TINY, "-n", "600", "-f", str(tmp_path), "-params", WRAPPER)
    assert out.returncode == 0, out.stderr[-3000:]
    log = tmp_path / "steps.json"
    out = zoo(tmp_path, "enjoy", "--algo", "dqn", "--env", ENV, "-f", str(tmp_path), "--no-render", "-n", "300",
              step_log=log)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    forced = must_fire_actions(log)
    assert len(forced) >= 5
    assert forced.count(GIVE_CHOICE) < len(forced)


# -- the errors, named before the zoo runs (in this process: nothing is trained) -------------------


def test_a_wrong_algorithm_name_lists_the_names(tmp_path, capsys):
    assert main(["train", "--algo", "crldqn", *TINY, "-f", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown --algo 'crldqn'" in err
    assert "Did you mean 'crl_dqn'?" in err
    assert "crl_dqn, crl_qrdqn, qlearning" in err
    assert "dqn, ppo" in err  # and the zoo's own
    assert main(["enjoy", "--algo", "crldqn", "--env", ENV, "-f", str(tmp_path)]) == 2
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("param", "message"),
    [
        ("prior:'orcale'", "unknown prior: 'orcale'. Did you mean 'oracle'? Give one of oracle, discover, the path"),
        ("prior:'missing/prior.json'", "no such file: 'missing/prior.json'"),
        (
            "method:'crl'",
            "unknown method 'crl'. Did you mean 'rl'? Known methods: rl, dag, crl_static, crl_dynamic, model, "
            "crl_model, dyna",
        ),
        (
            "rule:'off'",
            "'rule' (-params) must be 'default', 'auto', null (no rule) or {k_neg: 2, k_conf: 2}, got 'off'",
        ),
    ],
)
def test_a_bad_crl_hyperparameter_is_named(tmp_path, capsys, param, message):
    assert main(["train", "--algo", "crl_dqn", *TINY, "-f", str(tmp_path), "-params", param]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # before the zoo made its log folder


def test_a_missing_conf_file_is_named(tmp_path, capsys):
    assert main(["train", "--algo", "crl_dqn", *TINY, "-f", str(tmp_path), "-conf", "nowhere.yml"]) == 2
    assert "--conf-file 'nowhere.yml': no such file" in capsys.readouterr().err


def test_crl_callback_with_plain_dqn_names_the_fix(tmp_path, capsys):
    args = ["train", "--algo", "dqn", *TINY, "-f", str(tmp_path), "-params", "callback:'crl_sb3.CRLCallback'"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "callback crl_sb3.CRLCallback reads the CRL router, and --algo dqn has none" in err
    assert "train with --algo crl_dqn" in err


def test_crl_callback_on_a_plain_model_names_the_zoo_fix():
    """What ``python -m rl_zoo3.train --algo dqn`` with the callback meets, at the start of ``learn``."""
    from stable_baselines3 import DQN

    with pytest.raises(TypeError, match=r"got DQN: .*python -m crl_sb3.zoo train --algo crl_dqn"):
        DQN("MlpPolicy", ENV, buffer_size=10).learn(10, callback=crl_sb3.CRLCallback())


def test_the_constructor_names_a_bad_prior_too():
    """What a ``.py`` hyperparameter file (not checked ahead) meets: the zoo class's own check."""
    with pytest.raises(ZooConfigError, match="unknown prior: 'orcale'"):
        ZooCRLDQN("MlpPolicy", ENV, method="dag", prior="orcale")
    with pytest.raises(ZooConfigError, match="unknown method 'crl'"):
        ZooCRLDQN("MlpPolicy", ENV, method="crl")


def test_usage(capsys):
    assert main([]) == 2
    assert "crl_dqn | crl_qrdqn | qlearning" in capsys.readouterr().err
    assert main(["--help"]) == 0
    assert "crl_dqn | crl_qrdqn | qlearning" in capsys.readouterr().out
    assert main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err


# -- the pieces -----------------------------------------------------------------------------------


def test_the_packaged_file_is_the_default_conf_file():
    packaged = str(HYPERPARAMS / "crl_dqn.yml")
    args = ["--algo", "crl_dqn", "--env", ENV]
    assert prepare_train(args) == [*args, "--conf-file", packaged]
    assert prepare_train(["--algo", "crl_dqn", "--env", "CartPole-v1"])[-1] == packaged  # its CartPole entry
    assert prepare_train(["--algo", "dqn", "--env", ENV])[-1] == str(HYPERPARAMS / "dqn.yml")
    # the packaged dqn.yml has no CartPole entry: the zoo's own file
    assert prepare_train(["--algo", "dqn", "--env", "CartPole-v1"]) == ["--algo", "dqn", "--env", "CartPole-v1"]
    for given in (["-conf", packaged], ["--conf-file", packaged], [f"--conf-file={packaged}"], ["--conf", packaged]):
        assert prepare_train([*args, *given]) == [*args, *given]


@pytest.mark.parametrize(
    ("algo", "env_id"),
    [(a, ENV) for a in ("crl_dqn", "crl_qrdqn", "qlearning", "dqn", "qrdqn")] + [("crl_dqn", "CartPole-v1")],
)
def test_each_packaged_entry_trains_through_the_zoo_experiment_manager(tmp_path, algo, env_id):
    """The zoo's own preprocessing (schedules, ``policy_kwargs``, ...), construction, learn and save (in-process)."""
    from rl_zoo3.exp_manager import ExperimentManager

    conf = str(HYPERPARAMS / f"{algo}.yml")
    manager = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(tmp_path),
        n_timesteps=64,
        eval_freq=-1,
        seed=0,
        log_interval=-1,
        verbose=0,
        config=conf,
    )
    model, _ = manager.setup_experiment()
    manager.learn(model)
    manager.save_trained_model(model)
    assert model.num_timesteps >= 64  # (a rollout is train_freq steps: 256 on CartPole)
    if algo in ZOO_ALGOS:
        entry = yaml_entry(conf, env_id)
        assert model.crl_method == entry["method"]
        if entry.get("prior") == "oracle":
            np.testing.assert_array_equal(model.crl_prior, oracle_prior("default"))
    else:
        assert not hasattr(model, "crl_method")  # the zoo's plain algorithm
    assert (tmp_path / algo / f"{env_id}_1" / f"{env_id}.zip").is_file()


@pytest.mark.parametrize("algo", ["dqn", "qrdqn", "crl_dqn", "crl_qrdqn", "qlearning"])
def test_each_packaged_file_has_the_env(algo):
    entry = yaml_entry(HYPERPARAMS / f"{algo}.yml", ENV)
    assert entry is not None
    assert entry["n_timesteps"] > 0 and entry["policy"]
    assert validate_train(["--algo", algo, "--env", ENV]) == [
        "--algo",
        algo,
        "--env",
        ENV,
        "--conf-file",
        str(HYPERPARAMS / f"{algo}.yml"),
    ]
    if algo in ZOO_ALGOS:
        assert entry["method"] == "crl_dynamic" and entry["prior"] == "oracle"


@pytest.mark.slow
def test_crl_dqn_trains_on_cartpole_too(tmp_path):
    """Any Discrete-action env: the packaged CartPole-v1 entry (method rl, no prior, the default rule)."""
    out = zoo(tmp_path, "train", "--algo", "crl_dqn", "--env", "CartPole-v1", "--eval-freq", "-1", "--seed", "0",
              "-n", "300", "-f", str(tmp_path))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    [path] = (tmp_path / "crl_dqn").glob("CartPole-v1_*/CartPole-v1.zip")
    model = crl_sb3.CRLDQN.load(path)
    assert model.crl_method == "rl" and model.crl_prior is None
    assert model.gamma == 0.99  # the zoo's CartPole value, not the RT one


def test_rule_forms():
    assert zoo_rule("default") is DEFAULT_RULE
    assert zoo_rule("auto") == "auto"  # the constructor's default, resolved by it
    assert zoo_rule(None) is None
    assert zoo_rule({"k_neg": 3}) == GiveChoiceRule(k_neg=3, k_conf=2)
    with pytest.raises(ZooConfigError, match="k_neg must be a positive integer"):
        zoo_rule({"k_neg": 0})
    with pytest.raises(ZooConfigError, match="'rule' must be"):
        zoo_rule("off")


def test_a_named_prior_is_computed_for_the_env_persona():
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(ENV, n_envs=1, env_kwargs={"persona": "severe"})
    model = ZooCRLDQN("MlpPolicy", venv, method="dag", prior="oracle", buffer_size=10)
    np.testing.assert_array_equal(model.crl_prior, oracle_prior("severe"))
    assert model.crl_rule == DEFAULT_RULE
    listed = ZooCRLDQN("MlpPolicy", ENV, method="dag", prior=[1] * 18, rule=None, buffer_size=10)
    np.testing.assert_array_equal(listed.crl_prior, np.ones(18, dtype=np.int64))
    assert listed.crl_rule is None


def test_continued_training_keeps_the_saved_crl_settings(tmp_path):
    """``train -i``: the zoo passes the hyperparameters to ``load``; the saved method, prior and rule stay."""
    ZooCRLDQN("MlpPolicy", ENV, method="crl_dynamic", prior="oracle", buffer_size=10).save(tmp_path / "m.zip")
    with pytest.warns(UserWarning, match="trained with method 'crl_dynamic'; it continues with it"):
        loaded = ZooCRLDQN.load(tmp_path / "m.zip", method="rl", prior="discover", rule=None)
    assert loaded.crl_method == "crl_dynamic" and loaded.crl_rule == DEFAULT_RULE
    assert not hasattr(loaded, "prior") and not hasattr(loaded, "method")
