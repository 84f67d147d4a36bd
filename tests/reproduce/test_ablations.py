"""The ablations stage: each prior variant is what it claims, the rule really off, transfer exact, resume."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.effects import CateResult
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.engine.exact import ExactEvaluator, greedy_policies, strategy_policy
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reference import effect_vs_easy
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES, STATE_LABELS
from crl_sb3.envs.truth import NODES, ground_truth_graph
from crl_sb3.priors import oracle_prior
from crl_sb3.priors.variants import (
    CENSUS_OUTCOMES,
    adversarial_prior,
    permuted_dag_census,
    permuted_graph,
    permuted_prior,
    random_prior,
    reported_prior,
)
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.config import parse_config
from crl_sb3.reproduce.executors import LocalExecutor
from crl_sb3.reproduce.runs import method_schedule, run_seeds, tabular_payload, tabular_task
from crl_sb3.reproduce.stages.ablation_figures import ablation_figures
from crl_sb3.reproduce.stages.ablation_section import ablation_section
from crl_sb3.reproduce.stages.ablation_tables import ablation_tables, save_ablation_tables
from crl_sb3.reproduce.stages.ablations import UNIT_LAYOUT, run_ablations
from crl_sb3.reproduce.stages.transfer import transfer_personas
from crl_sb3.reproduce.workspace import Workspace
from tests.reproduce.conftest import quick_doc

RETURN = METRICS.index("mean_return")
OVERRIDE = METRICS.index("override_rate")


def ablation_doc(**ablations: Any) -> dict[str, Any]:
    doc = copy.deepcopy(quick_doc())
    doc["name"] = "ablations-test"
    doc["figures"] = False
    doc["dqn"]["enabled"] = False
    doc["sweep"]["enabled"] = False
    doc["tabular"].update(seeds=3, epochs=12)
    doc["evaluation"].update(episodes_per_epoch=2, final_episodes=2)
    doc["statistics"].update(
        bootstrap_reps=100, early_epochs=4, final_epochs=4, jumpstart_epochs=2, smoothing_window=4, verdict_seeds=[]
    )
    doc.pop("ensemble", None)
    doc["ablations"] = {
        "seeds": 2,
        "priors": ["reported", "random", "adversarial", "permuted_dag"],
        "rule_off": True,
        "transfer": ["mild", "severe"],
        **ablations,
    }
    return doc


def cate_frame(effects: np.ndarray) -> pd.DataFrame:
    """A ``cate.csv`` table (the columns ``CateResult.effects`` reads) with NaN cells masked."""
    rows = [
        {
            "state": STATE_LABELS[s],
            "action": ACTION_NAMES[a],
            "effect": effects[s, a],
            "masked": bool(np.isnan(effects[s, a])),
        }
        for a in range(1, N_ROBOT_ACTIONS)
        for s in range(N_STATES)
    ]
    return pd.DataFrame(rows)


class Spy:
    """A real executor that records the tasks it is given."""

    def __init__(self) -> None:
        self.pool = LocalExecutor(1)
        self.keys: list[str] = []

    def run(self, fn: Any, tasks: Any) -> Any:
        self.keys += [k for k, _ in tasks]
        return self.pool.run(fn, tasks)


@pytest.fixture(scope="module")
def stage(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One ablation stage on a tiny config: its workspace, main runs, result and tables."""
    root = tmp_path_factory.mktemp("ablations")
    cfg = parse_config(ablation_doc())
    ws = Workspace(root, cfg)
    # the causal stage's files the ablations read: a CATE table (the exact effects, two cells masked) and the
    # identification graph (the simulator's truth)
    effects = effect_vs_easy(make_patient(cfg.persona))
    effects[2, 1] = np.nan  # a ModeratePrompt cell: not one the reported prior reads
    effects[5, 4] = np.nan  # an Explain cell: the reported prior says nothing there
    ws.path("causal").mkdir(parents=True)
    cate_frame(effects).to_csv(ws.path("causal", "cate.csv"), index=False)
    CausalGraph.from_truth(ground_truth_graph(make_patient(cfg.persona))).save_json(ws.path("causal", "graph_pc.json"))
    prior = oracle_prior(cfg.persona)
    payload = tabular_payload(cfg, prior, list(cfg.methods), run_seeds(cfg.seed, cfg.tabular.seeds), 12, 1, None)
    result = tabular_task({**payload, "exact_shares": 0})
    tabular = {m: {k: v if k == "seconds" else v[i] for k, v in result.items()} for i, m in enumerate(cfg.methods)}
    logs: list[str] = []
    spy = Spy()
    out = run_ablations(ws, prior, tabular, spy, 1, False, logs.append, census_permutations=20)
    tables = ablation_tables(cfg, out, float(SessionModel(make_patient(cfg.persona)).optimal().value))
    return {
        "cfg": cfg,
        "ws": ws,
        "prior": prior,
        "effects": effects,
        "tabular": tabular,
        "out": out,
        "tables": tables,
        "spy": spy,
        "logs": logs,
    }


