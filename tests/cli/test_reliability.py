"""The CLI faults of issue 25, section 4: each one refused clearly, before any work, or interrupted in one line."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from crl_sb3.cli import main, options, train
from crl_sb3.envs.spaces import STATE_LABELS
from crl_sb3.priors.causal_prior import CausalPrior

ROOT = Path(__file__).parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the CLI in this process, expect rc 2 and one error line; return it.

    :param capsys: pytest's capture.
    :param argv: the arguments.
    """
    try:
        rc = main(argv)
    except SystemExit as exc:  # parser.error
        rc = int(exc.code or 0)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("crl-sb3: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any training or causal discovery fails the test: the error must come first."""
    from crl_sb3 import harness

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the arguments were checked")

    for name in ("learned_prior", "learned_world_model", "resolve_prior"):
        monkeypatch.setattr(harness, name, refuse)
    for module in (train, options):
        monkeypatch.setattr(module, "resolve_prior", refuse)
        monkeypatch.setattr(module, "run", refuse)
    monkeypatch.setattr(train, "make_model", refuse)


# --- silent before: now refused ---------------------------------------------------------------


def test_policy_persona_with_a_policy_file_is_refused(tmp_path, capsys):
    # before: --persona was ignored silently and the table printed as it was
    from crl_sb3.deploy.policy_table import PolicyTable

    table = tmp_path / "t.json"
    PolicyTable.from_actions([0] * 18).save(table)
    line = _error(capsys, ["policy", "--policy", str(table), "--persona", "severe", "--out", str(tmp_path / "o.json")])
    assert line == (
        f"crl-sb3: error: --persona severe applies to --policy train (the patient it trains on); "
        f"--policy {table} is used as it was saved: leave --persona out"
    )
    assert not (tmp_path / "o.json").exists()


def test_train_save_into_an_existing_folder_is_refused_before_training(tmp_path, capsys, no_work):
    # before: the model was trained, then written to <folder>.zip beside the folder
    folder = tmp_path / "models"
    folder.mkdir()
    line = _error(capsys, ["train", "--epochs", "2", "--save", str(folder)])
    assert line == (
        f"crl-sb3: error: --save {folder}: is a folder (SB3 would write {folder}.zip beside it); give a file name, "
        f"e.g. --save {folder / 'model.zip'}"
    )
    assert not (tmp_path / "models.zip").exists()


# --- vague before: the keyword, the flag's bounds, why --force still refuses ----------------


def test_a_typo_in_train_prior_lists_the_keywords(capsys, no_work):
    # before: "oracel: not found (expected a causal prior .json file)"
    line = _error(capsys, ["train", "--method", "dag", "--prior", "oracel"])
    assert line == (
        "crl-sb3: error: --prior 'oracel': not one of ['discover', 'world_model', 'oracle'] (did you mean "
        "'oracle'?), and no such file (a prior.json or world_model.json)"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--epochs", str(10**12)], "--epochs must be at most 1,000,000, got 1,000,000,000,000"),
        (["discover", "--steps", str(10**12)], "--steps must be at most 10,000,000, got 1,000,000,000,000"),
        (["train", "--engine", "sb3", "--timesteps", str(10**12)], "--timesteps must be at most 1,000,000,000"),
    ],
)
def test_huge_sizes_are_refused_at_validation(tmp_path, capsys, no_work, argv, message):
    # before: a MemoryError after the prior's discovery (train) or at once (discover), as a traceback
    if argv[0] == "discover":
        argv = [*argv, "--out", str(tmp_path / "d")]
    line = _error(capsys, argv)
    assert line.startswith(f"crl-sb3: error: {message}"), line
    assert not (tmp_path / "d").exists()


def test_force_into_a_folder_with_a_foreign_causal_subfolder_says_why_it_still_refuses(tmp_path, capsys):
    # before: "--out .../causal: the folder holds files crl-sb3 did not write (notes.txt); ... or pass --force",
    # to a user who had passed --force, after the lock and the manifest were written
    out = tmp_path / "out"
    (out / "causal").mkdir(parents=True)
    (out / "causal" / "notes.txt").write_text("mine")
    (out / "mine.txt").write_text("mine")
    line = _error(capsys, ["reproduce", "--config", "quick", "--out", str(out), "--force", "--quiet"])
    assert line == (
        f"crl-sb3: error: --out {out}: its subfolder causal/ holds files crl-sb3 did not write (notes.txt), and "
        "reproduce writes its own files in causal/; --force lets crl-sb3 write beside a folder's files, never into "
        "a subfolder of them: move or rename causal/, or choose another --out"
    )
    assert sorted(p.name for p in out.iterdir()) == ["causal", "mine.txt"]  # nothing written, not even a manifest


