"""``python -m crl_sb3.zoo``: every bad input is one ``python -m crl_sb3.zoo: error: ...`` line and exit
status 2, before the zoo runs (the real RL Zoo; in this process, through the entry's ``main``, and
in a subprocess for what only a process shows: the exit status, the traceback, Ctrl-C)."""

import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("rl_zoo3", reason="the RL Zoo is in the zoo extra")

import crl_sb3
from crl_sb3.zoo.entry import INTERRUPTED, main, what_was_kept
from crl_sb3.zoo.validate import MAX_BATCH_SIZE, MAX_BUFFER_SIZE, MAX_TIMESTEPS

ROOT = Path(__file__).resolve().parents[2]
ENV = "ReminiscenceTherapy-v0"
PREFIX = "python -m crl_sb3.zoo: error: "
#: a small valid entry (200 steps: what today's code trains when it accepts a bad value)
BASE = f"""{ENV}:
  n_timesteps: 200
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 1000
  learning_starts: 50
  batch_size: 16
  gamma: 0.95
  train_freq: 4
  target_update_interval: 100
  method: crl_dynamic
  prior: oracle
  rule: default
"""
WHERE = f"(bad.yml, entry {ENV})"
CARTPOLE = """CartPole-v1:
  n_timesteps: 200
  policy: MlpPolicy
  learning_starts: 50
  method: dag
  prior: oracle
"""
HUGE = "a" * 5_000_000
#: stops a run after two episodes (without the checks, a run of 10**12 steps would start and not end)
STOP = "callback: [{stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes: {max_episodes: 2}}]"


def edited(old: str, new: str) -> str:
    """BASE with one line replaced (``old`` must be in it)."""
    assert old in BASE
    return BASE.replace(old, new)


def added(line: str) -> str:
    """BASE with one more key."""
    return BASE + f"  {line}\n"


