"""The curve claims made of parts of their own: each a test (judge, criteria) -> verdict and evidence.

The claims that are one method against others are [`Dominance`][crl_sb3.reproduce.claims.judge.Dominance]
and [`Pair`][crl_sb3.reproduce.claims.judge.Pair] rows of the table
([`crl_sb3.reproduce.claims.curve_table`][]); these compare several metrics, modes or thresholds.
"""

from __future__ import annotations

from crl_sb3.reproduce.claims.criteria import COMPARABLE, COMPARABLE_SHARE, OLD, RELATIVE_MARGIN, Criteria
from crl_sb3.reproduce.claims.judge import Judge, Judgement
from crl_sb3.reproduce.claims.verdicts import NAMES, majority_verdict


def rl_catches_up(j: Judge, c: Criteria) -> Judgement:
    """RL's final return within :data:`COMPARABLE` of CRL-Dynamic's and of the best method's."""
    opt = j.a.optimal_value
    rl, dyn = (
        j.iv("rl", "rl_only", "mean_return", c.final)[0],
        j.iv("crl_dynamic", "rl_only", "mean_return", c.final)[0],
    )
    gap = abs(rl - dyn) / abs(opt)
    best = max(j.iv(m, "rl_only", "mean_return", c.final)[0] for m in j.methods)
    checks = [gap <= COMPARABLE, rl >= best - COMPARABLE * abs(opt)]
    ev = [
        f"{j.text(c.final)}, RL-only return: " + j.listing("rl_only", "mean_return", c.final),
        f"|RL - CRL-Dynamic| = {gap:.1%} of the optimal value {opt:.1f} (comparable: <= {COMPARABLE:.0%})",
        f"RL is {'within' if checks[1] else 'not within'} {COMPARABLE:.0%} of the best method's final return",
        *(j.final_line("rl_only", "mean_return") if c.name != OLD else []),
    ]
    return majority_verdict(checks), ev


def high_return_share(j: Judge, c: Criteria) -> Judgement:
    """The share of episodes returning > 150: four parts over both modes."""
    gt = "share_return_gt_150"
    c1, t1 = j.better("crl_dynamic", "dag", "rl_only", gt, c.all)
    rl_s, dyn_s = j.iv("rl", "rl_only", gt, c.final)[0], j.iv("crl_dynamic", "rl_only", gt, c.final)[0]
    c2 = dyn_s >= rl_s - COMPARABLE_SHARE
    c3, t3 = j.better("crl_dynamic", "rl", "rl_only", gt, c.early)
    strat = [j.better("rl", m, "strategy", gt, c.final) for m in j.methods if m != "rl"]
    c4 = all(ok for ok, _ in strat)
    ev = [
        f"RL-only, over all epochs: {t1}",
        f"RL-only, final: {j.fmt('crl_dynamic', 'rl_only', gt, c.final)} "
        f"vs {j.fmt('rl', 'rl_only', gt, c.final)} (approaches RL, within {COMPARABLE_SHARE:.0%}: "
        f"{'yes' if c2 else 'no'})",
        f"RL-only, early epochs (converging faster): {t3}",
        "strategy-consistent, final: " + "; ".join(t for _, t in strat),
    ]
    return majority_verdict([c1, c2, c3, c4]), ev


def low_return_share(j: Judge, c: Criteria) -> Judgement:
    """The share of episodes returning < 50 (lower is better): three parts over both modes."""
    lt = "share_return_lt_50"
    c1, t1 = j.better("crl_dynamic", "rl", "rl_only", lt, c.early)
    dag_worse = [j.better(m, "dag", "rl_only", lt, c.final) for m in j.methods if m != "dag"]
    c2 = all(ok for ok, _ in dag_worse)
    rises = []
    for m in [m for m in j.methods if m != "rl"]:
        s_val, r_val = j.iv(m, "strategy", lt, c.final)[0], j.iv(m, "rl_only", lt, c.final)[0]
        rises.append((s_val > r_val, f"{NAMES[m]} {r_val:.1%} (RL-only) -> {s_val:.1%} (strategy)"))
    c3 = all(ok for ok, _ in rises)
    ev = [
        f"RL-only, early epochs (fewer failures, lower is better): {t1}",
        "RL-only, final (DAG-only higher): " + "; ".join(t for _, t in dag_worse),
        "final share < 50, RL-only vs strategy-consistent: " + "; ".join(t for _, t in rises),
    ]
    return majority_verdict([c1, c2, c3]), ev


