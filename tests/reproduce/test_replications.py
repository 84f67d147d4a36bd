"""Full replications: each seed's own data, graph, prior and runs; resumable; the prior-change statistic."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pandas as pd
import pytest

from crl_sb3.envs.spaces import STATE_LABELS, Action
from crl_sb3.reproduce.analysis import REPLICATED, build_tracks
from crl_sb3.reproduce.config import ConfigError, ReproduceConfig, parse_config
from crl_sb3.reproduce.executors import LocalExecutor
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task
from crl_sb3.reproduce.stages.replication_section import (
    CALIBRATION_TARGETS,
    circular_section,
    prior_changes,
    replication_section,
)
from crl_sb3.reproduce.stages.replications import (
    DISCOVERY_FOLDER,
    RUNS_FOLDER,
    discover_replication,
    run_replications,
)
from crl_sb3.reproduce.workspace import Workspace
from tests.reproduce.conftest import tiny_doc

STEPS = 1500  # enough rows for PC and the CATE, small enough for seconds


@pytest.fixture(scope="module")
def discoveries() -> dict[int, dict[str, np.ndarray]]:
    """Seed 7 twice and seed 8 once."""
    return {
        7: discover_replication("default", STEPS, 7),
        -7: discover_replication("default", STEPS, 7),
        8: discover_replication("default", STEPS, 8),
    }


def test_a_replication_reproduces_its_discovery_bit_for_bit(discoveries):
    a, b = discoveries[7], discoveries[-7]
    assert set(a) == set(b)
    for key in a:
        if key != "seconds":
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert a["prior"].shape == (18,) and a["effects"].shape == (18, 6) and len(a["edges"]) > 0


def test_replications_with_different_seeds_collect_different_data(discoveries):
    assert str(discoveries[7]["dataset_sha256"]) != str(discoveries[8]["dataset_sha256"])
    # different data, so (at this size) different effect estimates
    assert not np.array_equal(discoveries[7]["effects"], discoveries[8]["effects"], equal_nan=True)


@pytest.mark.slow  # the causal stage's review folder (~10 s)
def test_seed_zero_replication_is_the_causal_stage_discovery(tmp_path):
    from crl_sb3.priors import prior_actions, resolve_prior
    from crl_sb3.priors.discover import run_discovery

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_discovery(tmp_path, steps=STEPS, seed=0, refute_simulations=0, progress=False)
    mine = discover_replication("default", STEPS, 0)
    assert np.array_equal(mine["prior"], prior_actions(resolve_prior(tmp_path / "prior.json", "default", 0)))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert str(mine["dataset_sha256"]) == summary["dataset_sha256"]
    table = pd.read_csv(tmp_path / "cate.csv")
    effects = mine["effects"][[STATE_LABELS.index(s) for s in table.state], [Action[a] for a in table.action]]
    np.testing.assert_array_equal(np.where(table.masked, np.nan, table.effect), effects)


def test_the_prior_change_statistic_on_a_constructed_case():
    shared = np.array([0, 3, 4, 5, -1, 0] * 3)
    same = shared.copy()
    one = shared.copy()
    one[1] = 4  # state 1 differs
    two = shared.copy()
    two[1], two[5] = 5, 3  # states 1 and 5 differ
    c = prior_changes(shared, np.stack([same, one, two, one.copy()]))
    expected = np.zeros(18)
    expected[1], expected[5] = 3 / 4, 1 / 4
    np.testing.assert_array_equal(c.differs, expected)
    assert (c.changed, c.distinct, c.replications) == (3, 3, 4)
    assert c.actions[1] == {3: 1, 4: 2, 5: 1} and c.actions[0] == {0: 4}
    with pytest.raises(ValueError, match="replications"):
        prior_changes(shared, shared)
    with pytest.raises(ValueError, match="replications"):
        prior_changes(shared, np.stack([shared[:10]]))


def _config(**replications: object) -> ReproduceConfig:
    doc = copy.deepcopy(tiny_doc())
    doc["causal"]["steps"] = STEPS
    doc["tabular"].update(seeds=3, epochs=12)
    doc["statistics"].update(early_epochs=5, final_epochs=5, smoothing_window=5, verdict_seeds=[2])
    doc["replications"] = {"enabled": True, "seeds": 2, "refute": False, **replications}
    return parse_config(doc)


def test_the_stage_resumes_without_recomputing_saved_units(tmp_path):
    cfg = _config()
    ws = Workspace(tmp_path, cfg)
    messages: list[str] = []
    first = run_replications(ws, LocalExecutor(1), False, messages.append)
    units = sorted(p for p in tmp_path.rglob("*.npz"))
    assert [p.relative_to(tmp_path).as_posix() for p in units] == [
        f"{DISCOVERY_FOLDER}/r000.npz",
        f"{DISCOVERY_FOLDER}/r001.npz",
        f"{RUNS_FOLDER}/r000.npz",
        f"{RUNS_FOLDER}/r001.npz",
    ]
    stamps = {p: p.stat().st_mtime_ns for p in units}
    again = run_replications(ws, LocalExecutor(1), False, messages.append)
    assert "(2 discoveries done earlier)" in messages[-1]
    assert {p: p.stat().st_mtime_ns for p in units} == stamps  # nothing recomputed, nothing rewritten
    for m in cfg.methods:
        for k, v in first.runs[m].items():
            assert np.array_equal(v, again.runs[m][k], equal_nan=True)
    # one replication's runs lost: only it is trained again, alone, to the same arrays as in the batch
    (tmp_path / RUNS_FOLDER / "r001.npz").unlink()
    third = run_replications(ws, LocalExecutor(1), False, messages.append)
    assert (tmp_path / RUNS_FOLDER / "r000.npz").stat().st_mtime_ns == stamps[units[2]]
    for m in cfg.methods:
        for k, v in first.runs[m].items():
            assert np.array_equal(v, third.runs[m][k], equal_nan=True), (m, k)
    # each replication trains at the shared-prior runs' seed k: RL (which ignores the prior) is those runs
    shared = tabular_task(
        tabular_payload(cfg, np.full(18, -1), ["rl"], run_seeds(cfg.seed, 2), cfg.tabular.epochs, None, None)
    )
    assert np.array_equal(shared["evaluation"][0], first.runs["rl"]["evaluation"])
    # and every other method trains with its replication's own prior
    assert first.runs["dag"]["evaluation"].shape[0] == 2
    # a changed discovery setting is a new discovery
    bigger = Workspace(tmp_path, _config(causal_steps=STEPS + 500))
    run_replications(bigger, LocalExecutor(1), False, messages.append)
    assert "(0 discoveries done earlier)" in messages[-1]


def test_the_replicated_track_and_its_paired_shared_series():
    cfg = _config()
    shape = {"evaluation": (3, 12, 2, 7), "final": (3, 2, 7)}
    tabular = {m: {k: np.zeros(s) for k, s in shape.items()} for m in cfg.methods}
    replicated = {m: {k: np.ones((2, *s[1:])) for k, s in shape.items()} for m in cfg.methods}
    tracks = build_tracks(cfg, tabular, None, replicated)
    assert list(tracks) == ["tabular", "tabular@2", REPLICATED]
    assert tracks[REPLICATED].seeds == 2 and tracks[REPLICATED].episodes_per_epoch == cfg.tabular.episodes_per_epoch
    assert list(build_tracks(cfg, tabular)) == ["tabular", "tabular@2"]  # without replications: as before


def test_replications_need_the_learned_prior():
    doc = copy.deepcopy(tiny_doc())
    doc["prior"] = "oracle"
    doc["replications"] = {"enabled": True, "seeds": 2}
    with pytest.raises(ConfigError, match="replications re-run the causal discovery"):
        parse_config(doc)
    doc["replications"]["enabled"] = False
    parse_config(doc)
    doc["replications"] = {"seeds": 2, "steps": 100}
    with pytest.raises(ConfigError, match="steps"):
        parse_config(doc)


def test_the_report_sections():
    from crl_sb3.reproduce.claims import NEW, Claim
    from crl_sb3.reproduce.stages.protocol import ReplicationsResult

    cfg = _config()
    shared = np.zeros(18, dtype=np.int64)
    disc = {
        f"r{k:03d}": {
            "prior": np.where(np.arange(18) == k, 3, 0),
            "edges": np.array(["a -> b"]),
            "shd": np.array(2 + k),
            "seconds": np.array(1.0),
        }
        for k in range(2)
    }
    result = ReplicationsResult([0, 1], disc, {})
    claims = [
        Claim("early_rl_only", "Early (2 seeds)", "p", "reproduced", track="tabular@2", criteria=NEW),
        Claim("early_rl_only", "Early (replicated seeds)", "p", "not reproduced", track=REPLICATED, criteria=NEW),
        Claim("early_rl_only", "Early", "p", "reproduced", track="tabular", criteria=NEW),
    ]
    text = "\n".join(replication_section(cfg, result, shared, claims))
    assert "2 of 2 replications learned a prior that differs" in text and "2 distinct priors" in text
    assert "| NR_Neg_No | EasyPrompt | 50% | EasyPrompt 1, Repeat 1 |" in text
    assert "| Early | R | N | **yes** |" in text and "1 of 1 verdicts change" in text
    assert replication_section(cfg, None, shared, claims) == []
    circular = "\n".join(circular_section(claims))
    assert "- **effect signs**: Repeat and Explain" in circular
    assert "| effect signs | Early | partly: the prior's actions" in circular
    assert {k for _, _, t in CALIBRATION_TARGETS for k in t} >= {"cate_examples", "high_return_share", "dag"}


def test_paper_config_budget_of_the_replications():
    from crl_sb3.reproduce.config import load_config

    rep = load_config("paper").replications
    assert rep is not None and rep.enabled and rep.seeds >= 20 and not rep.refute  # the minimum