#: (id, the file's text or bytes, extra arguments, the exact message after the prefix)
BAD_ENTRIES = [
    (
        "prior_of_17_actions",
        edited("prior: oracle", "prior: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"),
        [],
        f"hyperparameter 'prior' {WHERE} [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1] does not fit --env "
        f"{ENV}: a prior must give one action per state, shape (18,), got shape (17,)",
    ),
    (
        "rl_epsilon_2",
        added("rl_epsilon: 2"),
        [],
        f"hyperparameter 'rl_epsilon' {WHERE} must be a number in [0, 1], got 2",
    ),
    (
        "horizon_minus_5",
        added("horizon: -5"),
        [],
        f"hyperparameter 'horizon' {WHERE} must be a positive integer (timesteps) or null (the run's length), got -5",
    ),
    (
        "horizon_unit_days",
        added("horizon_unit: days"),
        [],
        f"hyperparameter 'horizon_unit' {WHERE} must be one of timesteps, episodes, got 'days'",
    ),
    (
        "horizon_unit_typo",
        added("horizon_unit: episods"),
        [],
        f"hyperparameter 'horizon_unit' {WHERE} must be one of timesteps, episodes, got 'episods'. "
        "Did you mean 'episodes'?",
    ),
    (
        "gamma_2",
        edited("gamma: 0.95", "gamma: 2"),
        [],
        f"hyperparameter 'gamma' {WHERE} must be a number in [0, 1], got 2",
    ),
    (
        "unknown_callback",
        added("callback: nowhere.Callback"),
        [],
        f"hyperparameter 'callback' {WHERE} 'nowhere.Callback' cannot be imported (ModuleNotFoundError: No module "
        "named 'nowhere')",
    ),
    (
        "callback_not_a_callback",
        added("callback: crl_sb3.CRLDQN"),
        [],
        f"hyperparameter 'callback' {WHERE} 'crl_sb3.CRLDQN' is not an SB3 callback class (a BaseCallback)",
    ),
    (
        "prior_typo_oracel",
        edited("prior: oracle", "prior: oracel"),
        [],
        f"hyperparameter 'prior' {WHERE} unknown prior: 'oracel'. Did you mean 'oracle'? Give one of oracle, discover, "
        "the path of a prior.json (written by `crl-sb3 discover`), or a list of one action per state (-1 = none)",
    ),
    (
        "method_typo",
        edited("method: crl_dynamic", "method: crl_dynamc"),
        [],
        f"hyperparameter 'method' {WHERE} unknown method 'crl_dynamc'. Did you mean 'crl_dynamic'? Known methods: rl, "
        "dag, crl_static, crl_dynamic, model, crl_model, dyna",
    ),
    (
        "prior_of_5_mb",
        edited("prior: oracle", f"prior: {HUGE}"),
        [],
        f"hyperparameter 'prior' {WHERE} unknown prior: {'a' * 80!r}... (5,000,000 characters). Give one of oracle, "
        "discover, the path of a prior.json (written by `crl-sb3 discover`), or a list of one action per state "
        "(-1 = none)",
    ),
    (
        "n_timesteps_minus_1",
        edited("n_timesteps: 200", "n_timesteps: -1"),
        [],
        f"hyperparameter 'n_timesteps' {WHERE} must be a whole number from 1 to {MAX_TIMESTEPS:,}, got -1",
    ),
    (
        "n_timesteps_10_to_12",
        edited("n_timesteps: 200", "n_timesteps: 1000000000000") + f"  {STOP}\n",
        [],
        f"hyperparameter 'n_timesteps' {WHERE} must be a whole number from 1 to {MAX_TIMESTEPS:,}, got 1000000000000",
    ),
    (
        "batch_size_1e12",
        edited("batch_size: 16", "batch_size: 1e12"),
        [],
        f"hyperparameter 'batch_size' {WHERE} must be an integer from 1 to {MAX_BATCH_SIZE:,}, got '1e12' (YAML "
        "reads a number like 1e5 without a dot as text: write 100000, 1.0e+5 or !!float 1e5)",
    ),
    (
        "buffer_size_1e15",
        edited("buffer_size: 1000", "buffer_size: 1.0e+15"),
        [],
        f"hyperparameter 'buffer_size' {WHERE} must be an integer from 1 to {MAX_BUFFER_SIZE:,}, got "
        "1000000000000000.0",
    ),
    (
        "buffer_size_10_to_15_params",
        BASE,
        ["-params", "buffer_size:10**15"],
        f"hyperparameter 'buffer_size' (-params) must be an integer from 1 to {MAX_BUFFER_SIZE:,}, got "
        "1000000000000000",
    ),
    (
        "batch_size_10_to_12_params",
        BASE,
        ["-params", "batch_size:10**12"],
        f"hyperparameter 'batch_size' (-params) must be an integer from 1 to {MAX_BATCH_SIZE:,}, got 1000000000000",
    ),
    (
        "n_10_to_12",
        added(STOP),
        ["-n", str(10**12)],
        f"-n 1,000,000,000,000: at most {MAX_TIMESTEPS:,} timesteps (see docs/zoo.md)",
    ),
    (
        "duplicate_key",
        edited("gamma: 0.95", "gamma: 0.95\n  gamma: 0.5"),
        [],
        "--conf-file 'bad.yml': key 'gamma' is given twice (lines 8 and 9); the zoo would silently keep the last one",
    ),
    (
        "duplicate_entry",
        BASE + BASE,
        [],
        f"--conf-file 'bad.yml': key '{ENV}' is given twice (lines 1 and 14); the zoo would silently keep the last one",
    ),
    (
        "prior_oracle_on_cartpole",
        CARTPOLE,
        ["--env", "CartPole-v1"],
        "hyperparameter 'prior' (bad.yml, entry CartPole-v1) 'oracle' is computed for ReminiscenceTherapy-v0 (one "
        "robot action per state of its 18 states); --env CartPole-v1 has observation space Box([-4.8 -inf "
        "-0.41887903 -inf], [4.8 inf 0.41887903 inf], (4,), float32) and action space Discrete(2): give a list of one "
        "action per state (a Discrete observation space), or use method: rl without a prior",
    ),
    (
        "params_without_inner_quotes",
        BASE,
        ["-params", "prior:oracle"],
        "-params 'prior:oracle': the zoo evaluates each value as Python and 'oracle' is not one (NameError: name "
        "'oracle' is not defined); a string needs inner quotes, e.g. prior:\"'oracle'\"",
    ),
    (
        "seed_2_to_40",
        BASE,
        ["--seed", str(2**40)],
        "--seed 1099511627776: seeds are 0 .. 2**32 - 1 = 4,294,967,295 (negative: a random one)",
    ),
    (
        "unknown_env",
        BASE,
        ["--env", "ReminiscenceTherapyy-v0"],
        "unknown --env 'ReminiscenceTherapyy-v0': no env of that id is registered. Did you mean "
        "'ReminiscenceTherapy-v0'?",
    ),
]

