"""The atomic writes do what crl_sb3._io says: umask permissions, old-or-new content, no leftovers."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from crl_sb3._io import (
    atomic_save_npz,
    atomic_write,
    atomic_write_json,
    atomic_write_text,
    clean_leftovers,
    is_leftover,
    make_dirs,
    move_into_place,
    staging_folder,
    temporary_sibling,
)


@pytest.fixture
def umask():
    def set_(value: int) -> None:
        os.umask(value)

    old = os.umask(0o022)
    yield set_
    os.umask(old)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002, 0o077])
def test_files_and_folders_get_the_umasks_permissions(tmp_path, umask, mask):
    umask(mask)
    path = atomic_write_text(tmp_path / "a" / "b" / "x.txt", "hello")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert stat.S_IMODE((tmp_path / "a" / "b").stat().st_mode) == 0o777 & ~mask
    assert stat.S_IMODE(atomic_save_npz(tmp_path / "y.npz", a=np.arange(3)).stat().st_mode) == 0o666 & ~mask
    assert stat.S_IMODE(staging_folder(tmp_path).stat().st_mode) == 0o777 & ~mask


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = atomic_write_json(tmp_path / "doc.json", {"v": 1})

    def torn(tmp: Path) -> None:
        tmp.write_text('{"v": 2, "half')
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, torn)
    assert path.read_text() == '{\n "v": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]


def test_the_temporary_keeps_the_suffix_and_is_recognisable(tmp_path):
    tmp = temporary_sibling(tmp_path / "figure.png")
    assert tmp.suffix == ".png" and tmp.name.startswith(".figure.") and tmp.stat().st_size == 0
    assert is_leftover(tmp)
    assert not is_leftover(tmp_path / "figure.png") and not is_leftover(tmp_path / ".hidden.png")


def test_clean_leftovers_removes_only_interrupted_writes(tmp_path):
    # what a SIGKILL mid-write leaves: a 0-byte hidden temporary, a half-filled staging folder
    (tmp_path / "figures").mkdir()
    dead = temporary_sibling(tmp_path / "figures" / "dag.png")
    staging = staging_folder(tmp_path / "causal")
    (staging / "report.md").write_text("half")
    keep = [tmp_path / "figures" / "dag.png", tmp_path / "figures" / ".hidden", tmp_path / "x.crl-tmp.txt"]
    for p in keep:
        p.write_text("kept")
    removed = clean_leftovers(tmp_path)
    assert set(removed) == {dead, staging}
    assert not dead.exists() and not staging.exists()
    assert all(p.read_text() == "kept" for p in keep)


def test_move_into_place_replaces_each_file_and_removes_the_staging_folder(tmp_path):
    target = tmp_path / "out"
    atomic_write_text(target / "a.txt", "old")
    staging = staging_folder(target)
    (staging / "a.txt").write_text("new")
    (staging / "sub").mkdir()
    (staging / "sub" / "b.txt").write_text("b")
    move_into_place(staging, target, ["a.txt", "sub/b.txt"])
    assert (target / "a.txt").read_text() == "new" and (target / "sub" / "b.txt").read_text() == "b"
    assert not staging.exists()


def test_make_dirs_names_the_file_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(NotADirectoryError, match=r"f is a file"):
        make_dirs(tmp_path / "f" / "g")


def test_json_kind_knows_each_file_the_package_writes():
    from crl_sb3._io import json_kind
    from crl_sb3.deploy.policy_table import POLICY_TABLE_KIND
    from crl_sb3.envs.patient import TABLE_FORMAT
    from crl_sb3.priors.causal_prior import PRIOR_SCHEMA

    assert json_kind({"format": TABLE_FORMAT}) == "a transition table"
    assert json_kind({"schema": PRIOR_SCHEMA}) == "a causal prior"
    assert json_kind({"kind": POLICY_TABLE_KIND}) == "a policy table"
    assert json_kind({"kind": "something else"}) is None and json_kind([1]) is None


def test_read_saved_model_data_finds_what_sb3_would_and_nothing_else(tmp_path):
    import io
    import zipfile

    from crl_sb3._io import read_saved_model_data

    with zipfile.ZipFile(tmp_path / "m.zip", "w") as zf:
        zf.writestr("data", '{"policy_class": {"__module__": "crl_sb3.qlearning.policies"}, "crl_method": "rl"}')
    assert read_saved_model_data(tmp_path / "m.zip")["crl_method"] == "rl"
    assert read_saved_model_data(tmp_path / "m")["crl_method"] == "rl"  # SB3 adds the suffix
    fh = io.BytesIO((tmp_path / "m.zip").read_bytes())
    fh.seek(3)
    assert read_saved_model_data(fh) is not None and fh.tell() == 3  # put back for SB3
    with zipfile.ZipFile(tmp_path / "other.zip", "w") as zf:
        zf.writestr("notes.txt", "no data member")
    (tmp_path / "text.zip").write_text("not an archive")
    for path in ("other.zip", "text.zip", "missing.zip"):
        assert read_saved_model_data(tmp_path / path) is None