def episode_length(j: Judge, c: Criteria) -> Judgement:
    """Episode length and the share of episodes >= 40 steps: four parts over both modes."""
    ln, ge = "mean_length", "share_length_ge_40"
    crl = [m for m in ("crl_static", "crl_dynamic") if m in j.methods]
    rl_len = j.iv("rl", "rl_only", ln, c.final)[0]
    stable = [abs(j.iv(m, "rl_only", ln, c.final)[0] - rl_len) <= COMPARABLE * rl_len for m in crl]
    c2, t2 = j.better("crl_dynamic", "rl", "rl_only", ge, c.early)
    dag_short = [j.better(m, "dag", "rl_only", ln, c.final) for m in j.methods if m != "dag"]
    degrade, dtext = [], []
    for m in [m for m in ("crl_static", "dag") if m in j.methods]:
        for metric in (ln, ge):
            s_val, r_val = j.iv(m, "strategy", metric, c.final)[0], j.iv(m, "rl_only", metric, c.final)[0]
            degrade.append(s_val < r_val)
            f = "{:.1%}" if metric == ge else "{:.1f}"
            dtext.append(f"{NAMES[m]} {metric}: {f.format(r_val)} (RL-only) -> {f.format(s_val)} (strategy)")
    ev = [
        "final length, RL-only: "
        + j.listing("rl_only", ln, c.final)
        + f" (comparable, within {COMPARABLE:.0%} of RL: {'yes' if all(stable) else 'no'})",
        f"share >= 40 steps, early epochs (converging faster): {t2}",
        "DAG-only limited: " + "; ".join(t for _, t in dag_short),
        "strategy-consistent degradation: " + "; ".join(dtext),
    ]
    return majority_verdict([all(stable), c2, all(ok for ok, _ in dag_short), all(degrade)]), ev


def desirable_states(j: Judge, c: Criteria) -> Judgement:
    """Fewer rounds in Neg and in confused states early, and not more at the end: "not more" within
    :data:`COMPARABLE_SHARE` points, or (``relative_occupancy``) within :data:`RELATIVE_MARGIN` of RL's rate."""
    checks, ev = [], []
    for metric, what in (("occupancy_neg", "Neg"), ("occupancy_confused", "confused")):
        ok, text = j.better("crl_dynamic", "rl", "rl_only", metric, c.early)
        checks.append(ok)
        ev.append(f"share of rounds in a {what} state, {j.text(c.early)}: " + j.listing("rl_only", metric, c.early))
        ev.append(f"{text} (lower occupancy is better)")
        late = [j.iv(m, "rl_only", metric, c.final)[0] for m in ("crl_dynamic", "rl")]
        if c.relative_occupancy:
            margin = RELATIVE_MARGIN * late[1]
            rule = f"{RELATIVE_MARGIN:.0%} of RL's rate, i.e. {margin:.2%} points"
        else:
            margin, rule = COMPARABLE_SHARE, f"{COMPARABLE_SHARE:.0%} points"
        kept = late[0] <= late[1] + margin
        checks.append(kept)
        ev.append(
            f"{j.text(c.final)}: CRL-Dynamic {late[0]:.1%} vs RL {late[1]:.1%} "
            f"(not worse by more than {rule}: {'yes' if kept else 'no'})"
        )
    return majority_verdict(checks), ev