# --- errors that came after work started --------------------------------------------------------


def test_tensorboard_log_on_a_file_is_refused_before_training(tmp_path, capsys, no_work):
    # before: the run trained, then SB3 failed to create its log folder (or the engine its curves) at the end
    logs = tmp_path / "runs"
    logs.write_text("not a folder")
    line = _error(capsys, ["train", "--epochs", "2", "--tensorboard-log", str(logs)])
    assert line == f"crl-sb3: error: --tensorboard-log {logs}: is a file, not a folder; give a folder (new or existing)"


@pytest.fixture
def readonly_parent() -> Iterator[Path]:
    """A folder nobody but root can write, under a folder everybody can read (the tests run it as nobody)."""
    base = Path(tempfile.mkdtemp(prefix="crl-ro-", dir="/tmp"))
    os.chmod(base, 0o777)
    ro = base / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        yield ro
    finally:
        os.chmod(ro, 0o755)
        subprocess.run(["rm", "-rf", str(base)], check=False)


def _as_unprivileged(argv: list[str], home: Path) -> subprocess.CompletedProcess[str]:
    """Run the CLI as a user without root's right to write anywhere (nobody, when the tests run as root).

    :param argv: the CLI arguments.
    :param home: the user's home and working folder.
    """
    prefix: list[str] = []
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root without setpriv: a read-only folder is writable")
        prefix = [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups"]
    env = {**ENV, "HOME": str(home), "NUMBA_CACHE_DIR": str(home / "numba")}
    if prefix:  # coverage's subprocess measurement would write its data where this user may not
        env = {k: v for k, v in env.items() if not k.startswith("COVERAGE_PROCESS_")}
    return subprocess.run(
        [*prefix, sys.executable, "-m", "crl_sb3", *argv],
        env=env,
        cwd=home,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX permissions and setuid")
@pytest.mark.parametrize(
    ("argv", "what"),
    [
        (["policy", "--out", "{ro}/sub/policy.json"], "--out"),
        (["discover", "--steps", "500", "--quiet", "--out", "{ro}/sub"], "--out"),
        (["train", "--epochs", "2", "--save", "{ro}/model.zip"], "--save"),
    ],
)
def test_an_output_under_a_read_only_parent_is_refused_before_any_work(readonly_parent, argv, what):
    # before: the policy was trained (11 s), the data collected, the model trained, then PermissionError
    home = readonly_parent.parent
    argv = [a.format(ro=readonly_parent) for a in argv]
    given = next(a for a in argv if a.startswith(str(readonly_parent)))
    started = time.perf_counter()
    proc = _as_unprivileged(argv, home)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"crl-sb3: error: {what} {given}: its parent {readonly_parent} is not writable (permission denied); "
        "choose a folder you can write, e.g. under your home folder"
    )
    assert "Traceback" not in proc.stderr and "training" not in proc.stderr
    assert time.perf_counter() - started < 60


# --- two discovers on one folder -------------------------------------------------------------------


def test_a_second_discover_on_one_folder_is_refused_at_once(tmp_path, capsys):
    # before: the lock was taken only for the final write, so both runs did all their work
    out = tmp_path / "review"
    argv = ["discover", "--steps", "3000", "--refute-simulations", "0", "--quiet", "--out", str(out)]
    first = subprocess.Popen(
        [sys.executable, "-m", "crl_sb3", *argv], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / ".crl-sb3.lock-owner.json").exists():
            assert first.poll() is None, "the first discover ended before it took the lock"
            assert time.monotonic() < deadline, "the first discover did not take the lock when it started"
            time.sleep(0.05)
        started = time.perf_counter()
        line = _error(capsys, argv)
        assert time.perf_counter() - started < 5
        assert line.startswith(f"crl-sb3: error: {out} is in use by crl-sb3 discover (pid {first.pid} on ")
        assert line.endswith("; wait for it to finish, or use another --out")
    finally:
        first.kill()
        first.wait()


def test_a_failed_discover_leaves_no_folder_behind(tmp_path, capsys):
    # the folder the lock creates is removed again when the run fails
    out = tmp_path / "review"
    data = tmp_path / "d.csv"
    data.write_text("RP_t\n1\n")
    line = _error(capsys, ["discover", "--data", str(data), "--quiet", "--out", str(out)])
    assert str(data) in line
    assert not out.exists()


# --- Ray missing: one line ---------------------------------------------------------------------


def test_the_ray_executor_without_ray_is_one_line(tmp_path):
    # before: a traceback ending in "ImportError: the Ray executor needs Ray: pip install 'crl-sb3[ray]'"
    shim = tmp_path / "shim"
    shim.mkdir()
    (shim / "sitecustomize.py").write_text("import sys\nsys.modules['ray'] = None  # `import ray` fails\n")
    from tests.reproduce.conftest import quick_doc

    doc = quick_doc()
    doc["executor"]["kind"] = "ray"
    config = tmp_path / "ray.yaml"
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    env = {**ENV, "PYTHONPATH": str(shim) + os.pathsep + ENV["PYTHONPATH"]}
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "crl_sb3", "reproduce", "--config", str(config), "--out", str(out), "-q"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert (
        proc.stderr
        == "crl-sb3: error: `crl-sb3 reproduce` needs 'ray', which is not installed: pip install 'crl-sb3[ray]'\n"
    )
    assert not out.exists()


# --- Ctrl-C: exit 130 with one line --------------------------------------------------------------


def _interrupt(argv: list[str], marker: str, delay: float = 0.5, prelude: str = "") -> tuple[int, str]:
    """Start the CLI, and once ``marker`` is on its stderr (it is working), press Ctrl-C: SIGINT to its
    whole process group, as a terminal does. Returns the exit code and stderr.

    :param argv: the CLI arguments.
    :param marker: what the command writes to stderr once it works.
    :param delay: seconds between the marker and the signal.
    :param prelude: Python run before the CLI (to slow a step down).
    """
    code = f"import sys\n{prelude}\nfrom crl_sb3.cli import main\nsys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert proc.stderr is not None
    seen = ""
    try:
        deadline = time.monotonic() + 120
        while marker not in seen:
            char = proc.stderr.read(1)
            assert char, f"the command ended before it worked: {seen}"
            seen += char
            assert time.monotonic() < deadline
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        seen += proc.stderr.read()
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, seen


def _one_line(err: str) -> str:
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    ours = [line for line in err.splitlines() if line.startswith("crl-sb3:")]
    assert len(ours) == 1, err
    assert err.rstrip().splitlines()[-1] == ours[0]
    return ours[0]


def _tiny_config(path: Path) -> Path:
    doc = {
        "name": "interrupted",
        "causal": {"steps": 2000, "refute_simulations": 0},
        "tabular": {"seeds": 2, "epochs": 200, "episodes_per_epoch": 5},
        "evaluation": {"episodes_per_epoch": 5, "final_episodes": 10},
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_ctrl_c_in_reproduce_is_one_line(tmp_path):
    out = tmp_path / "out"
    argv = ["reproduce", "--config", str(_tiny_config(tmp_path / "c.yaml")), "--out", str(out), "-q"]
    rc, err = _interrupt(argv, "causal: ")
    assert rc == 130
    assert _one_line(err) == (
        f"crl-sb3: interrupted; the finished units are kept in {out}: rerun the same command to resume "
        "(the finished units are skipped)"
    )


def test_ctrl_c_in_discover_is_one_line_and_leaves_nothing(tmp_path):
    out = tmp_path / "review"
    rc, err = _interrupt(["discover", "--steps", "3000", "--out", str(out)], "collect")
    assert rc == 130
    assert _one_line(err.replace("\r", "\n")) == (
        f"crl-sb3: interrupted; nothing was written to {out} (discover writes its files only at the end): "
        "rerun the command"
    )
    assert not out.exists()


def test_ctrl_c_in_train_is_one_line(tmp_path):
    model = tmp_path / "m.zip"
    rc, err = _interrupt(["train", "--epochs", "20", "--save", str(model)], "learning the causal prior")
    assert rc == 130
    assert _one_line(err) == (
        f"crl-sb3: interrupted; nothing was saved (--save {model} is written when training ends): rerun the "
        "command (a training run does not resume)"
    )
    assert not model.exists()


def test_ctrl_c_in_override_is_one_line_and_keeps_the_prior(tmp_path):
    prior = tmp_path / "p.json"
    CausalPrior({label: "EasyPrompt" for label in STATE_LABELS}).save(prior)
    before = prior.read_bytes()
    overrides = tmp_path / "o.json"
    overrides.write_text('{"NR_Neg_Yes": "Comfort"}')
    # the override itself takes milliseconds: slowed down so that Ctrl-C lands while it works
    prelude = (
        "import time\nfrom crl_sb3.priors.causal_prior import CausalPrior\n_w = CausalPrior.with_overrides\n"
        "def slow(self, o):\n    print('overriding', file=sys.stderr, flush=True)\n    time.sleep(30)\n"
        "    return _w(self, o)\nCausalPrior.with_overrides = slow"
    )
    rc, err = _interrupt(["override", "--prior", str(prior), "--overrides", str(overrides)], "overriding", 0.2, prelude)
    assert rc == 130
    assert _one_line(err) == (
        f"crl-sb3: interrupted; {prior} is unchanged (it is replaced in one atomic step): rerun the command"
    )
    assert prior.read_bytes() == before
