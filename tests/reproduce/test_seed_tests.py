"""The robust statistics for small seed counts and criteria v3, on constructed cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.reproduce.analysis import analyse, optimal_value
from crl_sb3.reproduce.claims import HEADLINE, NOT, PARTLY, REPRODUCED, V2, V3, assess_claims, track_claims
from crl_sb3.reproduce.paper_report import scorecard
from crl_sb3.reproduce.seed_tests import FLAG, paired_tests

from .test_exact_verdicts import EARLY, LATE, config, synthetic_runs

REPS = 1000


def wins_case(wins: int, seeds: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """``seeds`` pairs, ``a`` better on the first ``wins`` (by varying margins), worse on the rest."""
    y = np.linspace(0.0, 9.0, seeds)
    x = y + np.where(np.arange(seeds) < wins, 1.0 + np.arange(seeds), -1.0)
    return x, y


def test_nine_of_ten_wins_hang_on_one_seed_and_ten_of_ten_do_not():
    x, y = wins_case(9)
    t = paired_tests(x, y, True, REPS, 0.95, 0)
    assert (t.wins, t.ties, t.losses) == (9, 0, 1)
    assert t.fragile and "one win reversed" in t.flipped_by  # 8/10 is not shown
    # left out alone, no seed flips it: 8 of 9 is still shown
    assert "a winning seed left out" not in t.flipped_by
    full = paired_tests(*wins_case(10), True, REPS, 0.95, 0)
    assert not full.fragile and full.sign_p == pytest.approx(2 / 2**10)
    assert t.sign_p > full.sign_p and t.wilcoxon_p > full.wilcoxon_p


def test_a_comparison_not_shown_is_flagged_when_one_seed_would_show_it():
    t = paired_tests(*wins_case(8), False, REPS, 0.95, 0)
    # 9/10 (a loss reversed) and 8/9 (a loss left out) are shown
    assert set(t.flipped_by) == {"one loss reversed", "a losing seed left out"}
    assert not paired_tests(*wins_case(5), False, REPS, 0.95, 0).fragile


def test_the_statistics_are_invariant_to_seed_order():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=10), rng.normal(size=10) - 0.8
    x[2] = y[2]  # a tie
    base = paired_tests(x, y, True, REPS, 0.95, 0)
    for _ in range(5):
        order = rng.permutation(10)
        assert paired_tests(x[order], y[order], True, REPS, 0.95, 0) == base


def test_never_reached_ranks_beyond_every_finite_difference():
    x = np.array([np.inf, np.inf, 3.0, 4.0, 5.0])
    y = np.array([np.inf, 1.0, 1.0, 1.0, 1.0])
    t = paired_tests(x, y, True, REPS, 0.95, 0)
    assert (t.wins, t.ties, t.losses) == (4, 1, 0)
    assert np.isfinite(t.wilcoxon_p)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="equal"):
        paired_tests(np.ones(3), np.ones(4), True, REPS, 0.95, 0)
    with pytest.raises(ValueError, match="NaN"):
        paired_tests(np.array([1.0, np.nan]), np.ones(2), True, REPS, 0.95, 0)


def five_seed_config():
    """The synthetic config with verdicts also at 5 seeds (where one seed of 5/5 wins leaves 4/5, not shown)."""
    cfg = config()
    return cfg.model_copy(update={"statistics": cfg.statistics.model_copy(update={"verdict_seeds": [5]})})


@pytest.fixture(scope="module")
def judged():
    cfg = five_seed_config()
    runs = synthetic_runs(optimal_value(cfg))
    return cfg, runs, analyse(cfg, runs, curves=False)


def test_the_claims_table_flags_the_verdicts_one_seed_flips(judged):
    """CRL-Dynamic wins on every seed: at 12 seeds one reversed seed leaves 11/12 (shown), at 5 seeds 4/5 is not."""
    _, _, a = judged
    full = {c.key: c for c in track_claims(a, "tabular", V3)}
    six = {c.key: c for c in track_claims(a, "tabular@5", V3)}
    assert full["cumulative_reward"].verdict == six["cumulative_reward"].verdict == REPRODUCED
    assert full["cumulative_reward"].one_seed_flips is False
    assert six["cumulative_reward"].one_seed_flips is True
    assert any("ONE SEED FLIPS" in e for e in six["cumulative_reward"].evidence)
    assert any("sign test p" in e and "Wilcoxon p" in e for e in six["cumulative_reward"].evidence)
    entry = six["cumulative_reward"].as_dict()
    assert entry["one_seed_flips"] is True and entry["seed_tests"][0]["wins"] == 5
    lines = scorecard([*full.values(), *six.values()], 12, None)
    row = next(line for line in lines if line.startswith("| CRL outperforms model-free RL in cumulative reward |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == REPRODUCED and cells[2] == REPRODUCED + FLAG


def test_the_unpaired_v1_comparisons_are_not_checked(judged):
    _, _, a = judged
    old = track_claims(a, "tabular", "v1")
    assert all(c.one_seed_flips is None and not c.seed_tests for c in old)


def test_evidence_labels_follow_the_configured_windows(judged):
    _, _, a = judged
    text = "\n".join(e for c in assess_claims(a, {}) for e in c.evidence)
    assert f"first-{EARLY}-epochs window" in text and f"last-{LATE}-epochs window" in text
    assert "first-200" not in text and "last-100" not in text


def test_v3_early_partly_needs_the_comparison_with_rl():
    """RL leads early, CRL-Dynamic beats DAG-only and CRL-Static: partly under v2, not under v3."""
    cfg = config()
    runs = synthetic_runs(optimal_value(cfg))
    runs["rl"]["exact"][:, :, :, 0] += 0.5 * optimal_value(cfg)  # RL far ahead throughout
    a = analyse(cfg, runs, curves=False)
    v2 = {c.key: c for c in track_claims(a, "tabular", V2)}["early_rl_only"]
    v3 = {c.key: c for c in track_claims(a, "tabular", V3)}["early_rl_only"]
    assert v2.verdict == PARTLY and v3.verdict == NOT
    assert HEADLINE == V3
