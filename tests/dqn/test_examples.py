"""The SB3 swap of docs/sb3.md: both example scripts run, and they differ in two lines."""

import difflib
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_crl_script_is_a_two_line_change():
    before = (EXAMPLES / "sb3_dqn.py").read_text().splitlines()
    after = (EXAMPLES / "sb3_dqn_crl.py").read_text().splitlines()
    changed = [line for line in difflib.unified_diff(before, after, lineterm="", n=0) if line[:1] in "+-"]
    changed = [line for line in changed if not line.startswith(("+++", "---"))]
    assert len([line for line in changed if line.startswith("+")]) == 2
    assert len([line for line in changed if line.startswith("-")]) == 1  # one line edited, one added


@pytest.mark.parametrize("script", ["sb3_dqn.py", "sb3_dqn_crl.py"])
def test_examples_run(tmp_path, script):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES.parent), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "800"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "mean return" in out.stdout
    assert list((tmp_path / "runs").rglob("events.out.tfevents.*"))


def test_rl_zoo_trains_the_env_through_gym_packages(tmp_path):
    pytest.importorskip("rl_zoo3", reason="the RL Zoo is in the dev extra")
    conf = EXAMPLES.parent / "experiments" / "rl_zoo" / "dqn.yml"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES.parent), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "dqn", "--env", "ReminiscenceTherapy-v0"]
    cmd += ["--gym-packages", "crl_sb3", "-conf", str(conf), "-n", "600", "-f", str(tmp_path), "--eval-freq", "-1"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert list((tmp_path / "dqn").glob("ReminiscenceTherapy-v0_*/ReminiscenceTherapy-v0.zip"))
