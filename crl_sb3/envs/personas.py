"""The named personas: the calibrated default, its severity shifts and the simulator ensemble's fits.

A persona is a named set of [`PatientParams`][crl_sb3.envs.patient_params.PatientParams], read
from the package data (``envs/data/``); [`make_patient`][crl_sb3.envs.patient.make_patient]
compiles one by name.
"""

from __future__ import annotations

import json
from functools import cache, lru_cache
from importlib import resources

from crl_sb3.envs.patient_params import PatientParams

#: Severity shifts applied to the calibrated default: more confusion, fewer responses, a
#: lower mood and a readier stop as severity grows. Units are logits per unit of severity.
SEVERITY_SHIFT: dict[str, float] = {
    "conf_base_clear": 0.6,
    "conf_base_confused": 0.6,
    "rel_cut_ir": 0.5,
    "emo_cut_neu": 0.3,
    "choice_stop_base": 0.4,
}
#: Severity of each persona relative to the calibrated default (0).
PERSONA_SEVERITY: dict[str, float] = {"default": 0.0, "mild": -1.0, "moderate": 0.5, "severe": 1.25}
#: The calibrated default and its severity shifts.
PERSONAS: tuple[str, ...] = tuple(PERSONA_SEVERITY)
#: The simulator ensemble (``crl_sb3.envs.ensemble``, ``docs/env.md``): admissible fits of the
#: model to the pooled A_3 + A_4 + A_5 counts, package data ``envs/data/ensemble/<name>.json``
#: written by ``experiments/calibrate_ensemble.py``. ``fit-01`` is the best fit.
ENSEMBLE_PERSONAS: tuple[str, ...] = tuple(f"fit-{i:02d}" for i in range(1, 11))
#: Stress-test variants of the default (package data ``envs/data/variant_<name>.json``: a base
#: persona and parameter overrides), not calibrated: ``confusion-mood`` gives confusion a strong
#: effect on the next mood, the cross-factor edge the world model's naive factorisation leaves out.
VARIANT_PERSONAS: tuple[str, ...] = ("confusion-mood",)


def known_personas() -> tuple[str, ...]:
    """Every persona name [`make_patient`][crl_sb3.envs.patient.make_patient] accepts.

    :return: [`PERSONAS`][], then [`ENSEMBLE_PERSONAS`][], then [`VARIANT_PERSONAS`][].
    """
    return PERSONAS + ENSEMBLE_PERSONAS + VARIANT_PERSONAS


def unknown_persona(persona: str) -> ValueError:
    """The error for a persona name that is none of [`known_personas`][], listing them."""
    known = (
        f"{list(PERSONAS)}, the ensemble's {ENSEMBLE_PERSONAS[0]!r} ... {ENSEMBLE_PERSONAS[-1]!r} and the "
        f"variants {list(VARIANT_PERSONAS)}"
    )
    return ValueError(f"unknown persona {persona!r}; known personas are {known}")


@lru_cache(maxsize=1)
def default_params() -> PatientParams:
    """The calibrated default persona (package data ``envs/data/default_persona.json``)."""
    text = resources.files("crl_sb3.envs").joinpath("data/default_persona.json").read_text()
    return PatientParams(json.loads(text)["params"])


@cache
def ensemble_params(name: str) -> PatientParams:
    """The parameters of a simulator-ensemble persona (package data ``envs/data/ensemble/<name>.json``).

    :param name: one of [`ENSEMBLE_PERSONAS`][].
    """
    if name not in ENSEMBLE_PERSONAS:
        raise ValueError(f"unknown ensemble persona {name!r}; known: {list(ENSEMBLE_PERSONAS)}")
    text = resources.files("crl_sb3.envs").joinpath(f"data/ensemble/{name}.json").read_text()
    return PatientParams(json.loads(text)["params"])


@cache
def variant_params(name: str) -> PatientParams:
    """The parameters of a stress-test variant: its base persona with the file's overrides.

    :param name: one of [`VARIANT_PERSONAS`][].
    """
    if name not in VARIANT_PERSONAS:
        raise ValueError(f"unknown variant persona {name!r}; known: {list(VARIANT_PERSONAS)}")
    doc = json.loads(
        resources.files("crl_sb3.envs").joinpath(f"data/variant_{name.replace('-', '_')}.json").read_text()
    )
    return persona_params(doc["base"]).replace(**doc["overrides"])


def with_severity(params: PatientParams, severity: float) -> PatientParams:
    """Shift parameters along [`SEVERITY_SHIFT`][] (0 leaves them unchanged)."""
    return params.replace(**{k: params[k] + severity * v for k, v in SEVERITY_SHIFT.items()})


def persona_params(persona: str) -> PatientParams:
    """Parameters of a named persona.

    :param persona: one of [`known_personas`][] (the default, its severity shifts, the ensemble, the variants).
    """
    if persona in ENSEMBLE_PERSONAS:
        return ensemble_params(persona)
    if persona in VARIANT_PERSONAS:
        return variant_params(persona)
    if persona not in PERSONA_SEVERITY:
        raise unknown_persona(persona)
    return with_severity(default_params(), PERSONA_SEVERITY[persona])