# ------------------------------------------------------------------------------------------------ the priors
def test_reported_prior_reads_only_easyprompt_and_the_reported_actions() -> None:
    rng = np.random.default_rng(3)
    effects = rng.normal(size=(N_STATES, N_ROBOT_ACTIONS))
    effects[:, 0] = 0.0
    effects[:, 1] = 10.0  # ModeratePrompt would win everywhere: the reported prior never sees it
    effects[4, [3, 4, 5]] = -1.0  # every reported action worse than the baseline: EasyPrompt
    effects[7, 3] = np.nan  # a masked reported cell: no suggestion
    effects[8, 2] = np.nan  # a masked DifficultPrompt cell: no matter
    effects[9, [3, 4]] = 2.0  # a tie: the lower action, as CausalPrior.from_cate
    got = reported_prior(effects)
    assert set(got.tolist()) <= {-1, 0, 3, 4, 5}
    assert got[4] == 0 and got[7] == -1 and got[9] == 3
    cols = [0, 3, 4, 5]
    for s in set(range(N_STATES)) - {7}:
        assert got[s] == cols[int(np.nanargmax(effects[s, cols]))]
    # read from a cate.csv table, the same
    assert np.array_equal(reported_prior(CateResult(cate_frame(effects)).effects()), got)


def test_the_stage_reads_the_reported_prior_off_the_causal_cate_table(stage: dict[str, Any]) -> None:
    got = stage["out"]["priors"]["reported"]
    effects = stage["effects"]
    assert got[5] == -1  # its Explain cell is masked
    assert got[2] != -1  # a masked ModeratePrompt cell does not matter
    supported = [s for s in range(N_STATES) if s != 5]
    assert np.array_equal(got[supported], np.array([0, 3, 4, 5])[np.argmax(effects[supported][:, [0, 3, 4, 5]], 1)])
    assert np.array_equal(stage["out"]["variants"]["reported"]["prior"], got)  # what it trained with


def test_random_prior_is_reproducible_and_varies_with_the_seed() -> None:
    a, b, c = random_prior(0), random_prior(0), random_prior(1)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.shape == (N_STATES,) and a.min() >= 0 and a.max() < N_ROBOT_ACTIONS
    assert len(set(np.concatenate([random_prior(s) for s in range(5)]).tolist())) == N_ROBOT_ACTIONS


def test_adversarial_prior_is_the_worst_immediate_action() -> None:
    for persona in ("default", "severe"):
        reward = SessionModel(make_patient(persona)).robot_reward
        got = adversarial_prior(persona)
        assert np.array_equal(got, reward.argmin(axis=1))
        assert np.all(reward[np.arange(N_STATES), got] <= reward.min(axis=1))
    assert not np.array_equal(adversarial_prior(), oracle_prior())


def test_permuted_prior_reads_each_state_from_a_seeded_permutation() -> None:
    prior = oracle_prior()
    got, perm = permuted_prior(prior, 0)
    assert sorted(perm.tolist()) == list(range(N_STATES))
    assert np.array_equal(got, prior[perm])
    assert np.array_equal(permuted_prior(prior, 0)[1], perm)
    assert not np.array_equal(permuted_prior(prior, 1)[1], perm)


def test_permuted_graph_relabels_within_the_tiers_and_the_census_counts_every_permutation() -> None:
    truth = CausalGraph.from_truth(ground_truth_graph(make_patient()))
    same = permuted_graph(truth, range(len(NODES)))
    assert sorted(same.directed()) == sorted(truth.directed())
    swap = list(range(len(NODES)))
    i, j = NODES.index("RP_t1"), NODES.index("E_t1")
    swap[i], swap[j] = j, i
    swapped = permuted_graph(truth, swap)
    assert ("A_t", "Reward") in swapped.directed() and ("E_t", "RP_t1") in swapped.directed()
    counts = permuted_dag_census(truth, 6, seed=0)
    assert set(counts) == set(CENSUS_OUTCOMES) and sum(counts.values()) == 6
    assert counts == permuted_dag_census(truth, 6, seed=0)


