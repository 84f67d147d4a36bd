"""Nothing lost: every command that writes checks its output path before any work, never deletes or
overwrites what crl-sb3 did not write, and takes one run at a time (docs/outputs.md)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from crl_sb3._outdir import MANIFEST, FolderBusyError, OutputError, check_output_dir, folder_lock
from crl_sb3.cli import main

ROOT = Path(__file__).parents[2]
FAST = ["--steps", "2000", "--refute-simulations", "0", "--quiet"]


def tree(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` and its content's digest."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def users_folder(tmp_path: Path) -> Path:
    """A folder of someone else's files: a note, a sub-folder, a data file."""
    folder = tmp_path / "mine"
    (folder / "sub").mkdir(parents=True)
    (folder / "notes.txt").write_text("my notes\n")
    (folder / "sub" / "keep.bin").write_bytes(os.urandom(64))
    (folder / "cate.csv").write_text("my own table, not crl-sb3's\n")
    return folder


@pytest.mark.parametrize(
    "command",
    [
        ["discover", *FAST],
        ["reproduce", "--config", "quick", "--quiet"],
        ["chat", "--policy", "train", "--simulate"],
    ],
    ids=["discover", "reproduce", "chat"],
)
def test_a_foreign_folder_is_refused_before_any_work(command, users_folder, capsys):
    before = tree(users_folder)
    started = time.perf_counter()
    assert main([*command, "--out", str(users_folder)]) == 2
    assert time.perf_counter() - started < 5  # refused up front, not after the computation
    err = capsys.readouterr().err
    assert "crl-sb3 did not write" in err and "--force" in err and err.count("\n") == 1
    assert tree(users_folder) == before
    assert not (users_folder / MANIFEST).exists()


