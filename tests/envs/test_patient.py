import json

import numpy as np
import pytest

from crl_sb3.envs.patient import (
    PARAM_NAMES,
    PARAM_SPECS,
    PERSONAS,
    PatientModel,
    PatientParams,
    compile_params,
    default_params,
    factor_tables,
    load_table,
    make_patient,
    perturbed,
)
from crl_sb3.envs.reference import random_policy
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.spaces import STATE_C


@pytest.mark.parametrize("persona", PERSONAS)
def test_every_compiled_row_is_a_distribution(persona):
    model = make_patient(persona)
    for arr in (model.transitions, model.give_choice, model.kernel()):
        assert np.all(arr >= 0)
        np.testing.assert_allclose(arr.sum(axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_noisy_parameters_still_compile_to_distributions(seed):
    model = compile_params(perturbed(default_params(), 1.0, np.random.default_rng(seed)))
    np.testing.assert_allclose(model.kernel().sum(axis=-1), 1.0, atol=1e-12)
    assert np.all(model.kernel() >= 0)


def test_compiled_arrays_are_the_product_of_the_factors():
    params = default_params()
    f = factor_tables(params)
    P = compile_params(params).transitions
    # spot-check P[s, a, s'] = P(c'|c,a) P(rp'|rp,e,c',a) P(e'|e,c',rp',a) for every entry
    for s in range(18):
        rp, e, c = s // 6, (s % 6) // 2, s % 2
        for a in range(6):
            for sp in range(18):
                rp1, e1, c1 = sp // 6, (sp % 6) // 2, sp % 2
                expected = f.confusion[c, a, c1] * f.relevance[rp, e, c1, a, rp1] * f.emotion[e, c1, rp1, a, e1]
                assert P[s, a, sp] == pytest.approx(expected, abs=1e-15)


def test_arrays_are_read_only():
    model = make_patient()
    with pytest.raises(ValueError, match="read-only"):
        model.transitions[0, 0, 0] = 1.0


def test_default_parameters_lie_within_their_documented_bounds():
    params = default_params()
    for name in PARAM_NAMES:
        spec = PARAM_SPECS[name]
        assert spec.lower - 1e-9 <= params[name] <= spec.upper + 1e-9, name


def test_severity_orders_the_personas():
    # exact figures under the random policy (rule on): more severe -> more confusion, more
    # stops, a lower optimal return
    figures = {}
    for persona in ("mild", "default", "moderate", "severe"):
        m = SessionModel(make_patient(persona))
        ev = m.evaluate(random_policy())
        confused = float(ev.visits[STATE_C == 1].sum() / ev.visits.sum())
        figures[persona] = (confused, ev.p_stop, m.optimal().value)
    order = ["mild", "default", "moderate", "severe"]
    for lo, hi in zip(order, order[1:]):
        assert figures[lo][0] < figures[hi][0]
        assert figures[lo][1] < figures[hi][1]
        assert figures[lo][2] > figures[hi][2]


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_table_roundtrip(tmp_path, suffix):
    model = make_patient("moderate")
    path = tmp_path / f"table{suffix}"
    model.save(path)
    loaded = load_table(path)
    np.testing.assert_allclose(loaded.transitions, model.transitions, atol=1e-12)
    np.testing.assert_allclose(loaded.give_choice, model.give_choice, atol=1e-12)
    env = ReminiscenceTherapyEnv(persona=str(path))
    env.reset(seed=0)
    env.step(0)
    assert not list(tmp_path.glob("*.tmp"))  # written atomically


def _write(tmp_path, transitions, give_choice=None, **extra):
    doc = {
        "format": "crl_sb3.transition_table",
        "version": 1,
        "transitions": transitions.tolist() if isinstance(transitions, np.ndarray) else transitions,
        "give_choice": (give_choice if give_choice is not None else np.full((18, 3), 1 / 3)).tolist(),
        **extra,
    }
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    return path


def _uniform():
    return np.full((18, 6, 18), 1 / 18)


def test_bad_tables_get_clear_errors(tmp_path):
    t = _uniform()
    t[3, 2, 0] += 0.1
    with pytest.raises(ValueError, match=r"rows must sum to 1.*row \(3, 2\) sums to 1.1"):
        load_table(_write(tmp_path, t))
    t = _uniform()
    t[1, 1, 1] = -0.01
    t[1, 1, 2] += 0.01
    with pytest.raises(ValueError, match=r"negative probabilities \(first at index \(1, 1, 1\)"):
        load_table(_write(tmp_path, t))
    t = _uniform()
    t[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        load_table(_write(tmp_path, t))
    with pytest.raises(ValueError, match=r"shape \(18, 6, 18\), got \(18, 7, 18\)"):
        load_table(_write(tmp_path, np.full((18, 7, 18), 1 / 18)))
    with pytest.raises(ValueError, match=r"give_choice must have shape \(18, 3\)"):
        load_table(_write(tmp_path, _uniform(), give_choice=np.full((18, 2), 0.5)))
    with pytest.raises(ValueError, match="'states' must list"):
        load_table(_write(tmp_path, _uniform(), states=["a"] * 18))
    with pytest.raises(ValueError, match="version 2"):
        load_table(_write(tmp_path, _uniform(), version=2))


def test_unreadable_table_files(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_table(bad)
    npz = tmp_path / "broken.npz"
    npz.write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"not a readable \.npz"):
        load_table(npz)
    with pytest.raises(FileNotFoundError, match="not found"):
        load_table(tmp_path / "missing.json")
    (tmp_path / "t.csv").write_text("x")
    with pytest.raises(ValueError, match=r"end in \.json or \.npz"):
        load_table(tmp_path / "t.csv")
    (tmp_path / "k.json").write_text(json.dumps({"transitions": []}))
    with pytest.raises(ValueError, match="missing keys"):
        load_table(tmp_path / "k.json")


def test_tables_refuse_parameter_noise_and_overrides(tmp_path):
    path = tmp_path / "t.npz"
    make_patient().save(path)
    with pytest.raises(ValueError, match="param_noise needs a parametric persona"):
        ReminiscenceTherapyEnv(persona=path, param_noise=0.1)
    with pytest.raises(ValueError, match="params overrides need a parametric persona"):
        make_patient(path, {"rel_neg": 0.0})


def test_parameters_are_read_only_and_gaps_positive():
    params = default_params()
    with pytest.raises(TypeError):
        params.values["rel_neg"] = 0.0  # type: ignore[index]
    with pytest.raises(ValueError, match="'emo_gap_pos' must be > 0"):
        make_patient("default", {"emo_gap_pos": -0.5})


def test_param_vectors_validate():
    with pytest.raises(ValueError, match="missing"):
        PatientParams({"rel_neg": 0.0})
    with pytest.raises(ValueError, match="finite"):
        default_params().replace(rel_neg=float("inf"))
    with pytest.raises(ValueError, match="expected 41 parameters"):
        PatientParams.from_vector(np.zeros(3))
    assert PatientParams.from_vector(default_params().vector()) == default_params()


def test_patient_model_validates_direct_arrays():
    with pytest.raises(ValueError, match="transitions must have shape"):
        PatientModel(np.zeros((18, 6)), np.full((18, 3), 1 / 3))


# --- clear errors (issue 12): each bad input is refused with a message naming what is wrong ---


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"conf_base_clear": 1e9}, r"'conf_base_clear' \(logit P\(C'=Yes \| C=No, EasyPrompt\)\) is 1e\+09"),
        ({"rel_neg": -20.5}, r"'rel_neg' .* is -20\.5; parameters are logits and must lie in \[-20, 20\]"),
        ({"emo_gap_pos": 25.0}, r"'emo_gap_pos' .* must lie in \[-20, 20\] \(calibrated range \[0\.05, 6\]\)"),
        ({"choice_stop_base": float("nan")}, "'choice_stop_base' must be a finite number"),
    ],
)
def test_parameters_outside_the_sane_range_are_refused(params, message):
    for build in (lambda: make_patient("default", params), lambda: default_params().replace(**params)):
        with pytest.raises(ValueError, match=message):
            build()
    with pytest.raises(ValueError, match=message):
        ReminiscenceTherapyEnv(params=params)