# ------------------------------------------------------------------------------------------------ the stage
def test_every_variant_trains_its_methods_on_its_prior(stage: dict[str, Any]) -> None:
    out, cfg = stage["out"], stage["cfg"]
    assert list(out["variants"]) == ["reported", "random", "adversarial", "permuted_dag", "rl_reference", "rule_off"]
    for name in ("reported", "random", "adversarial", "permuted_dag"):
        unit = out["variants"][name]
        assert unit["methods"].tolist() == ["dag", "crl_static", "crl_dynamic"]
        assert np.array_equal(unit["prior"], out["priors"][name])
        assert unit["exact"].shape == (3, 2, 12, len(MODES), len(METRICS))
    assert np.array_equal(out["priors"]["random"], random_prior(cfg.seed))
    assert np.array_equal(out["priors"]["adversarial"], adversarial_prior(cfg.persona))
    assert np.array_equal(out["priors"]["permuted_dag"], stage["prior"][out["permutation"]])
    assert sum(out["census"].values()) == 20
    # the DAG-only method follows its prior: the adversarial one does worse than the main runs' prior
    k = MODES.index("strategy")
    adv = out["variants"]["adversarial"]["final_exact"][0, :, k, RETURN]
    assert adv.max() < stage["tabular"]["dag"]["final_exact"][:2, k, RETURN].min()


def test_rl_is_trained_once_and_is_the_main_runs_rl(stage: dict[str, Any]) -> None:
    ref = stage["out"]["variants"]["rl_reference"]
    assert ref["methods"].tolist() == ["rl"]
    # rl never reads the prior: with the same seeds it is the main runs' rl, bit for bit
    assert np.array_equal(ref["exact"][0], stage["tabular"]["rl"]["exact"][:2], equal_nan=True)


def test_rule_off_turns_the_rule_off(stage: dict[str, Any]) -> None:
    off = stage["out"]["variants"]["rule_off"]
    assert off["methods"].tolist() == list(stage["cfg"].methods)
    assert np.all(off["exact"][..., OVERRIDE] == 0.0)
    assert np.all(off["final_exact"][..., OVERRIDE] == 0.0)
    assert np.any(stage["tabular"]["rl"]["exact"][..., OVERRIDE] > 0)  # the main runs: the rule fires
    returns = stage["tables"]["returns"]
    assert (returns[returns.variant == "rule_off"].override_final == 0).all()
    assert (returns[returns.variant == "rule_off"].optimum == stage["out"]["optimal"]["rule_off"]).all()


def test_transfer_values_are_the_exact_values_on_each_persona(stage: dict[str, Any]) -> None:
    out, cfg, tabular, prior = stage["out"], stage["cfg"], stage["tabular"], stage["prior"]
    t = out["transfer"]
    assert t["personas"] == ["default", "mild", "severe"]
    for persona in ("mild", "severe"):
        ev = ExactEvaluator(persona)
        assert t["optimal"][persona] == pytest.approx(SessionModel(make_patient(persona)).optimal().value)
        for m in cfg.methods:
            greedy = tabular[m]["greedy"][:, -1]
            sc = method_schedule(m)
            rl_only = ev.values(greedy_policies(greedy)).metrics
            strategy = ev.values(np.stack([strategy_policy(g, prior, sc.w_rl_end, sc.w_dag_end) for g in greedy]))
            assert np.allclose(t["metrics"][persona][m][:, 0], rl_only, equal_nan=True)
            assert np.allclose(t["metrics"][persona][m][:, 1], strategy.metrics, equal_nan=True)
    # on the training persona: the main runs' own exact final values
    for m in cfg.methods:
        assert np.allclose(t["metrics"]["default"][m][..., RETURN], tabular[m]["final_exact"][..., RETURN])


def test_resuming_skips_finished_units(stage: dict[str, Any]) -> None:
    ws, prior, tabular = stage["ws"], stage["prior"], stage["tabular"]
    assert stage["spy"].keys == ["reported", "random", "adversarial", "permuted_dag", "rl_reference", "rule_off"]
    spy = Spy()
    again = run_ablations(ws, prior, tabular, spy, 1, False, lambda _: None)
    assert spy.keys == []
    for name, unit in stage["out"]["variants"].items():
        assert np.array_equal(again["variants"][name]["exact"], unit["exact"], equal_nan=True)
    assert again["census"] == stage["out"]["census"]
    # a lost unit, and a stale one (another fingerprint), are recomputed, and only they
    ws.path("ablations", "random.npz").unlink()
    unit = ws.load_unit(
        ws.path("ablations", "rule_off.npz"), f"{ws.config.unit_fingerprints()['ablations']}:{UNIT_LAYOUT}:rule_off"
    )
    assert unit is not None
    ws.save_unit(ws.path("ablations", "rule_off.npz"), "stale", unit)
    spy = Spy()
    run_ablations(ws, prior, tabular, spy, 1, False, lambda _: None)
    assert sorted(spy.keys) == ["random", "rule_off"]


