"""A run killed with SIGKILL: its worker processes die with it, and the resume cleans what it left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from crl_sb3._io import temporary_sibling
from crl_sb3.cli import main

from .conftest import tiny_doc

ROOT = Path(__file__).parents[2]


def descendants(pid: int) -> set[int]:
    """The live descendants of ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def alive(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(p)
    return out


def kill_when_workers_run(command: list[str], until: float = 300) -> set[int]:
    """Start ``command``, SIGKILL it once it has at least two worker processes; returns their pids."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + until
    try:
        while len(workers := descendants(proc.pid)) < 2:
            assert proc.poll() is None, "the run ended before its workers started"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1.0)  # let them start working
        workers = descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    return workers


def gone_within(pids: set[int], seconds: float) -> set[int]:
    deadline = time.monotonic() + seconds
    while (left := alive(pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


@pytest.mark.slow  # ~40 s: two interrupted runs and a resume (CI runs it: make test)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_killed_run_and_the_resume_cleans_up(tmp_path):
    doc = tiny_doc()
    doc["causal"].update(steps=6000, refute_simulations=4)  # the refuters run on joblib's loky workers
    config = tmp_path / "kill.yaml"
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "crl_sb3", "reproduce", "--config", str(config), "--out", str(out), "-q"]

    # killed in the causal stage: the refuters' loky workers
    workers = kill_when_workers_run(command)
    assert not (out / "causal" / "summary.json").exists(), "killed too late: the causal stage had finished"
    assert gone_within(workers, 5.0) == set(), "loky workers outlived their killed parent"
    assert not (out / "config.yaml").exists()  # written only beside finished results

    # resumed, and killed in the DQN stage: the executor's spawn workers
    doc["causal"].update(refute_simulations=0)
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    workers = kill_when_workers_run(command)
    assert gone_within(workers, 5.0) == set(), "executor workers outlived their killed parent"

    # what a kill mid-write leaves (a 0-byte hidden temporary) is removed by the resume
    (out / "figures").mkdir(exist_ok=True)
    leftover = temporary_sibling(out / "figures" / "dag.png")
    assert main(["reproduce", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    assert not leftover.exists()
    assert not [p for p in out.rglob("*") if ".crl-tmp" in p.name]
    assert yaml.safe_load((out / "config.yaml").read_text())["causal"]["refute_simulations"] == 0
