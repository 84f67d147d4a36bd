import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from crl_sb3.envs.spaces import STATE_LABELS
from crl_sb3.priors.causal_prior import CausalPrior, CausalPriorError, load_overrides


@pytest.fixture
def prior(cate):
    return CausalPrior.from_cate(cate, {"dataset_sha256": "abc", "seed": 0})


def test_json_roundtrip_is_exact(tmp_path, prior):
    path = tmp_path / "prior.json"
    prior.save(path)
    back = CausalPrior.load(path)
    assert back.to_json_dict() == prior.to_json_dict()
    assert np.array_equal(back.as_array(), prior.as_array())
    doc = json.loads(path.read_text())
    assert doc["schema"] == "crl_sb3.causal_prior" and doc["schema_version"] == 1
    assert {"libraries", "dataset_sha256", "min_count", "estimator", "seed"} <= set(doc["provenance"])


def test_suggestions_cover_every_state_and_skip_unsupported(prior, cate):
    assert set(prior.suggestions) == set(STATE_LABELS)
    masked_states = set(cate.table.loc[cate.table["masked"], "state"])
    for label in STATE_LABELS:
        assert (prior.estimated[label] is None) == (label in masked_states)
    arr = prior.as_array()
    assert arr.shape == (18,) and set(arr) <= set(range(-1, 6))


def test_overrides_win_and_are_recorded(tmp_path, prior):
    path = tmp_path / "overrides.json"
    path.write_text(json.dumps({"NR_Neg_Yes": "Comfort", "RR_Pos_No": None}))
    changed = prior.with_overrides(path)
    assert changed.suggestions["NR_Neg_Yes"] == "Comfort"
    assert changed.suggestions["RR_Pos_No"] is None
    assert changed.action(STATE_LABELS.index("NR_Neg_Yes")) == 5
    assert changed.estimated == prior.estimated  # the estimate is kept beside the override
    changed.save(tmp_path / "p.json")
    assert CausalPrior.load(tmp_path / "p.json").suggestions == changed.suggestions


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{broken", "not valid JSON"),
        ('{"schema": "something else"}', "not a causal prior"),
        ('{"schema": "crl_sb3.causal_prior", "schema_version": 99}', "schema version 99"),
    ],
)
def test_corrupt_or_mismatched_files_fail_clearly(tmp_path, content, message):
    path = tmp_path / "prior.json"
    path.write_text(content)
    with pytest.raises(CausalPriorError, match=message):
        CausalPrior.load(path)


def test_edited_files_are_validated(tmp_path, prior):
    doc = prior.to_json_dict()
    doc["estimated"]["NR_Neu_No"] = "Dance"
    (tmp_path / "a.json").write_text(json.dumps(doc))
    with pytest.raises(CausalPriorError, match="'Dance' is not a robot action"):
        CausalPrior.load(tmp_path / "a.json")
    doc = prior.to_json_dict()
    del doc["estimated"]["NR_Neu_No"]
    (tmp_path / "b.json").write_text(json.dumps(doc))
    with pytest.raises(CausalPriorError, match=r"missing \['NR_Neu_No'\]"):
        CausalPrior.load(tmp_path / "b.json")
    doc = prior.to_json_dict()
    doc["suggestions"]["NR_Neu_No"] = "Comfort"  # hand-edited without recording an override
    (tmp_path / "c.json").write_text(json.dumps(doc))
    with pytest.raises(CausalPriorError, match="disagree"):
        CausalPrior.load(tmp_path / "c.json")


def test_bad_overrides_are_refused(tmp_path, prior):
    (tmp_path / "o.json").write_text(json.dumps({"XX_Neu_No": "Comfort"}))
    with pytest.raises(CausalPriorError, match="unknown state 'XX_Neu_No'"):
        load_overrides(tmp_path / "o.json")
    (tmp_path / "g.json").write_text(json.dumps({"NR_Neu_No": "GiveChoice"}))
    with pytest.raises(CausalPriorError, match="not a robot action"):
        prior.with_overrides(tmp_path / "g.json")
    (tmp_path / "l.json").write_text(json.dumps(["NR_Neu_No"]))
    with pytest.raises(CausalPriorError, match="expected a JSON object"):
        load_overrides(tmp_path / "l.json")


# --- clear errors (issue 12) ---------------------------------------------------------------


def _plain_prior():
    return CausalPrior({label: "EasyPrompt" for label in STATE_LABELS})  # no data needed