def test_the_tables_have_a_row_per_variant_method_and_mode(stage: dict[str, Any]) -> None:
    tables, cfg = stage["tables"], stage["cfg"]
    returns = tables["returns"]
    expected = {("main", m) for m in cfg.methods} | {("rule_off", m) for m in cfg.methods}
    expected |= {(v, m) for v in ("reported", "random", "adversarial", "permuted_dag") for m in cfg.methods}
    assert set(zip(returns.variant, returns.method)) == expected
    assert len(returns) == 2 * len(expected)  # both modes
    assert returns[returns.method == "rl"].p_early.isna().all()
    assert returns[returns.method != "rl"].p_early.between(0, 1).all()
    for w in ("jumpstart", "early", "final"):
        assert (returns[f"{w}_lo"] <= returns[w] + 1e-9).all() and (returns[w] <= returns[f"{w}_hi"] + 1e-9).all()
    # the windows are the config's: the early one is the mean of the first early_epochs epochs
    row = returns[(returns.variant == "main") & (returns.method == "rl") & (returns["mode"] == "rl_only")].iloc[0]
    per_seed = stage["tabular"]["rl"]["exact"][:, :4, 0, RETURN].mean(axis=1)
    assert row.early == pytest.approx(float(stats.iqm(per_seed)))
    assert list(tables["priors"].columns) == [
        "state",
        "learned",
        "reported",
        "random",
        "adversarial",
        "permuted_dag",
        "paper_table",
        "read_from",
    ]
    assert len(tables["priors"]) == N_STATES
    t = tables["transfer"]
    assert len(t) == 3 * len(cfg.methods) * len(MODES) and t[t.trained_on].persona.unique().tolist() == ["default"]
    assert (t.gap == t.optimum - t["return"]).all()
    occ = tables["occupancy"]
    assert len(occ) == len(returns) * 2  # early and final
    assert occ.neg.between(0, 1).all() and occ.confused.between(0, 1).all()
    assert set(tables["census"].outcome) == set(CENSUS_OUTCOMES)


def test_figures_and_report_section(stage: dict[str, Any], tmp_path: Path) -> None:
    figures = ablation_figures(stage["tables"], tmp_path / "figures")
    stems = {p.stem for p in figures}
    assert stems == {"ablation_priors", "ablation_rule_off", "ablation_transfer", "ablation_occupancy"}
    for p in figures:
        head = p.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" if p.suffix == ".png" else "<svg" in p.read_text()[:2000]
    lines = ablation_section(stage["tables"], figures, tmp_path)
    text = "\n".join(lines)
    assert lines[0] == "## Ablations"
    for title in ("The prior misspecified", "The safety rule off", "Transfer to other personas", "Occupancy"):
        assert f"### {title}" in text
    for stem in stems:
        assert f"](figures/{stem}.png)" in text
    assert "71.5 vs 97.0" in text  # the check, beside ours
    saved = save_ablation_tables(stage["tables"], tmp_path / "stats")
    assert {p.name for p in saved} >= {"ablations_returns.csv", "ablations_transfer.csv", "ablations_occupancy.csv"}


def test_transfer_personas_are_checked_before_any_work(tmp_path: Path) -> None:
    # refused when the config is read, before any stage runs (it used to be the ablation stage's check)
    with pytest.raises(ValueError, match=r"ablations\.transfer: unknown persona\(s\) \['sever'\]"):
        parse_config(ablation_doc(transfer=["mild", "sever"]))
    assert not (tmp_path / "ablations").exists()
    logs: list[str] = []
    names = transfer_personas(parse_config(ablation_doc(transfer=["mild", "ensemble", "default"])), logs.append)
    assert names[:2] == ["default", "mild"] and names.count("default") == 1
    try:
        from crl_sb3.envs.patient import ENSEMBLE_PERSONAS
    except ImportError:
        assert any("ensemble" in line for line in logs)
    else:
        assert set(names[2:]) | {line.split("'")[1] for line in logs if "skipped" in line} == set(ENSEMBLE_PERSONAS)


def test_no_section_no_work(tmp_path: Path) -> None:
    doc = ablation_doc()
    doc["ablations"]["enabled"] = False
    cfg = parse_config(doc)
    assert run_ablations(Workspace(tmp_path, cfg), oracle_prior(), {}, LocalExecutor(1), 1, False, print) == {}
    assert ablation_tables(cfg, {}, 0.0) == {}
    assert ablation_figures({}, tmp_path) == [] and ablation_section({}, [], tmp_path) == []
