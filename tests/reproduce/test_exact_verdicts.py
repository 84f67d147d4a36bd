"""Verdicts on the right statistic: the exact series' windows, paired comparisons, the old criteria beside them."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.engine.exact import OCCUPANCY
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.reproduce.analysis import analyse
from crl_sb3.reproduce.claims import NEW, NOT, OLD, REPRODUCED, generalization_claim, missing_claims, track_claims
from crl_sb3.reproduce.config import parse_config
from crl_sb3.reproduce.paper_report import scorecard

from .conftest import quick_doc

METHODS = ("rl", "dag", "crl_static", "crl_dynamic")
SEEDS, EPOCHS, EARLY, LATE = 12, 40, 10, 10
RET = METRICS.index("mean_return")


def config():
    doc = quick_doc()
    doc["tabular"].update(seeds=SEEDS, epochs=EPOCHS)
    doc["statistics"].update(
        bootstrap_reps=300,
        early_epochs=EARLY,
        final_epochs=LATE,
        jumpstart_epochs=5,
        smoothing_window=5,
        verdict_seeds=[6],
    )
    return parse_config(doc)


def synthetic_runs(opt: float) -> dict[str, dict[str, np.ndarray]]:
    """Exact curves with a known story, Monte Carlo = exact + noise, and a misleading MC final evaluation.

    CRL-Dynamic leads early and all methods but DAG-only end at 0.95 J*; DAG-only stays at 0.6 J*.
    The 100-episode final evaluation (Monte Carlo) puts RL 20% of J* below the others: one noisy
    draw that the old criteria read as "RL does not catch up".
    """
    rng = np.random.default_rng(0)
    epochs = np.arange(EPOCHS)
    runs = {}
    for i, m in enumerate(METHODS):
        start = {"rl": 0.2, "dag": 0.6, "crl_static": 0.4, "crl_dynamic": 0.7}[m]
        end = 0.6 if m == "dag" else 0.95
        curve = opt * (end - (end - start) * np.exp(-epochs / 8.0))
        exact = np.zeros((SEEDS, EPOCHS, len(MODES), len(METRICS)))
        seed_shift = rng.normal(0, 0.01 * opt, (SEEDS, 1))
        for mode in range(len(MODES)):
            exact[:, :, mode, RET] = curve + seed_shift - 5.0 * mode * (m != "rl")
            exact[:, :, mode, METRICS.index("mean_length")] = 20 + 10 * curve / opt
            exact[:, :, mode, METRICS.index("share_length_ge_40")] = 0.3 * curve / opt
            exact[:, :, mode, METRICS.index("override_rate")] = 0.1
            exact[:, :, mode, METRICS.index("early_stop_rate")] = 0.5 - 0.4 * curve / opt
        mc = exact + rng.normal(0, 10.0, exact.shape) * (np.arange(len(METRICS)) == RET)
        for col, base in (("share_return_gt_150", 0.5), ("share_return_lt_50", 0.3)):
            k = METRICS.index(col)
            exact[..., k] = np.nan
            mc[..., k] = np.clip(base + (0.2 if col.endswith("150") else -0.2) * (curve / opt)[None, :, None], 0, 1)
        occupancy = np.zeros((SEEDS, EPOCHS, len(MODES), len(OCCUPANCY)))
        occupancy[...] = (0.4 - 0.2 * (m == "crl_dynamic") * (epochs < EARLY))[None, :, None, None]
        final_exact = exact[:, -1].copy()
        final_exact[..., METRICS.index("share_return_gt_150")] = 0.6
        final_exact[..., METRICS.index("share_return_lt_50")] = 0.2
        final_mc = mc[:, -1].copy()
        if m == "rl":
            final_mc[..., RET] -= 0.2 * opt
        runs[m] = {
            "evaluation": mc,
            "final": final_mc,
            "exact": exact,
            "occupancy": occupancy,
            "final_exact": final_exact,
            "final_occupancy": occupancy[:, -1].copy(),
            "greedy": np.zeros((SEEDS, EPOCHS, 18), dtype=np.int8),
        }
        _ = i
    return runs


@pytest.fixture(scope="module")
def judged():
    cfg = config()
    from crl_sb3.reproduce.analysis import optimal_value

    runs = synthetic_runs(optimal_value(cfg))
    return cfg, runs, analyse(cfg, runs, curves=False)


def test_windows_are_means_of_the_exact_curve_and_shares_fall_back_to_monte_carlo(judged):
    cfg, runs, a = judged
    exact = runs["crl_dynamic"]["exact"][:, :, 0, RET]
    np.testing.assert_allclose(
        a.score("tabular", "crl_dynamic", "rl_only", "mean_return", "early_window"), exact[:, :EARLY].mean(1)
    )
    np.testing.assert_allclose(
        a.score("tabular", "crl_dynamic", "rl_only", "mean_return", "late_window"), exact[:, -LATE:].mean(1)
    )
    mc_share = runs["rl"]["evaluation"][:, :, 0, METRICS.index("share_return_gt_150")]
    np.testing.assert_allclose(
        a.score("tabular", "rl", "rl_only", "share_return_gt_150", "early_window"), mc_share[:, :EARLY].mean(1)
    )
    np.testing.assert_allclose(a.score("tabular", "rl", "rl_only", "share_return_gt_150", "final_exact"), 0.6)
    assert set(a.tracks) == {"tabular", "tabular@6"}
    assert len(a.score("tabular@6", "rl", "rl_only", "mean_return", "early_window")) == 6


def test_new_comparisons_are_paired_and_old_ones_are_not(judged):
    _, _, a = judged
    table = a.improvement_table()
    assert table[table.statistic == "early_window"].paired.all()
    assert not table[table.statistic == "auc_early"].paired.any()


def test_the_statistic_decides_rl_catches_up(judged):
    """Judged on the last-100-epochs window RL catches up; on the noisy final draw it does not."""
    _, _, a = judged
    new = {c.key: c for c in track_claims(a, "tabular", NEW)}
    old = {c.key: c for c in track_claims(a, "tabular", OLD)}
    assert new["rl_catches_up"].verdict == REPRODUCED
    assert old["rl_catches_up"].verdict != REPRODUCED
    assert new["early_rl_only"].verdict == REPRODUCED
    assert new["dag_limited"].verdict == REPRODUCED
    assert all(c.criteria == NEW for c in new.values()) and all(c.criteria == OLD for c in old.values())
    assert any("final policy, exact" in e for e in new["rl_catches_up"].evidence)


def test_missing_claims_have_verdicts(judged):
    _, _, a = judged
    claims = {c.key: c for c in missing_claims(a, "tabular")}
    assert set(claims) == {"early_strategy", "sample_efficiency", "desirable_states"}
    assert claims["early_strategy"].verdict == REPRODUCED  # the exact curves lead in both modes
    assert claims["sample_efficiency"].verdict == REPRODUCED  # reaches 90% of J* sooner
    # fewer Neg / confused rounds early, equal at the end: every part holds
    assert claims["desirable_states"].verdict == REPRODUCED


def test_generalization_across_personas():
    cfg = config()
    from crl_sb3.reproduce.analysis import optimal_value

    a = analyse(cfg, synthetic_runs(optimal_value(cfg)), curves=False)
    same = {"mild": {"rl": np.arange(12.0), "crl_dynamic": np.arange(12.0) + 0.5}}
    assert generalization_claim(a, same).verdict == REPRODUCED
    worse = {"mild": {"rl": np.arange(12.0) + 5, "crl_dynamic": np.arange(12.0)}}
    assert generalization_claim(a, worse).verdict == NOT
    assert generalization_claim(a, None) is None


def test_scorecard_has_a_column_per_criteria_and_seed_count(judged):
    _, _, a = judged
    claims = track_claims(a, "tabular", NEW) + track_claims(a, "tabular@6", NEW) + track_claims(a, "tabular@6", OLD)
    lines = scorecard(
        claims,
        SEEDS,
        [
            {
                "key": "early_rl_only",
                "title": "x",
                "per_fit": {"fit-01": REPRODUCED},
                "fits": 1,
                "reproduced": 1,
                "partly": 0,
                "not": 0,
            }
        ],
    )
    # the criteria are labelled v1 / v2 / v3 (issue 27; they were "old" / "new")
    assert "v2, 12 seeds" in lines[0] and "v2, 6 seeds" in lines[0] and "v1, 6 seeds" in lines[0]
    assert "ensemble (1 fits)" in lines[0]
    row = next(
        line for line in lines if line.startswith("| CRL-Dynamic's superior early performance (RL-only execution) |")
    )
    assert row.count("reproduced") >= 3 and "1 / 0 / 0" in row


def test_scorecard_titles_lose_only_the_track_label():
    from crl_sb3.reproduce.claims import Claim
    from crl_sb3.reproduce.paper_report import _base

    title = "CRL-Dynamic's superior early performance (strategy-consistent execution)"
    assert _base(Claim("k", title + " (10 seeds)", "", NOT, track="tabular@10")) == title
    assert _base(Claim("k", title + " (DQN track)", "", NOT, track="dqn")) == title
    assert _base(Claim("k", title, "", NOT, track="tabular")) == title
