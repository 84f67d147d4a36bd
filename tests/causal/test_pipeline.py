import hashlib
import json

import pytest

from crl_sb3.causal.dataset import DatasetError, collect_transitions, load_dataset, save_dataset
from crl_sb3.cli import main
from crl_sb3.priors.causal_prior import CausalPrior
from crl_sb3.priors.discover import run_discovery

FILES = {
    "dataset.parquet",
    "graph_pc.json",
    "graph_pc.dot",
    "graph_pc.png",
    "graph_lingam.json",
    "graph_lingam.dot",
    "graph_lingam.png",
    "graph_truth.json",
    "graph_truth.dot",
    "graph_truth.png",
    "cate.csv",
    "cate.md",
    "prior.json",
    "report.md",
    "summary.json",
    "world_model.json",
}


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def review(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "review"
    summary = run_discovery(out, steps=5000, seed=1, refute_simulations=1, progress=False)
    return out, summary


def test_review_folder_holds_everything(review):
    out, summary = review
    # beside the outputs, the folder's bookkeeping: the manifest that marks it as ours, and the lock
    assert {p.name for p in out.iterdir()} == FILES | {".crl-sb3.json", ".crl-sb3.lock"}
    assert len(load_dataset(out / "dataset.parquet")) == 5000
    prior = CausalPrior.load(out / "prior.json")
    assert prior.provenance["dataset_sha256"] == summary["dataset_sha256"]
    report = (out / "report.md").read_text()
    headings = (
        "## 1. Which factors influence which",
        "## 2. What each action does",
        "## 3. What the data suggest",
        "## 4. Checks of the estimates",
        "## 5. How to change a suggestion",
        "## 7. What happens next: the world model",
        "![causal graph](graph_pc.png)",
    )
    for heading in headings:
        assert heading in report
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk["timings_s"]) == {"collect", "pc", "lingam", "cate+refuters", "report"}
    assert on_disk["scores"]["pc"]["recall"] == summary["scores"]["pc"]["recall"]
    # the world model of the review: fitted on the folder's data along the identification graph
    from crl_sb3.world_model import CausalWorldModel

    model = CausalWorldModel.load(out / "world_model.json")
    assert model.n_rows_ == 5000 and "### C_t1: given" in report


def test_a_failed_run_overwrites_nothing(review, tmp_path):
    out, _ = review
    before = digest(out)
    bad = collect_transitions(3000, seed=2).drop(columns=["Reward"])
    bad.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DatasetError, match="missing"):
        run_discovery(out, data=tmp_path / "bad.csv", progress=False)
    with pytest.raises(FileNotFoundError):
        run_discovery(out, overrides=tmp_path / "missing.json", progress=False)
    assert digest(out) == before
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".review")]  # no temporary leftovers


def test_loaded_data_and_overrides(tmp_path):
    df = collect_transitions(4000, seed=3)
    save_dataset(df, tmp_path / "logged.csv")
    (tmp_path / "o.json").write_text(json.dumps({"NR_Neg_Yes": "Comfort"}))
    out = tmp_path / "r"
    summary = run_discovery(
        out, data=tmp_path / "logged.csv", overrides=tmp_path / "o.json", refute_simulations=0, progress=False
    )
    assert summary["scores"] == {}  # no simulator truth for loaded data
    assert not (out / "graph_truth.json").exists()
    assert CausalPrior.load(out / "prior.json").suggestions["NR_Neg_Yes"] == "Comfort"


def test_cli_discover_and_override(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["discover", "--out", str(out), "--steps", "3000", "--refute-simulations", "0", "--quiet"]) == 0
    assert "report.md" in capsys.readouterr().out
    (tmp_path / "o.json").write_text(json.dumps({"RR_Neu_No": "Explain"}))
    assert main(["override", "--prior", str(out / "prior.json"), "--overrides", str(tmp_path / "o.json")]) == 0
    assert CausalPrior.load(out / "prior.json").suggestions["RR_Neu_No"] == "Explain"
    (tmp_path / "bad.json").write_text('{"RR_Neu_No": "Sing"}')
    assert main(["override", "--prior", str(out / "prior.json"), "--overrides", str(tmp_path / "bad.json")]) == 2
    assert "'Sing' is not a robot action" in capsys.readouterr().err


# -- issue 25: a 'forced' column that contradicts the GiveChoice rule -------------------------------------


def test_data_whose_forced_column_contradicts_the_rule_is_refused(tmp_path, capsys):
    """Logged with the rule on, saved with every ``forced`` False: the same prior came out as from the
    correct data, the contradiction unflagged. Now ``discover --data`` refuses it before any work, naming
    the first row; the correct data, and data logged with the rule off, pass the check."""
    df = collect_transitions(3000, seed=4)
    unmarked = df.assign(forced=False)
    save_dataset(unmarked, tmp_path / "unmarked.csv")
    out = tmp_path / "review"
    assert main(["discover", "--data", str(tmp_path / "unmarked.csv"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    first = int(df.index[df["forced"]][0])
    n = int(df["forced"].sum())
    assert err.startswith(
        f"crl-sb3: error: {tmp_path / 'unmarked.csv'}: the 'forced' column contradicts the GiveChoice rule: at all "
        f"{n} rows where the rule must fire (two Neg or two confused turns in a row; first: row {first} (episode "
        f"{int(df['episode'][first])}, step {int(df['step'][first])})) the action is GiveChoice, yet none is marked "
        "forced."
    ), err
    assert "set forced = True on the rule's steps" in err
    assert not out.exists() or not [p for p in out.iterdir() if not p.name.startswith(".")]
    from crl_sb3.causal.dataset import check_forced, rule_must_fire

    assert (rule_must_fire(df) == df["forced"].to_numpy()).all()  # the replay is the collector's rule
    check_forced(df)
    check_forced(collect_transitions(3000, seed=4, rule=None))  # the rule off: random actions where it would fire
    wrong = df.copy()
    wrong.loc[0, "forced"] = True  # the first step is never forced, and its action is a robot action
    with pytest.raises(DatasetError, match=r"marked forced but their action is not GiveChoice \(first: row 0 "):
        check_forced(wrong)