#: (id, the file's content, the exact message after the prefix)
BAD_FILES = [
    (
        "not_yaml",
        "a: [1\n",
        "--conf-file 'bad.yml' is not valid YAML: expected ',' or ']', but got '<stream end>' (line 2, column 1)",
    ),
    (
        "empty",
        "",
        "--conf-file 'bad.yml' is empty: it needs an entry per env id (ReminiscenceTherapy-v0: {policy: MlpPolicy, "
        "n_timesteps: 20000, ...})",
    ),
    (
        "comments_only",
        "# nothing yet\n",
        "--conf-file 'bad.yml' is empty: it needs an entry per env id (ReminiscenceTherapy-v0: {policy: MlpPolicy, "
        "n_timesteps: 20000, ...})",
    ),
    (
        "a_list",
        "- 1\n- 2\n",
        "--conf-file 'bad.yml' holds a list, not a mapping of env ids to hyperparameters (ReminiscenceTherapy-v0: "
        "{policy: MlpPolicy, n_timesteps: 20000, ...})",
    ),
    (
        "not_utf8",
        BASE.encode() + b"  # caf\xe9\n",
        "--conf-file 'bad.yml' is not UTF-8 text (byte 0xe9 at offset 266): save it as UTF-8",
    ),
    (
        "binary",
        b"\x7fELF\x02\x01\x01\x00\x00\x00" * 30,
        "--conf-file 'bad.yml' is a binary file (it holds NUL bytes), not YAML text",
    ),
    (
        "no_entry_for_the_env",
        CARTPOLE,
        f"--conf-file 'bad.yml' has no entry for --env '{ENV}' (nor a 'default' one). Its entries: 'CartPole-v1'",
    ),
    (
        "entry_not_a_mapping",
        f"{ENV}: 5\n",
        f"--conf-file 'bad.yml': entry '{ENV}' is an integer (5), not a mapping of hyperparameters",
    ),
    (
        "no_policy",
        BASE.replace("  policy: MlpPolicy\n", ""),
        f"--conf-file 'bad.yml': entry '{ENV}' has no 'policy' (the zoo needs it)",
    ),
]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A fresh folder as the working directory (the messages show the paths as given)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run_main(capsys, *args: str) -> tuple[int, str]:
    """``main`` on ``args``: its status and stderr."""
    status = main(list(args))
    return status, capsys.readouterr().err


def assert_one_line_error(status: int, err: str, message: str) -> None:
    assert "Traceback" not in err
    assert err == PREFIX + message + "\n"
    assert status == 2


def train_args(*extra: str) -> list[str]:
    return ["train", "--algo", "crl_dqn", "--env", ENV, "-conf", "bad.yml", "--eval-freq", "-1", "--seed", "0",
            "-f", "logs", "--verbose", "0", *extra]  # fmt: skip


def write(path: Path, content: str | bytes) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")


@pytest.mark.parametrize(("content", "extra", "message"), [c[1:] for c in BAD_ENTRIES], ids=[c[0] for c in BAD_ENTRIES])
def test_a_bad_hyperparameter_is_one_line_before_the_zoo_runs(workdir, capsys, content, extra, message):
    write(workdir / "bad.yml", content)
    status, err = run_main(capsys, *train_args(*extra))
    assert_one_line_error(status, err, message)
    assert not (workdir / "logs").exists()  # before the zoo made its log folder


@pytest.mark.parametrize(("content", "message"), [c[1:] for c in BAD_FILES], ids=[c[0] for c in BAD_FILES])
def test_a_bad_hyperparameter_file_is_one_line_before_the_zoo_runs(workdir, capsys, content, message):
    write(workdir / "bad.yml", content)
    status, err = run_main(capsys, *train_args())
    assert_one_line_error(status, err, message)
    assert not (workdir / "logs").exists()


