"""``crl-sb3 reproduce`` end to end: the quick config, every output, and resume after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from crl_sb3.cli import main
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.reproduce.claims import HEADLINE, NOT, PARTLY, REPRODUCED, VERSIONS
from crl_sb3.reproduce.config import load_config
from crl_sb3.reproduce.figures import METRIC_FIGURES
from crl_sb3.reproduce.stages.sweep import variant_name

#: every claim of the paper the report must name (docs/reproduction.md)
CLAIM_KEYS = {
    "early_rl_only",
    "cumulative_reward",
    "rl_catches_up",
    "dag_limited",
    "strategy_rl_highest",
    "high_return_share",
    "low_return_share",
    "episode_length",
    "dag",
    "cate_examples",
    "robustness",
    # judged first by the second reproduction (issue 15)
    "early_strategy",
    "sample_efficiency",
    "desirable_states",
    "generalization",
}
ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick") / "results"
    rc = main(["reproduce", "--config", "quick", "--out", str(out), "--quiet"])
    assert rc == 0
    return out


def test_quick_config_end_to_end_writes_every_output(quick_run, capsys):
    out = quick_run
    summary = json.loads((out / "summary.json").read_text())
    assert {c["key"] for c in summary["claims"]} >= CLAIM_KEYS
    assert {c["verdict"] for c in summary["claims"]} <= {REPRODUCED, PARTLY, NOT}
    # every curve claim under every criteria set, at every seed count: nothing of the earlier verdicts is hidden
    judged = {(c["key"], c["criteria"], c["track"]) for c in summary["claims"]}
    for key in ("early_rl_only", "rl_catches_up", "low_return_share"):
        for criteria in VERSIONS:
            for track in ("tabular", "tabular@5", "dqn"):
                assert (key, criteria, track) in judged
    assert {r["key"] for r in summary["ensemble"]} >= {"early_rl_only", "desirable_states"}
    assert all(r["fits"] == 1 for r in summary["ensemble"])
    # the report gives every claim a section (headline criteria, all seeds) with the other verdicts of the
    # same claim folded under it, and links figures that exist
    report = (out / "report.md").read_text()
    # the window labels follow the config (quick: 50 and 50), never the paper config's 200 / 100
    cfg = yaml.safe_load((out / "config.yaml").read_text())["statistics"]
    assert f"first-{cfg['early_epochs']}-epochs window" in report
    assert f"last-{cfg['final_epochs']}-epochs window" in report
    assert "first-200-epochs" not in report and "last-100-epochs" not in report
    for c in summary["claims"]:
        lead = c["criteria"] == HEADLINE and "@" not in c["track"]
        if lead:
            assert f"## {c['title']}" in report and c["verdict"] in report
        else:
            seeds = f", {c['track'].split('@')[1]} seeds" if "@" in c["track"] else ""
            assert f"<summary>{c['criteria']} criteria{seeds}: {c['verdict']}</summary>" in report
        for fig in c["figures"]:
            assert (out / fig).is_file(), fig
            if lead:
                assert f"]({fig})" in report
    # every figure of the paper, PNG and SVG, both tracks and modes
    stems = {"dag", "cate_table", "sweep"}
    for track in ("tabular", "dqn"):
        stems |= {f"{track}_sample_efficiency", f"{track}_improvement"}
        for stem, _ in METRIC_FIGURES.values():  # the occupancy figures included
            stems |= {f"{track}_{stem}_{mode}" for mode in MODES}
        stems |= {f"{track}_return_{mode}_first" for mode in MODES}
    for stem in stems:
        png, svg = out / "figures" / f"{stem}.png", out / "figures" / f"{stem}.svg"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
        assert "<svg" in svg.read_text()[:2000], stem
    # the statistics tables parse and hold intervals around their points
    curves = pd.read_csv(out / "stats" / "curves.csv")
    assert set(curves.track) == {"tabular", "dqn"} and set(curves["mode"]) == set(MODES)
    assert set(curves.series) == {"mc", "exact"}
    assert (curves.lo <= curves.iqm + 1e-9).all() and (curves.iqm <= curves.hi + 1e-9).all()
    tab = curves[(curves.track == "tabular") & ~curves.smoothed]
    assert tab.epoch.max() == 200
    summary_table = pd.read_csv(out / "stats" / "summary.csv")
    assert {"jumpstart", "auc_early", "auc_all", "final", "final_eval", "episodes_to_threshold"} <= set(
        summary_table.statistic
    )
    improvement = pd.read_csv(out / "stats" / "improvement.csv")
    assert set(improvement[improvement.versus == "rl"].method) == {"dag", "crl_static", "crl_dynamic"}
    assert improvement.p.between(0, 1).all() and (improvement.lo <= improvement.p).all()
    sweep = pd.read_csv(out / "stats" / "sweep.csv")
    factors = load_config("quick").sweep.factors
    assert set(sweep.variant) == {"baseline"} | {variant_name(f, v) for f, vs in factors.items() for v in vs}
    # the causal review folder, the run arrays and the resolved config
    causal_files = ("report.md", "prior.json", "cate.csv", "graph_lingam.json", "graph_pc.json", "dataset.parquet")
    for name in (*causal_files, "cate_linear.csv", "cate_comparison.json"):
        assert (out / "causal" / name).is_file()
    for m in ("rl", "dag", "crl_static", "crl_dynamic"):
        with np.load(out / "runs" / "tabular" / f"{m}.npz") as data:
            assert data["evaluation"].shape == (10, 200, 2, len(METRICS))
            assert data["final"].shape == (10, 2, len(METRICS))
            assert data["exact"].shape == data["evaluation"].shape and data["greedy"].shape == (10, 200, 18)
            shares = data["final_exact"][..., METRICS.index("share_return_gt_150")]
            assert np.isfinite(shares[:2]).all() and np.isnan(shares[2:]).all()  # evaluation.exact_share_seeds: 2
        assert len(list((out / "runs" / "dqn").glob(f"{m}_seed*.npz"))) == 2
    assert sorted(p.stem for p in (out / "ensemble").glob("*.npz")) == ["fit-01"]
    assert (out / "ablations").is_dir()
    assert (out / "config.yaml").is_file()
    # the world model's experiment: a unit per seed, the long and summary tables, the figure, the report section
    assert len(list((out / "world_model").glob("seed-*.npz"))) == 2
    world = pd.read_csv(out / "stats" / "world_model.csv")
    assert set(world.graph) == {"truth", "pc", "lingam", "wrong", "empty", "unfactored"}
    assert set(world["size"]) == {500, 2000} and world.share.le(1.0 + 1e-9).all()
    assert (out / "figures" / "world_model_data.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "## The causal world model: data to a good plan" in report
    assert summary["world_model"]["verdict"] in (REPRODUCED, PARTLY, NOT)
    # the learners that plan, and the failure claim on each ensemble fit with the multi-step prior
    for row in ("| crl_model (pc) |", "| dyna (pc) |", "| rl |", "| crl_dynamic |"):
        assert row in report
    assert sorted(p.stem for p in (out / "world_model_ensemble").glob("*.npz")) == ["fit-01"]
    assert "**Across the simulator ensemble**" in report and "| fit-01 |" in report
    assert set(summary["world_model"]["failure_ensemble"]) == {"fit-01"}


def test_tensorboard_curves_match_the_run_arrays(quick_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = quick_run
    run = out / "tensorboard" / "tabular" / "crl_dynamic_seed1"
    acc = EventAccumulator(str(run))
    acc.Reload()
    with np.load(out / "runs" / "tabular" / "crl_dynamic.npz") as data:
        evaluation = data["evaluation"][1]
    events = acc.Scalars("crl/eval/rl_only/mean_return")
    assert [e.step for e in events] == list(range(200))
    np.testing.assert_allclose([e.value for e in events], evaluation[:, 0, 0], rtol=1e-6)  # float32 in the file
    w = [e.value for e in acc.Scalars("crl/w_rl")]
    assert w[0] == pytest.approx(0.2 + 0.5 / 200, abs=1e-6) and w[-1] == pytest.approx(0.7)
    dqn_runs = list((out / "tensorboard" / "dqn").iterdir())
    assert len(dqn_runs) == 8


@pytest.mark.slow  # ~20 s: redraws every figure (CI runs it: make test)
def test_a_rerun_resumes_everything_without_recomputing(quick_run, capsys):
    folders = ("runs", "world_model", "world_model_ensemble", "replications")
    stamps = {p: p.stat().st_mtime_ns for d in folders for p in (quick_run / d).rglob("*.npz")}
    stamps[quick_run / "causal" / "dataset.parquet"] = (quick_run / "causal" / "dataset.parquet").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["reproduce", "--config", "quick", "--out", str(quick_run), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "causal: done earlier" in err and "(4 methods done earlier)" in err and "(8 runs done earlier)" in err
    assert "(1 fits done earlier)" in err and "(5 done earlier)" in err  # the ensemble and the ablations
    assert "(2 seeds done earlier)" in err  # the world model's experiment
    assert "(5 discoveries done earlier)" in err  # the full replications
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


def _arrays(out: Path) -> dict[str, np.ndarray]:
    found = {}
    for p in sorted(out.rglob("*.npz")):
        with np.load(p) as data:
            for k in data.files:
                found[f"{p.relative_to(out)}:{k}"] = data[k]
    return found


def test_a_killed_run_resumes_to_the_same_results(tmp_path, tiny_config):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(whole), "--quiet"]) == 0
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    command = [sys.executable, "-m", "crl_sb3", "reproduce", "--config", str(tiny_config), "--out", str(killed), "-q"]
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    try:
        while not list((killed / "runs" / "tabular").glob("*.npz")):  # part-way: after the first unit of runs
            assert proc.poll() is None, "the run ended before it could be interrupted"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert not (killed / "report.md").exists()
    done_before = {p.name for p in (killed / "runs" / "tabular").glob("*.npz")}
    assert 1 <= len(done_before) < 4
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(killed), "--quiet"]) == 0
    a, b = _arrays(whole), _arrays(killed)
    assert a.keys() == b.keys()
    for k in a:
        if k.endswith(":seconds"):
            continue  # wall time
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    for table in ("curves", "summary", "improvement", "sweep"):
        pd.testing.assert_frame_equal(
            pd.read_csv(whole / "stats" / f"{table}.csv"), pd.read_csv(killed / "stats" / f"{table}.csv")
        )
    ja, jb = (json.loads((d / "summary.json").read_text()) for d in (whole, killed))
    assert ja["claims"] == jb["claims"]


@pytest.mark.slow  # ~20 s: three pipeline runs (CI runs it: make test)
def test_a_damaged_or_stale_unit_is_recomputed(tmp_path, tiny_config):
    import yaml

    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(out), "--quiet"]) == 0
    unit = out / "runs" / "tabular" / "dag.npz"
    with np.load(unit) as data:
        before = data["evaluation"].copy()
    unit.write_bytes(b"not an npz")  # a torn or foreign file is never trusted
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(out), "--quiet"]) == 0
    with np.load(unit) as data:
        np.testing.assert_array_equal(data["evaluation"], before)
    doc = yaml.safe_load(tiny_config.read_text())
    doc["tabular"]["learning_rate"] = 0.1  # a changed config recomputes what depends on it
    tiny_config.write_text(yaml.safe_dump(doc))
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(out), "--quiet"]) == 0
    with np.load(unit) as data:
        assert not np.array_equal(data["evaluation"], before)


@pytest.mark.slow  # two pipeline runs of the tiny config (CI runs it: make test)
def test_dqn_engine_switch_recomputes_the_dqn_runs_through_sb3(tmp_path, tiny_config):
    import yaml

    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(out), "--quiet"]) == 0
    units = sorted((out / "runs" / "dqn").glob("*.npz"))
    assert len(units) == 4
    for unit in units:
        with np.load(unit) as data:
            assert "losses" in data.files and data["greedy"].shape == (2, 18)  # the batched engine's
    assert yaml.safe_load((out / "config.yaml").read_text())["dqn"]["engine"] == "batched"
    tabular = {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "tabular").glob("*.npz")}
    assert main(["reproduce", "--config", str(tiny_config), "--out", str(out), "--quiet", "--dqn-engine", "sb3"]) == 0
    for unit in units:
        with np.load(unit) as data:
            assert "losses" not in data.files and data["exact"].shape == (2, 2, 7)  # CRLDQN's, recomputed
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "tabular").glob("*.npz")} == tabular  # kept
    assert yaml.safe_load((out / "config.yaml").read_text())["dqn"]["engine"] == "sb3"