@pytest.mark.parametrize("command", ["discover", "reproduce", "chat"])
def test_an_existing_file_or_a_path_under_a_file_is_a_one_line_error(command, tmp_path, capsys):
    a_file = tmp_path / "some.csv"
    a_file.write_text("a,b\n1,2\n")
    extra = {"discover": FAST, "reproduce": ["--quiet"], "chat": ["--simulate"]}[command]
    assert main([command, *extra, "--out", str(a_file)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main([command, *extra, "--out", str(a_file / "inside")]) == 2
    err = capsys.readouterr().err
    assert "is a file, so no folder can be created under it" in err and err.count("\n") == 1
    assert a_file.read_text() == "a,b\n1,2\n" and a_file.is_file()


def test_force_writes_beside_foreign_files_and_reruns_remove_only_our_stale_outputs(users_folder, tmp_path):
    before = tree(users_folder)
    assert main(["discover", *FAST, "--force", "--out", str(users_folder)]) == 0
    after = tree(users_folder)
    assert {k: after[k] for k in before if k != "cate.csv"} == {k: v for k, v in before.items() if k != "cate.csv"}
    manifest = json.loads((users_folder / MANIFEST).read_text())
    assert manifest["command"] == "discover" and set(manifest["foreign"]) == {"cate.csv", "notes.txt", "sub"}
    assert (users_folder / "graph_truth.json").is_file()
    # a second run on loaded data needs no --force (the folder is ours now); it writes no simulator
    # truth, so the earlier graph_truth.* (ours) go, and the foreign files stay
    data = tmp_path / "logged.parquet"
    data.write_bytes((users_folder / "dataset.parquet").read_bytes())
    assert (
        main(
            [
                "discover",
                "--steps",
                "2000",
                "--refute-simulations",
                "0",
                "--quiet",
                "--data",
                str(data),
                "--out",
                str(users_folder),
            ]
        )
        == 0
    )
    assert not list(users_folder.glob("graph_truth.*"))
    final = tree(users_folder)
    assert final["notes.txt"] == before["notes.txt"] and final["sub/keep.bin"] == before["sub/keep.bin"]
    assert not [p for p in users_folder.rglob("*") if ".crl-tmp" in p.name]  # no staging leftovers


def test_an_input_inside_the_output_folder_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "review"
    assert main(["discover", *FAST, "--out", str(out)]) == 0
    data = out / "dataset.parquet"
    before = data.read_bytes()
    for extra in ([], ["--force"]):
        assert main(["discover", *FAST, *extra, "--data", str(data), "--out", str(out)]) == 2
        assert "would overwrite the input" in capsys.readouterr().err
    assert data.read_bytes() == before
    # `override --out` never replaces a file crl-sb3 did not write, but does replace a prior
    (tmp_path / "o.json").write_text('{"RR_Neu_No": "Explain"}')
    theirs = tmp_path / "theirs.json"
    theirs.write_text("{}")
    override = ["override", "--prior", str(out / "prior.json"), "--overrides", str(tmp_path / "o.json"), "--out"]
    assert main([*override, str(theirs)]) == 2
    assert "crl-sb3 did not write it" in capsys.readouterr().err and theirs.read_text() == "{}"
    assert main([*override, str(tmp_path / "new.json")]) == 0
    assert main([*override, str(tmp_path / "new.json")]) == 0  # a prior: ours
    assert main([*override, str(theirs), "--force"]) == 0


def test_out_dot_is_the_current_folder_by_its_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "README").write_text("a project\n")
    assert main(["discover", *FAST, "--out", "."]) == 2  # not empty, not ours: refused, clearly
    assert "--out .: the folder holds files crl-sb3 did not write (README)" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    assert main(["discover", *FAST, "--out", "."]) == 0
    assert (empty / "report.md").is_file() and (empty / MANIFEST).is_file()


def test_a_folder_of_another_command_is_refused(tmp_path):
    out = tmp_path / "r"
    check_output_dir(out, "discover").claim()
    with pytest.raises(OutputError, match="is a crl-sb3 `discover` folder, not a `reproduce` one"):
        check_output_dir(out, "reproduce")


def test_policy_and_train_never_replace_a_file_they_did_not_write(tmp_path, capsys):
    theirs = tmp_path / "policy.json"
    theirs.write_text('{"not": "a policy table"}\n')
    started = time.perf_counter()
    assert main(["policy", "--out", str(theirs)]) == 2  # refused before the training
    assert time.perf_counter() - started < 5
    assert "crl-sb3 did not write it" in capsys.readouterr().err
    assert theirs.read_text() == '{"not": "a policy table"}\n'
    model = tmp_path / "model.zip"
    model.write_bytes(b"someone's archive")
    assert main(["train", "--prior", "oracle", "--epochs", "2", "--save", str(model)]) == 2
    assert "--save" in capsys.readouterr().err and model.read_bytes() == b"someone's archive"
    # without a suffix SB3 adds .zip: that is the file checked
    (tmp_path / "m.zip").write_bytes(b"theirs")
    assert main(["train", "--prior", "oracle", "--epochs", "2", "--save", str(tmp_path / "m")]) == 2
    assert (tmp_path / "m.zip").read_bytes() == b"theirs"
    capsys.readouterr()
    # its own model file is replaced; --force replaces another file
    assert main(["train", "--prior", "oracle", "--epochs", "2", "--save", str(tmp_path / "ours.zip")]) == 0
    assert main(["train", "--prior", "oracle", "--epochs", "2", "--save", str(tmp_path / "ours.zip")]) == 0
    assert main(["train", "--prior", "oracle", "--epochs", "2", "--force", "--save", str(model)]) == 0
    from crl_sb3.qlearning import QLearning

    assert QLearning.load(model).crl_method == "crl_dynamic"


HOLDER = textwrap.dedent(
    """
    import sys, time
    from crl_sb3._outdir import folder_lock
    with folder_lock(sys.argv[1], "reproduce"):
        print("held", flush=True)
        time.sleep(60)
    """
)


def test_a_second_run_on_a_busy_folder_says_who_holds_it(tmp_path, capsys):
    out = tmp_path / "busy"
    check_output_dir(out, "reproduce").claim()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        started = time.perf_counter()
        assert main(["reproduce", "--config", "quick", "--quiet", "--out", str(out)]) == 2
        assert time.perf_counter() - started < 5
        err = capsys.readouterr().err
        assert f"is in use by crl-sb3 reproduce (pid {holder.pid} on" in err
        assert not (out / "runs").exists() and not (out / "causal").exists()  # no work was done
    finally:
        holder.kill()
        holder.wait()
    # the kernel released the dead holder's lock; a second holder in one process is refused too
    with folder_lock(out, "reproduce"), pytest.raises(FolderBusyError, match=f"pid {os.getpid()}"):  # noqa: SIM117
        with folder_lock(out, "reproduce"):
            pass


def test_train_tensorboard_runs_get_new_folders_never_appended(tmp_path):
    logs = tmp_path / "runs"
    for _ in range(2):
        assert main(["train", "--prior", "oracle", "--epochs", "3", "--tensorboard-log", str(logs)]) == 0
    runs = sorted(p.name for p in logs.iterdir())
    assert runs == ["crl_dynamic_engine_seed0_1", "crl_dynamic_engine_seed0_2"]
    assert all(len(list((logs / r).iterdir())) == 1 for r in runs)  # one event file each


def test_a_folder_written_before_the_manifest_is_recognised_as_ours(tmp_path, capsys):
    # discover: a review folder of an earlier version (no manifest) is reused without --force
    out = tmp_path / "old_review"
    assert main(["discover", *FAST, "--out", str(out)]) == 0
    (out / MANIFEST).unlink()
    (out / "notes.txt").write_text("the clinician's notes\n")
    assert main(["discover", *FAST, "--out", str(out)]) == 0
    assert (out / "notes.txt").read_text() == "the clinician's notes\n"
    # chat: the single-session layout of an earlier version; its files are never touched
    old_chat = tmp_path / "old_chat"
    old_chat.mkdir()
    (old_chat / "transcript.jsonl").write_text('{"type": "session"}\n')
    (old_chat / "summary.json").write_text('{"turns": 0, "consistency_rate": null, "give_choice_overrides": 0}\n')
    before = tree(old_chat)
    assert check_output_dir(old_chat, "chat").command == "chat"
    # reproduce: recognised by its summary; a summary.json of something else is not ours
    old_run = tmp_path / "old_run"
    old_run.mkdir()
    (old_run / "summary.json").write_text('{"config": "quick", "fingerprint": "x", "claims": [], "timings_s": {}}')
    assert check_output_dir(old_run, "reproduce").foreign == []
    with pytest.raises(OutputError, match="is a crl-sb3 `reproduce` folder, not a `discover` one"):
        check_output_dir(old_run, "discover")
    (old_run / "summary.json").write_text('{"config": "mine"}')
    with pytest.raises(OutputError, match="crl-sb3 did not write"):
        check_output_dir(old_run, "reproduce")
    assert tree(old_chat) == before
