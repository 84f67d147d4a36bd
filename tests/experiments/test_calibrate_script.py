"""The fitting script that produced the shipped default persona."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

from crl_sb3.envs.patient import PARAM_NAMES, PatientParams, default_params

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "calibrate_default_persona.py"


def load_script():
    spec = importlib.util.spec_from_file_location("calibrate_default_persona", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_shipped_parameters_improve_on_the_starting_point():
    script = load_script()
    prior = np.array([script.PRIOR[n] for n in PARAM_NAMES])
    shipped = script.objective(default_params().vector())
    assert np.isfinite(shipped)
    assert shipped < 0.5 * script.objective(prior)


def test_script_writes_a_loadable_persona(tmp_path, monkeypatch):
    script = load_script()
    out = tmp_path / "persona.json"
    monkeypatch.setattr(sys, "argv", ["calibrate", "--out", str(out), "--maxiter", "1", "--workers", "1"])
    script.main()
    doc = json.loads(out.read_text())
    PatientParams(doc["params"])  # validates every name and value
    assert set(doc["figures"]) >= {"tv", "signs_ok", "random_return", "optimal_return", "visitation"}
    assert doc["fit"]["iterations"] >= 1