def test_an_unknown_key_names_the_close_one_and_lists_the_keys(workdir, capsys):
    write(workdir / "bad.yml", added("learning_rat: 0.01"))
    status, err = run_main(capsys, *train_args())
    head = (
        f"{PREFIX}hyperparameter 'learning_rat' {WHERE} is not a key of --algo crl_dqn (CRLDQN) nor of the zoo. "
        "Did you mean 'learning_rate'? The keys: policy, n_timesteps, n_envs, "
    )
    assert err.startswith(head) and err.count("\n") == 1 and "Traceback" not in err
    assert ", rl_epsilon, horizon, horizon_unit" in err and status == 2


def test_a_key_the_zoo_sets_itself_is_named(workdir, capsys):
    write(workdir / "bad.yml", added("seed: 3"))
    status, err = run_main(capsys, *train_args())
    assert_one_line_error(
        status, err, f"hyperparameter 'seed' {WHERE} is set by the zoo from --seed: drop it from the hyperparameters"
    )


def test_a_conf_file_that_is_a_folder(workdir, capsys):
    (workdir / "bad.yml").mkdir()
    status, err = run_main(capsys, *train_args())
    assert_one_line_error(status, err, "--conf-file 'bad.yml' is a folder, not a hyperparameter file")


def test_a_conf_file_that_is_not_yaml_nor_python(workdir, capsys):
    write(workdir / "hyper.txt", BASE)
    status, err = run_main(capsys, *train_args("-conf", "hyper.txt"))
    assert_one_line_error(
        status,
        err,
        "--conf-file 'hyper.txt' is not a .yml, .yaml or .py file: the zoo reads a YAML file (.yml, .yaml), a Python "
        "file (.py) or a Python module (a dotted name) that defines `hyperparams`",
    )


# -- trained agents: -i for train, the model enjoy loads ---------------------------------------


@pytest.fixture
def qlearning_zip(workdir):
    path = workdir / "q.zip"
    crl_sb3.QLearning("TabularPolicy", ENV).save(path)
    return path


def test_a_qlearning_zip_given_to_crl_dqn(workdir, capsys, qlearning_zip):
    write(workdir / "bad.yml", BASE)
    status, err = run_main(capsys, *train_args("-i", "q.zip"))
    assert_one_line_error(
        status, err, "-i 'q.zip' holds a tabular QLearning model (a Q-table), which --algo crl_dqn cannot load: use "
        "--algo qlearning"
    )  # fmt: skip
    assert not (workdir / "logs").exists()


def test_a_corrupt_zip_given_to_train(workdir, capsys, qlearning_zip):
    write(workdir / "bad.yml", BASE)
    (workdir / "corrupt.zip").write_bytes(qlearning_zip.read_bytes()[:100])
    status, err = run_main(capsys, *train_args("-i", "corrupt.zip"))
    assert_one_line_error(status, err, "-i 'corrupt.zip' is not a zip file (corrupt or truncated?)")
    with zipfile.ZipFile(workdir / "other.zip", "w") as archive:
        archive.writestr("notes.txt", "hello")
    status, err = run_main(capsys, *train_args("-i", "other.zip"))
    assert_one_line_error(
        status, err, "-i 'other.zip' is a zip but not a saved SB3 model (it has no 'data' and 'policy.pth')"
    )


def test_enjoy_without_a_log_folder(workdir, capsys):
    status, err = run_main(capsys, "enjoy", "--algo", "crl_dqn", "--env", ENV, "-f", "nowhere", "--no-render")
    assert_one_line_error(
        status, err, f"-f 'nowhere': no such log folder (train first: python -m crl_sb3.zoo train --algo crl_dqn "
        f"--env {ENV} -f nowhere)"
    )  # fmt: skip


