"""The report's "Both learners" section: every claim's verdict under each learner, and which depend on it.

The claims are judged on each learner's tracks alike (``tabular``, ``tabular@10``, ``dqn`` for the
primary; ``tabular[paper]``, ``tabular[paper]@10``, ``dqn[paper]`` for another learner,
``crl_sb3.reproduce.config.learners``). The main report reads the primary's; this section sets each
claim's verdicts side by side and lists the claims whose verdict changes with the learner.
"""

from __future__ import annotations

from crl_sb3.reproduce.analysis import track_learner
from crl_sb3.reproduce.claims import Claim
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.config.learners import LEARNER_BOOTSTRAP, dqn_bootstrap, learners_of

#: what each learner's update is, for the report
LEARNER_TEXT = {
    "corrected": "bootstraps with Q(s', GiveChoice) where the GiveChoice rule fires at s' (no choice there)",
    "paper": "the paper's Algorithm 1 read literally: the max over the robot actions at every s'",
}


def split_learners(claims: list[Claim]) -> tuple[list[Claim], list[Claim]]:
    """The primary learner's claims (and the causal, sweep and transfer ones), and the other learners'."""
    other = [c for c in claims if track_learner(c.track) is not None]
    return [c for c in claims if track_learner(c.track) is None], other


def _slot(track: str) -> str:
    """A track without its learner: ``tabular[paper]@10`` -> ``tabular@10``."""
    learner = track_learner(track)
    return track if learner is None else track.replace(f"[{learner}]", "")


def learner_verdicts(cfg: ReproduceConfig, primary: list[Claim], other: list[Claim]) -> dict[str, dict[str, str]]:
    """``{"<criteria>|<track>|<key>": {learner: verdict}}`` for every claim judged on a learner's track."""
    first = learners_of(cfg)[0]
    out: dict[str, dict[str, str]] = {}
    for c in primary:
        if c.track.startswith(("tabular", "dqn")):
            out.setdefault(f"{c.criteria}|{c.track}|{c.key}", {})[first] = c.verdict
    for c in other:
        learner = track_learner(c.track)
        assert learner is not None
        out.setdefault(f"{c.criteria}|{_slot(c.track)}|{c.key}", {})[learner] = c.verdict
    return out


def learners_section(cfg: ReproduceConfig, primary: list[Claim], other: list[Claim]) -> list[str]:
    """The section's Markdown lines (none with a single learner)."""
    learners = learners_of(cfg)
    if len(learners) < 2:
        return []
    verdicts = learner_verdicts(cfg, primary, other)
    titles = {f"{c.criteria}|{c.track}|{c.key}": c.title for c in primary}
    lines = [
        "## Both learners: every claim under each",
        "",
        'The paper\'s Algorithm 1 says only "Update Q(s_t, a_t)". Two readings run side by side, '
        "the first the primary series of this report: "
        + "; ".join(
            f'**{name}** ({LEARNER_TEXT[name]}; tabular `bootstrap="{LEARNER_BOOTSTRAP[name]}"`, '
            f"DQN target `{dqn_bootstrap(cfg, name)}`)"
            for name in learners
        )
        + ".",
        "",
    ]
    other_cfg = cfg.other_learners
    if other_cfg is not None:
        budget = [f"tabular {other_cfg.tabular_seeds or cfg.tabular.seeds} seeds"]
        if cfg.dqn is not None and other_cfg.dqn:
            budget.append(
                f"DQN {other_cfg.dqn_seeds or cfg.dqn.seeds} seeds x {other_cfg.dqn_epochs or cfg.dqn.epochs} epochs"
            )
        lines += [f"The other learners run at a reduced budget: {', '.join(budget)}.", ""]
    header = "| claim | criteria | track | " + " | ".join(learners) + " |"
    lines += [header, "|" + "---|" * (3 + len(learners))]
    differ = []
    for key, per in verdicts.items():
        criteria, track, _ = key.split("|", 2)
        if len(per) < 2:
            continue
        title = titles.get(key, key)
        cells = [per.get(name, "-") for name in learners]
        lines.append(f"| {title} | {criteria} | {track} | " + " | ".join(cells) + " |")
        if len(set(per.values())) > 1:
            differ.append((title, criteria, track, cells))
    lines += ["", "### Which claims depend on the learner", ""]
    if not differ:
        lines += ["None: every claim judged under both learners gets the same verdict.", ""]
        return lines
    lines += [
        f"{len(differ)} verdicts change with the learner:",
        "",
        "| claim | criteria | track | " + " | ".join(learners) + " |",
        "|" + "---|" * (3 + len(learners)),
    ]
    lines += [f"| {t} | {c} | {tr} | " + " | ".join(cells) + " |" for t, c, tr, cells in differ]
    lines.append("")
    return lines


__all__ = ["LEARNER_TEXT", "learner_verdicts", "learners_section", "split_learners"]