def test_parameters_at_the_limit_still_compile():
    model = make_patient("default", {"conf_base_clear": -20.0, "choice_new_base": 20.0})
    assert np.all(np.isfinite(model.kernel()))


def test_large_parameter_noise_saturates_instead_of_failing():
    noisy = perturbed(default_params(), 50.0, np.random.default_rng(0))  # values far beyond the limit, clipped
    assert max(abs(v) for _, v in noisy.items()) == 20.0
    env = ReminiscenceTherapyEnv(param_noise=50.0)
    env.reset(seed=0)
    env.step(0)


def test_params_must_be_a_mapping():
    with pytest.raises(TypeError, match="params must map parameter names to numbers, got list"):
        make_patient("default", [("rel_neg", 0.0)])  # type: ignore[arg-type]


def _corrupt_npz(path):
    # a zip header followed by junk: np.load raised zipfile.BadZipFile (a raw traceback in the CLI)
    path.write_bytes(b"PK\x03\x04" + b"\x00" * 40)


@pytest.mark.parametrize(
    ("make", "name", "message"),
    [
        (_corrupt_npz, "t.npz", r"t\.npz: not a readable \.npz file"),
        (lambda p: p.mkdir(), "t.npz", r"t\.npz: is a folder, expected a transition table \(\.json or \.npz\)"),
        (lambda p: p.mkdir(), "t.json", r"t\.json: is a folder, expected a transition table"),
        (
            lambda p: p.write_bytes(b'{"format": "\xff"}'),
            "t.json",
            r"t\.json: is not UTF-8 text \(byte 0xff at offset 12\)",
        ),
        (
            lambda p: p.write_text('{"transitions": [], "transitions": [], "give_choice": []}'),
            "t.json",
            r"t\.json: key 'transitions' appears twice",
        ),
        (
            lambda p: p.write_text('{"schema": "crl_sb3.causal_prior"}'),
            "t.json",
            "not a transition table but a causal prior",
        ),
    ],
)
def test_unusable_table_files_get_one_line_errors(tmp_path, make, name, message):
    path = tmp_path / name
    make(path)
    with pytest.raises(ValueError, match=message):
        load_table(path)
    with pytest.raises(ValueError, match=message):
        ReminiscenceTherapyEnv(persona=str(path))


def test_a_table_with_a_byte_order_mark_loads(tmp_path):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(make_patient().to_json_dict()).encode())  # as Notepad writes it
    np.testing.assert_allclose(load_table(path).transitions, make_patient().transitions, atol=1e-12)


@pytest.mark.parametrize(
    ("make", "message"), [(lambda p: p.mkdir(), "is a folder"), (lambda p: p.write_text("x"), "is not a table file")]
)
def test_an_existing_path_without_a_table_suffix_is_not_called_an_unknown_persona(tmp_path, make, message):
    path = tmp_path / "mytable"
    make(path)
    with pytest.raises(ValueError, match=rf"mytable: {message}, expected a persona name .* or a table file"):
        make_patient(str(path))