def test_a_state_given_twice_in_an_overrides_file_is_refused(tmp_path):
    # json keeps the last of two equal keys: the clinician's first decision vanished silently
    path = tmp_path / "o.json"
    path.write_text('{"NR_Neg_Yes": "Comfort", "RR_Pos_No": null, "NR_Neg_Yes": "Explain"}')
    with pytest.raises(CausalPriorError, match=r"o\.json: key 'NR_Neg_Yes' appears twice"):
        load_overrides(path)
    with pytest.raises(CausalPriorError, match="appears twice"):
        _plain_prior().with_overrides(path)


def _write_prior_with_duplicate(path):
    text = json.dumps(_plain_prior().to_json_dict())
    path.write_text(text.replace('"overrides": {}', '"overrides": {"NR_Neu_No": "Comfort", "NR_Neu_No": "Repeat"}'))


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.mkdir(), r"p\.json: is a folder, expected a causal prior \.json file"),
        (lambda p: p.write_bytes(b'{"schema": "\xe9"}'), r"p\.json: is not UTF-8 text \(byte 0xe9 at offset 12\)"),
        (_write_prior_with_duplicate, "key 'NR_Neu_No' appears twice"),
        (lambda p: p.write_text('{"format": "crl_sb3.transition_table"}'), "not a causal prior but a transition table"),
        (
            lambda p: p.write_text(json.dumps({**_plain_prior().to_json_dict(), "estimated": "all EasyPrompt"})),
            r"p\.json: malformed prior",
        ),
    ],
)
def test_unusable_prior_files_get_one_line_errors(tmp_path, make, message):
    path = tmp_path / "p.json"
    make(path)
    with pytest.raises(CausalPriorError, match=message):
        CausalPrior.load(path)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.mkdir(), r"o\.json: is a folder, expected a clinician-overrides \.json file"),
        (lambda p: p.write_bytes(b'{"NR_Neu_No": "Comfort\xff"}'), r"o\.json: is not UTF-8 text"),
    ],
)
def test_unusable_overrides_files_get_one_line_errors(tmp_path, make, message):
    path = tmp_path / "o.json"
    make(path)
    with pytest.raises(CausalPriorError, match=message):
        load_overrides(path)


def test_a_missing_prior_names_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere\.json: not found \(expected a causal prior \.json file\)"):
        CausalPrior.load(tmp_path / "nowhere.json")


# -- issue 25: non-finite numbers are refused, never written as bare NaN ---------------------------------


def _plain_prior(**kwargs: Any) -> CausalPrior:
    """A prior suggesting EasyPrompt everywhere, with one effect behind one state's suggestion."""
    effects = {"NR_Neg_Yes": {"EasyPrompt": 0.0, "Comfort": 1.5}}
    return CausalPrior(dict.fromkeys(STATE_LABELS, "EasyPrompt"), effects=effects, **kwargs)


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_a_non_finite_effect_is_refused_not_written_as_bare_nan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    """A prior file whose effects hold ``NaN`` (Python's json reads it) went through ``crl-sb3 override``
    and came out with a bare ``NaN``, which is not JSON; now it is refused by name, and nothing is written."""
    from crl_sb3.cli import main

    path = tmp_path / "prior.json"
    _plain_prior().save(path)
    path.write_text(path.read_text().replace('"Comfort": 1.5', f'"Comfort": {value}'))
    before = path.read_text()
    overrides = tmp_path / "overrides.json"
    overrides.write_text(json.dumps({"NR_Neg_Yes": "Comfort"}))
    for out in ([], ["--out", str(tmp_path / "reviewed.json")]):
        assert main(["override", "--prior", str(path), "--overrides", str(overrides), *out]) == 2
        err = capsys.readouterr().err
        number = {"NaN": "nan", "Infinity": "inf", "-Infinity": "-inf"}[value]
        assert err.strip() == (
            f"crl-sb3: error: {path}: effect of Comfort in NR_Neg_Yes is {number}: an effect must be a finite "
            "number, or null where there is no estimate"
        )
    assert path.read_text() == before and not (tmp_path / "reviewed.json").exists()
    with pytest.raises(CausalPriorError, match="effect of Comfort in NR_Neg_Yes is nan"):
        CausalPrior(dict.fromkeys(STATE_LABELS), effects={"NR_Neg_Yes": {"Comfort": float("nan")}})
    with pytest.raises(CausalPriorError, match=r"provenance\.alpha is not a finite number \(JSON has no NaN"):
        _plain_prior(provenance={"alpha": float("nan")}).save(tmp_path / "new.json")
    assert not (tmp_path / "new.json").exists()