def test_enjoy_of_a_corrupt_or_foreign_model(workdir, capsys, qlearning_zip):
    run = workdir / "logs" / "crl_dqn" / f"{ENV}_1"
    run.mkdir(parents=True)
    (run / f"{ENV}.zip").write_bytes(qlearning_zip.read_bytes()[:100])
    args = ("enjoy", "--algo", "crl_dqn", "--env", ENV, "-f", "logs", "--no-render", "-n", "5")
    status, err = run_main(capsys, *args)
    assert_one_line_error(
        status, err, f"the model 'logs/crl_dqn/{ENV}_1/{ENV}.zip' is not a zip file (corrupt or truncated?)"
    )
    (run / f"{ENV}.zip").write_bytes(qlearning_zip.read_bytes())
    status, err = run_main(capsys, *args)
    assert_one_line_error(
        status, err, f"the model 'logs/crl_dqn/{ENV}_1/{ENV}.zip' holds a tabular QLearning model (a Q-table), "
        "which --algo crl_dqn cannot load: use --algo qlearning"
    )  # fmt: skip
    status, err = run_main(capsys, "enjoy", "--algo", "crl_qrdqn", "--env", ENV, "-f", "logs", "--no-render")
    assert_one_line_error(status, err, "-f 'logs' has no --algo crl_qrdqn runs: no folder 'logs/crl_qrdqn' (it holds "
                          "runs of: crl_dqn)")  # fmt: skip


# -- in a process of its own ------------------------------------------------------------------


def zoo_process(cwd: Path, *args: str) -> subprocess.Popen[str]:
    """``python -m crl_sb3.zoo <args>``, with Ctrl-C (SIGINT) delivered as in a terminal."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(
        [sys.executable, "-m", "crl_sb3.zoo", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # (a background job ignores it)
    )


def test_the_process_prints_one_line_and_exits_2(workdir):
    write(workdir / "bad.yml", edited("gamma: 0.95", "gamma: 2"))
    process = zoo_process(workdir, *train_args())
    out, err = process.communicate(timeout=300)
    assert "Traceback" not in err
    assert err == f"{PREFIX}hyperparameter 'gamma' {WHERE} must be a number in [0, 1], got 2\n"
    assert process.returncode == 2
    assert not (workdir / "logs").exists()


def test_ctrl_c_in_train_keeps_the_model_and_exits_130(workdir):
    process = zoo_process(workdir, "train", "--algo", "crl_dqn", "--env", ENV, "-n", "1000000", "--eval-freq", "-1",
                          "--seed", "0", "-f", "logs")  # fmt: skip
    assert process.stdout is not None
    for line in process.stdout:  # SB3's console table: training is under way
        if "total_timesteps" in line:
            break
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    model = Path("logs") / "crl_dqn" / f"{ENV}_1" / f"{ENV}.zip"
    assert "Traceback" not in err
    assert process.returncode == INTERRUPTED
    [line] = err.splitlines()
    loaded = crl_sb3.CRLDQN.load(workdir / model)  # the model trained so far
    steps = loaded.num_timesteps
    assert 0 < steps < 1_000_000
    assert line == (
        f"python -m crl_sb3.zoo: interrupted after {steps:,} timesteps: the model trained so far is saved in {model}; "
        f"continue training with -i {model}"
    )


def test_what_an_interrupted_train_kept(tmp_path, qlearning_zip):
    assert (
        what_was_kept(set(), ENV, during_training=False) == "interrupted before training started: nothing was written"
    )
    run = tmp_path / "logs" / "crl_dqn" / f"{ENV}_1"
    (run / ENV).mkdir(parents=True)
    assert what_was_kept({run}, ENV, during_training=False) == (
        f"interrupted before training started: no model was saved ({run} holds the run's config only)"
    )
    (run / f"{ENV}.zip").write_bytes(qlearning_zip.read_bytes()[:100])
    assert what_was_kept({run}, ENV, during_training=True) == (
        f"interrupted: {run / ENV}.zip is incomplete (interrupted while saving) in {run}; start the run again"
    )
    checkpoint = run / "rl_model_500_steps.zip"
    checkpoint.write_bytes(qlearning_zip.read_bytes())
    assert what_was_kept({run}, ENV, during_training=True) == (
        f"interrupted: {run / ENV}.zip is incomplete (interrupted while saving); the last checkpoint is {checkpoint}: "
        f"continue training with -i {checkpoint}"
    )
