"""Bad inputs a new user gives the CLI: each gets one line on stderr and rc 2, never a traceback (issue 12)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from crl_sb3.cli import calibration, chat, main
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.spaces import STATE_LABELS
from crl_sb3.priors.causal_prior import CausalPrior


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the CLI, expect rc 2, return its one-line error (argparse's usage line aside)."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # parser.error
        rc = int(exc.code or 0)
    assert rc == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("crl-sb3: error:")]
    assert len(lines) == 1, err
    return lines[0]


# --- flags: refused by main() before any work ------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--seed", "-1"], "--seed must be at least 0, got -1"),
        (["simulate", "--seed", str(2**32)], "--seed must be at most 4294967295, got 4294967296"),
        (["train", "--seed", "-3"], "--seed must be at least 0, got -3"),
        (["policy", "--seed", "-1"], "--seed must be at least 0, got -1"),
        (["discover", "--jobs", "0"], "--jobs must be at least 1, got 0"),
        (["discover", "--refute-simulations", "-1"], "--refute-simulations must be at least 0, got -1"),
        (["discover", "--min-count", "0"], "--min-count must be at least 1, got 0"),
        (["discover", "--alpha", "0"], "--alpha must be in (0, 1), got 0.0"),
        (["discover", "--alpha", "1"], "--alpha must be in (0, 1), got 1.0"),
        (["discover", "--alpha", "nan"], "--alpha must be in (0, 1), got nan"),
        (["discover", "--alpha", "-0.5"], "--alpha must be in (0, 1), got -0.5"),
        (["chat", "--timeout", "nan"], "--timeout must be a finite number of seconds > 0, got nan"),
        (["chat", "--timeout", "inf"], "--timeout must be a finite number of seconds > 0, got inf"),
        (["chat", "--timeout", "0"], "--timeout must be a finite number of seconds > 0, got 0.0"),
        (["chat", "--timeout", "-5"], "--timeout must be a finite number of seconds > 0, got -5.0"),
    ],
)
def test_bad_flags_are_refused_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    if argv[0] in ("discover", "chat"):
        argv = [*argv, "--out", str(out)]
    assert _error(capsys, argv) == f"crl-sb3: error: {message}"
    assert not out.exists()


# --- files: a folder, a corrupt or non-UTF-8 file, duplicate keys -----------------------------


def _prior(path: Path) -> Path:
    CausalPrior({label: "EasyPrompt" for label in STATE_LABELS}).save(path)
    return path


def _folder(path: Path) -> Path:
    path.mkdir()
    return path


def _not_utf8(path: Path) -> Path:
    path.write_bytes(b'{"caf\xe9": 1}\n')
    return path


def _dataset(path: Path, reward: float | None = None) -> Path:
    from crl_sb3.causal.dataset import collect_transitions

    df = collect_transitions(300, seed=0)
    if reward is not None:
        df.loc[7, "Reward"] = reward
    df.to_csv(path, index=False)
    return path


Case = tuple[Callable[[Path], list[str]], str]
FILE_CASES: dict[str, Case] = {
    # a folder where a file belongs: IsADirectoryError tracebacks before
    "prior folder (override)": (
        lambda d: ["override", "--prior", str(_folder(d / "p.json")), "--overrides", str(d / "o.json")],
        "p.json: is a folder, expected a causal prior .json file",
    ),
    "prior folder (train)": (
        lambda d: ["train", "--method", "crl_static", "--prior", str(_folder(d / "p"))],
        "p: is a folder, expected a causal prior .json file",
    ),
    "overrides folder (override)": (
        lambda d: ["override", "--prior", str(_prior(d / "p.json")), "--overrides", str(_folder(d / "o"))],
        "o: is a folder, expected a clinician-overrides .json file",
    ),
    "policy folder (policy)": (
        lambda d: ["policy", "--policy", str(_folder(d / "t")), "--out", str(d / "out.json")],
        "t: is a folder, not a policy table (expected a policy-table .json file or a saved model .zip)",
    ),
    "policy folder (chat)": (
        lambda d: ["chat", "--policy", str(_folder(d / "t")), "--simulate", "--out", str(d / "c")],
        "t: is a folder, not a policy table",
    ),
    "persona folder": (
        lambda d: ["simulate", "--persona", str(_folder(d / "t.json")), "--episodes", "2"],
        "t.json: is a folder, expected a transition table (.json or .npz)",
    ),
    "persona folder without a suffix": (
        lambda d: ["calibration", "--persona", str(_folder(d / "tables"))],
        "tables: is a folder, expected a persona name ['default', 'mild', 'moderate', 'severe'] or a table file",
    ),
    "data folder": (
        lambda d: ["discover", "--data", str(_folder(d / "d.csv")), "--out", str(d / "r"), "--quiet"],
        "d.csv: is a folder, expected a dataset file (.parquet or .csv)",
    ),
    "config folder": (
        lambda d: ["reproduce", "--config", str(_folder(d / "cfg")), "--out", str(d / "r")],
        "cfg: is a folder, expected a YAML config file",
    ),
    # a corrupt .npz: zipfile.BadZipFile traceback before
    "corrupt npz persona": (
        lambda d: ["simulate", "--persona", str(_write(d / "t.npz", b"PK\x03\x04" + bytes(40))), "--episodes", "2"],
        "t.npz: not a readable .npz file (File is not a zip file)",
    ),
    # bytes that are not UTF-8: "'utf-8' codec can't decode" without a file name before
    "non-UTF-8 persona table": (
        lambda d: ["simulate", "--persona", str(_not_utf8(d / "t.json")), "--episodes", "2"],
        "t.json: is not UTF-8 text (byte 0xe9 at offset 5); expected a transition table (.json or .npz)",
    ),
    "non-UTF-8 prior": (
        lambda d: ["override", "--prior", str(_not_utf8(d / "p.json")), "--overrides", str(d / "o.json")],
        "p.json: is not UTF-8 text (byte 0xe9 at offset 5); expected a causal prior .json file",
    ),
    "non-UTF-8 overrides": (
        lambda d: ["override", "--prior", str(_prior(d / "p.json")), "--overrides", str(_not_utf8(d / "o.json"))],
        "o.json: is not UTF-8 text (byte 0xe9 at offset 5); expected a clinician-overrides .json file",
    ),
    "non-UTF-8 dataset": (
        lambda d: ["discover", "--data", str(_write(d / "d.csv", b"RP_t\n\xff\n")), "--out", str(d / "r"), "--quiet"],
        "d.csv: is not UTF-8 text (byte 0xff at offset 5); expected a dataset file (.parquet or .csv)",
    ),
    "non-UTF-8 YAML config": (
        lambda d: ["reproduce", "--config", str(_write(d / "c.yaml", b"name: caf\xe9\n")), "--out", str(d / "r")],
        "c.yaml: is not UTF-8 text (byte 0xe9 at offset 9); expected a YAML config file",
    ),
    "broken YAML config": (
        lambda d: ["reproduce", "--config", str(_write(d / "c.yaml", b"name: [quick\n")), "--out", str(d / "r")],
        "c.yaml: not valid YAML at line 2, column 1: expected ',' or ']', but got '<stream end>'",
    ),
    # duplicate keys: silently the last one won before
    "a state twice in overrides": (
        lambda d: [
            "override",
            "--prior",
            str(_prior(d / "p.json")),
            "--overrides",
            str(_write(d / "o.json", b'{"NR_Neg_Yes": "Comfort", "NR_Neg_Yes": "Explain"}')),
        ],
        "o.json: key 'NR_Neg_Yes' appears twice in one object (only one value can count: remove one)",
    ),
    "a state twice in a policy table": (
        lambda d: [
            "policy",
            "--policy",
            str(_write(d / "t.json", b'{"schema": 1, "schema": 1}')),
            "--out",
            str(d / "out.json"),
        ],
        "t.json: not a policy table (key 'schema' appears twice",
    ),
    "a key twice in the YAML config": (
        lambda d: [
            "reproduce",
            "--config",
            str(_write(d / "c.yaml", b"name: a\nseed: 1\nseed: 2\n")),
            "--out",
            str(d / "r"),
        ],
        "c.yaml: not valid YAML at line 3, column 1: key 'seed' appears twice in one mapping",
    ),
    # the wrong one of the package's files
    "a transition table as --policy": (
        lambda d: ["policy", "--policy", str(_table(d / "t.json")), "--out", str(d / "out.json")],
        "t.json: not a policy table but a transition table",
    ),
    "a transition table as --prior": (
        lambda d: ["train", "--method", "dag", "--prior", str(_table(d / "t.json"))],
        "t.json: not a causal prior but a transition table",
    ),
    "a missing prior": (
        lambda d: ["train", "--method", "dag", "--prior", str(d / "nowhere.json")],
        "nowhere.json: not found (expected a causal prior .json file)",
    ),
    # "Input y contains NaN" deep inside the CATE estimation before
    "a reward of 1e308": (
        lambda d: ["discover", "--data", str(_dataset(d / "d.csv", 1e308)), "--out", str(d / "r"), "--quiet"],
        "d.csv: column 'Reward' has 1 absurdly large (|value| > 1e+06) value(s) in 300 rows (first at row 7: 1e+308)",
    ),
}


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _table(path: Path) -> Path:
    make_patient("default").save(path)
    return path


@pytest.mark.parametrize("case", list(FILE_CASES))
def test_unusable_files_get_a_one_line_error_naming_the_file(tmp_path, capsys, case):
    build, message = FILE_CASES[case]
    line = _error(capsys, build(tmp_path))
    assert line.startswith("crl-sb3: error: ") and message in line, line
    assert str(tmp_path) in line  # the file is named with the path the user gave


# --- anything else the OS refuses: one line, rc 2 -------------------------------------------


def test_an_unexpected_os_error_is_one_line(capsys, monkeypatch):
    def refused(args: object) -> int:
        raise PermissionError(13, "Permission denied", "/results/locked")

    monkeypatch.setattr(calibration, "handle", refused)
    assert _error(capsys, ["calibration"]) == "crl-sb3: error: Permission denied: /results/locked"


def test_a_path_under_a_file_is_one_line(tmp_path, capsys):
    # override --out under an existing file: NotADirectoryError / FileExistsError tracebacks before
    (tmp_path / "afile").write_text("keep")
    prior = _prior(tmp_path / "p.json")
    (tmp_path / "o.json").write_text(json.dumps({"NR_Neg_Yes": "Comfort"}))
    argv = [
        "override",
        "--prior",
        str(prior),
        "--overrides",
        str(tmp_path / "o.json"),
        "--out",
        str(tmp_path / "afile" / "p.json"),
    ]
    line = _error(capsys, argv)
    assert "afile" in line
    assert (tmp_path / "afile").read_text() == "keep"


def test_the_backend_error_keeps_its_own_code(capsys, monkeypatch):
    from crl_sb3.deploy.dialogue import BackendError

    def failing(args: object) -> int:
        raise BackendError("connection refused")

    monkeypatch.setattr(calibration, "handle", failing)
    assert main(["calibration"]) == 3
    assert "the chat backend failed: connection refused" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--backend", "dqn", "--engine", "numba"], "the compiled engine runs the tabular backend"),
        (["train", "--timesteps", "500"], "the compiled engine counts epochs: use --epochs, or --engine sb3"),
        (
            ["chat", "--backend", "openai", "--simulate", "--model", "m"],
            "--backend openai needs --base-url and --model",
        ),
    ],
)
def test_refused_combinations_cost_no_work_first(tmp_path, capsys, monkeypatch, argv, message):
    # before: a 20,000-step causal discovery (train) or a 1,500-epoch training (chat) ran, then the error
    from crl_sb3 import harness

    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the arguments were checked")

    monkeypatch.setattr(harness, "learned_prior", no_work)
    monkeypatch.setattr(chat, "policy_table", no_work)
    if argv[0] == "chat":
        argv = [*argv, "--out", str(tmp_path / "c")]
    assert message in _error(capsys, argv)
