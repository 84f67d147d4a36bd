"""The quick run at a glance: one scoreboard for the terminal and the report, the smoke-size first
line, and a resume with nothing left to run that does no work."""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml

from crl_sb3.cli import main
from crl_sb3.reproduce.claims import HEADLINE, NOT, OLD, PARTLY, REPRODUCED, Claim
from crl_sb3.reproduce.config import load_config
from crl_sb3.reproduce.scoreboard import scoreboard, smoke_size
from crl_sb3.reproduce.workspace import CACHE_EVENTS

from .conftest import tiny_doc


def _claim(key: str, track: str, criteria: str, verdict: str) -> Claim:
    return Claim(key=key, title=f"claim {key}", paper="", verdict=verdict, track=track, criteria=criteria)


def test_the_headline_counts_one_verdict_per_claim_and_says_what():
    claims = [
        _claim("a", "tabular", HEADLINE, REPRODUCED),
        _claim("a", "tabular@5", HEADLINE, NOT),  # other views of the same claim: columns, not counts
        _claim("a", "dqn", HEADLINE, NOT),
        _claim("a", "tabular", OLD, NOT),
        _claim("b", "tabular", HEADLINE, PARTLY),
        _claim("dag", "causal", HEADLINE, NOT),
    ]
    board = scoreboard(claims, seeds=10)
    assert board.counts == {REPRODUCED: 1, PARTLY: 1, NOT: 1} and board.total == 6
    assert board.headline.startswith(f"3 claims ({HEADLINE} criteria, tabular track at 10 seeds")
    assert board.columns[:2] == [f"tabular 10 seeds, {HEADLINE} criteria", f"other study, {HEADLINE} criteria"]
    assert board.headline_columns == 2
    assert f"tabular 5 seeds, {HEADLINE} criteria" in board.columns and f"DQN, {OLD} criteria" not in board.columns
    # one row per claim (no duplicate titles), every column labelled with its track and criteria
    lines = board.terminal()
    assert sum(line.endswith("claim a") for line in lines) == 1
    row = next(line for line in lines if line.endswith("claim a")).split()
    assert row[:5] == ["R", ".", "N", "N", "N"]  # headline first, then the other views
    # the dicts of summary.json give the same board
    assert scoreboard([c.as_dict() for c in claims], seeds=10).as_dict() == board.as_dict()


def test_the_first_line_says_smoke_size_and_where_the_paper_verdicts_are():
    line = smoke_size(load_config("quick"))
    assert line is not None and "`quick`" in line and "docs/reproduction.md" in line
    assert smoke_size(load_config("paper")) is None


def _mtimes(out: Path, *folders: str) -> dict[Path, int]:
    """The files' modification times; the planning stage's own tables (``stats/world_model*.csv``, rewritten
    bit-identical by that stage) left out."""
    return {
        p: p.stat().st_mtime_ns
        for d in folders
        for p in (out / d).rglob("*")
        if p.is_file() and not p.name.startswith("world_model")
    }


def test_a_resume_with_nothing_to_run_does_no_work_and_prints_the_report_numbers(tmp_path, capsys):
    doc = tiny_doc()
    doc["figures"] = True  # the figures are part of what a resume must not redo
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    first = capsys.readouterr().out
    # the terminal's headline is the report's, word for word, and the smoke-size line comes first
    summary = json.loads((out / "summary.json").read_text())
    headline = summary["scoreboard"]["headline"]
    report = (out / "report.md").read_text()
    assert headline in first and f"**Verdicts**: {headline}." in report
    assert report.splitlines()[2].startswith("> **Smoke-size run**") and first.startswith("Smoke-size run")
    n = re.search(r"(\d+) reproduced, (\d+) partly reproduced, (\d+) not reproduced", headline)
    assert n is not None and sum(map(int, n.groups())) == sum(summary["scoreboard"]["counts"].values())

    before = {k: dict(v) for k, v in CACHE_EVENTS.items()}
    stamps = _mtimes(out, "runs", "sweep", "ablations", "causal", "stats", "figures", ".cache")
    assert main(["reproduce", "--config", str(config), "--out", str(out)]) == 0  # progress bars on
    err = capsys.readouterr().err
    for name in ("statistics", "claims", "ablation_tables", "transfer_values"):
        assert CACHE_EVENTS[name]["computed"] == before[name]["computed"], name  # nothing recomputed
        assert CACHE_EVENTS[name]["reused"] == before[name]["reused"] + 1, name
    assert "none redrawn" in err and "0run" not in err and "0method" not in err  # no empty progress bars
    assert _mtimes(out, "runs", "sweep", "ablations", "causal", "stats", "figures", ".cache") == stamps
    assert json.loads((out / "summary.json").read_text())["claims"] == summary["claims"]

    # a changed input is never served from the cache: a lost figure is redrawn, a changed table redraws all
    (out / "figures" / "dag.png").unlink()
    assert main(["reproduce", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    assert (out / "figures" / "dag.png").is_file()
    sweep_png = out / "figures" / "sweep.png"
    drawn = sweep_png.stat().st_mtime_ns
    summary_csv = out / "stats" / "summary.csv"
    summary_csv.write_text(summary_csv.read_text() + "\n")
    assert main(["reproduce", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    assert sweep_png.stat().st_mtime_ns != drawn


def test_the_docs_quote_no_run_counts_that_could_go_stale():
    root = Path(__file__).parents[2]
    for doc in ("README.md", "docs/getting-started.md"):
        text = (root / doc).read_text()
        stale = re.findall(r"\b\d+ claims\b|\(\d+ files|\(\d+ s\)|\b\d+ verdicts\b", text)
        assert not stale, f"{doc}: {stale} (the run prints these; the docs show '...')"
        assert "figures/ (PNG and SVG)" in text  # what the terminal prints (crl_sb3/cli/reproduce.py)
