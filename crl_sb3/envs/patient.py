"""The simulated patient: a factored, parameterized model compiled into plain arrays.

The original simulator drew the next state from an unpublished table ``P(s' | s, a)``. We
rebuild it as three small conditional models, chained in this order within one round:

    C'  | C, a            confusion (Repeat / Explain clarify, hard prompts confuse)
    RP' | RP, E, C', a    response relevance, an ordered logit (NR < IR < RR)
    E'  | E, C', RP', a   emotion, an ordered logit (Neg < Neu < Pos)

and the outcome of GiveChoice (stop / new memory trigger / continue) as a multinomial logit
in ``(E, C)``. [`compile_params`][] turns the 41 parameters into the arrays of
[`PatientModel`][] -- ``transitions[s, a, s']`` for the six robot actions and
``give_choice[s]`` -- which are the single source of truth for every simulator path (the
Gymnasium env, the exact reference computations, the calibration).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cache, cached_property, lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from crl_sb3._checks import is_finite_number
from crl_sb3._io import atomic_save_npz, atomic_write_text, json_kind, read_json_file
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_C,
    STATE_E,
    STATE_LABELS,
    STATE_RP,
)

#: GiveChoice outcomes, in the column order of ``PatientModel.give_choice``.
CHOICE_OUTCOMES = ("stop", "new_trigger", "continue")
STOP, NEW_TRIGGER, CONTINUE = 0, 1, 2

TABLE_FORMAT = "crl_sb3.transition_table"
TABLE_VERSION = 1
_ROW_TOLERANCE = 1e-6
#: Largest magnitude any model parameter may take. Every parameter is on the logit scale, and
#: sigmoid(20) is within 2e-9 of 1: beyond that a probability is 0 or 1 to float precision and
#: the model stops being stochastic (``conf_base_clear=1e9`` would make every patient confused).
PARAM_LIMIT = 20.0


class ParamSpec(NamedTuple):
    """One model parameter: its box bounds (used by the calibration) and what it means."""

    lower: float
    upper: float
    doc: str


_ACTS = ("Moderate", "Difficult", "Repeat", "Explain", "Comfort")

#: Every parameter of the factored model, on the logit scale. EasyPrompt is the reference
#: action (its effects are 0). The bounds encode the clinical direction of each effect.
PARAM_SPECS: dict[str, ParamSpec] = {
    "conf_base_clear": ParamSpec(-4.0, 0.0, "logit P(C'=Yes | C=No, EasyPrompt)"),
    "conf_base_confused": ParamSpec(-2.0, 3.0, "logit P(C'=Yes | C=Yes, EasyPrompt)"),
    "conf_act_Moderate": ParamSpec(0.1, 2.0, "ModeratePrompt: added confusion"),
    "conf_act_Difficult": ParamSpec(0.0, 3.0, "DifficultPrompt: added confusion"),
    "conf_act_Repeat": ParamSpec(-0.5, 0.2, "Repeat: confusion effect on a clear patient"),
    "conf_act_Explain": ParamSpec(-0.5, 0.2, "Explain: confusion effect on a clear patient"),
    "conf_act_Comfort": ParamSpec(-1.0, 0.3, "Comfort: confusion effect on a clear patient"),
    "conf_fix_Repeat": ParamSpec(-4.0, 0.0, "Repeat: extra effect when confused (clarifies)"),
    "conf_fix_Explain": ParamSpec(-5.0, 0.0, "Explain: extra effect when confused (clarifies)"),
    "conf_fix_Comfort": ParamSpec(-2.0, 0.0, "Comfort: extra effect when confused (calms)"),
    "rel_cut_ir": ParamSpec(-2.0, 4.0, "relevance threshold NR | IR (higher: fewer responses)"),
    "rel_gap_rr": ParamSpec(0.05, 4.0, "relevance threshold gap IR | RR"),
    "rel_prev_IR": ParamSpec(0.0, 3.0, "previous response IR: engagement persists"),
    "rel_prev_RR": ParamSpec(0.0, 4.0, "previous response RR: engagement persists"),
    "rel_neg": ParamSpec(-3.0, 0.0, "negative emotion: fewer relevant responses"),
    "rel_pos": ParamSpec(0.0, 3.0, "positive emotion: more relevant responses"),
    "rel_confused": ParamSpec(-4.0, 0.0, "confused after the action: fewer relevant responses"),
    "rel_act_Moderate": ParamSpec(-2.0, 1.5, "ModeratePrompt: effect on relevance"),
    "rel_act_Difficult": ParamSpec(-3.0, 2.0, "DifficultPrompt: effect on relevance"),
    "rel_act_Repeat": ParamSpec(-3.0, 0.0, "Repeat: effect on relevance (a wasted turn)"),
    "rel_act_Explain": ParamSpec(-2.0, 0.0, "Explain: effect on relevance"),
    "rel_act_Comfort": ParamSpec(-4.0, 0.0, "Comfort: effect on relevance (not a prompt)"),
    "emo_cut_neu": ParamSpec(-4.0, 2.0, "emotion threshold Neg | Neu (higher: more Neg)"),
    "emo_gap_pos": ParamSpec(0.05, 6.0, "emotion threshold gap Neu | Pos"),
    "emo_prev_Neg": ParamSpec(-4.0, 0.0, "previous emotion Neg: mood persists"),
    "emo_prev_Pos": ParamSpec(0.0, 4.0, "previous emotion Pos: mood persists"),
    "emo_confused": ParamSpec(-3.0, 0.0, "confused after the action: mood drops"),
    "emo_rel_IR": ParamSpec(0.0, 2.0, "responded (IR): mood lifts"),
    "emo_rel_RR": ParamSpec(0.0, 3.0, "responded relevantly (RR): mood lifts"),
    "emo_act_Moderate": ParamSpec(-1.0, 0.3, "ModeratePrompt: effect on mood"),
    "emo_act_Difficult": ParamSpec(-2.0, 1.0, "DifficultPrompt: effect on mood"),
    "emo_act_Repeat": ParamSpec(-1.5, 0.3, "Repeat: effect on mood (repetition can irritate)"),
    "emo_act_Explain": ParamSpec(-1.0, 0.5, "Explain: effect on mood"),
    "emo_act_Comfort": ParamSpec(-1.5, 0.5, "Comfort: effect on mood when not Neg"),
    "emo_comfort_neg": ParamSpec(0.0, 5.0, "Comfort: extra mood effect when Neg (soothes)"),
    "choice_stop_base": ParamSpec(-6.0, 1.0, "GiveChoice: logit stop vs continue"),
    "choice_stop_neg": ParamSpec(0.0, 4.0, "GiveChoice: Neg makes stopping likelier"),
    "choice_stop_confused": ParamSpec(-2.0, 3.0, "GiveChoice: confusion and stopping"),
    "choice_new_base": ParamSpec(-4.0, 3.0, "GiveChoice: logit new trigger vs continue"),
    "choice_new_neg": ParamSpec(-2.0, 3.0, "GiveChoice: Neg and asking for a new picture"),
    "choice_new_confused": ParamSpec(-2.0, 3.0, "GiveChoice: confusion and a new picture"),
}
PARAM_NAMES: tuple[str, ...] = tuple(PARAM_SPECS)


@dataclass(frozen=True)
class PatientParams:
    """A full, named parameter vector of the factored model (read-only).

    :param values: one float per name in [`PARAM_NAMES`][].
    """

    values: Mapping[str, float]

    def __post_init__(self) -> None:
        missing = [n for n in PARAM_NAMES if n not in self.values]
        unknown = sorted(set(self.values) - set(PARAM_NAMES))
        if missing or unknown:
            raise ValueError(
                f"patient parameters: missing {missing}, unknown {unknown}; see crl_sb3.envs.patient.PARAM_SPECS"
            )
        clean: dict[str, float] = {}
        for n in PARAM_NAMES:
            v = self.values[n]
            if not is_finite_number(v):
                raise ValueError(f"patient parameter {n!r} must be a finite number, got {v!r}")
            clean[n] = float(v)
        for n, v in clean.items():
            if abs(v) > PARAM_LIMIT:
                raise ValueError(
                    f"patient parameter {n!r} ({PARAM_SPECS[n].doc}) is {v:g}; parameters are logits and must lie "
                    f"in [-{PARAM_LIMIT:g}, {PARAM_LIMIT:g}] (calibrated range [{PARAM_SPECS[n].lower:g}, "
                    f"{PARAM_SPECS[n].upper:g}])"
                )
        for n in ("rel_gap_rr", "emo_gap_pos"):
            if clean[n] <= 0:
                raise ValueError(f"patient parameter {n!r} must be > 0 (it orders the categories), got {clean[n]}")
        object.__setattr__(self, "values", MappingProxyType(clean))

    def __getitem__(self, key: str) -> float:
        return self.values[key]

    def __reduce__(self) -> tuple[type[PatientParams], tuple[dict[str, float]]]:
        # the read-only view itself does not pickle; rebuild it from a plain dict
        return (PatientParams, (dict(self.values),))

    def __iter__(self) -> Iterator[str]:
        return iter(PARAM_NAMES)

    def __len__(self) -> int:
        return len(PARAM_NAMES)

    def items(self) -> list[tuple[str, float]]:
        """``(name, value)`` pairs in [`PARAM_NAMES`][] order."""
        return [(n, self.values[n]) for n in PARAM_NAMES]

    def vector(self) -> np.ndarray:
        """The values in [`PARAM_NAMES`][] order."""
        return np.array([self.values[n] for n in PARAM_NAMES])

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> PatientParams:
        """Inverse of [`vector`][]."""
        vector = np.asarray(vector, dtype=float)
        if vector.shape != (len(PARAM_NAMES),):
            raise ValueError(f"expected {len(PARAM_NAMES)} parameters, got shape {vector.shape}")
        return cls(dict(zip(PARAM_NAMES, vector.tolist())))

    def replace(self, **overrides: float) -> PatientParams:
        """A copy with some parameters changed; unknown names are an error."""
        unknown = sorted(set(overrides) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown patient parameters {unknown}; known: {list(PARAM_NAMES)}")
        return PatientParams({**dict(self.values), **overrides})


@dataclass(frozen=True, eq=False)
class PatientModel:
    """The compiled patient: plain arrays every simulator path reads.

    :param transitions: ``P[s, a, s']`` for the robot actions 0-5, shape ``(18, 6, 18)``.
    :param give_choice: ``[P(stop), P(new trigger), P(continue)]`` per state, shape ``(18, 3)``.
    :param name: a label for reports (persona name or file name).
    :param params: the parameters it was compiled from, or ``None`` for a loaded table.
    """

    transitions: np.ndarray
    give_choice: np.ndarray
    name: str = "custom"
    params: PatientParams | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        transitions = _checked_distribution(self.transitions, (N_STATES, N_ROBOT_ACTIONS, N_STATES), "transitions")
        give_choice = _checked_distribution(self.give_choice, (N_STATES, 3), "give_choice")
        object.__setattr__(self, "transitions", transitions)
        object.__setattr__(self, "give_choice", give_choice)

    def kernel(self) -> np.ndarray:
        """Next-state kernel ``K[s, a, s']`` for all seven actions, shape ``(18, 7, 18)``.

        For GiveChoice, stop and continue leave the state as it is and a new trigger
        resets it to ``[NR, Neu, No]``.
        """
        kernel = np.zeros((N_STATES, N_ROBOT_ACTIONS + 1, N_STATES))
        kernel[:, :N_ROBOT_ACTIONS] = self.transitions
        idx = np.arange(N_STATES)
        kernel[idx, N_ROBOT_ACTIONS, idx] += self.give_choice[:, STOP] + self.give_choice[:, CONTINUE]
        kernel[:, N_ROBOT_ACTIONS, START_STATE] += self.give_choice[:, NEW_TRIGGER]
        return kernel

    def cumulative_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The samplers' cumulative rows, computed once per model (read-only arrays).

        What the env's and the batch engine's samplers search a uniform draw in.

        :return: ``cumsum`` over the next state of ``transitions``, shape ``(18, 6, 18)``, and over
            the outcomes of ``give_choice``, shape ``(18, 3)``; each row's last entry is exactly 1.
        """
        return self._cumulative

    @cached_property
    def _cumulative(self) -> tuple[np.ndarray, np.ndarray]:
        cum = np.cumsum(self.transitions, axis=-1)
        cum[..., -1] = 1.0
        choice = np.cumsum(self.give_choice, axis=-1)
        choice[:, -1] = 1.0
        for arr in (cum, choice):
            arr.setflags(write=False)
        return cum, choice

    def to_json_dict(self) -> dict[str, Any]:
        """The documented table file format (see [`load_table`][])."""
        return {
            "format": TABLE_FORMAT,
            "version": TABLE_VERSION,
            "name": self.name,
            "states": list(STATE_LABELS),
            "actions": list(ACTION_NAMES[:N_ROBOT_ACTIONS]),
            "give_choice_outcomes": list(CHOICE_OUTCOMES),
            "transitions": self.transitions.tolist(),
            "give_choice": self.give_choice.tolist(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as a table file (``.json`` or ``.npz``), atomically."""
        path = Path(path)
        if path.suffix == ".npz":
            atomic_save_npz(path, transitions=self.transitions, give_choice=self.give_choice)
        elif path.suffix == ".json":
            atomic_write_text(path, json.dumps(self.to_json_dict(), indent=1))
        else:
            raise ValueError(f"table files end in .json or .npz, got {path.name!r}")


def _checked_distribution(array: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.array(array, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be numeric with shape {shape}: {exc}") from None
    if arr.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{what} holds NaN or infinite values (first at index {bad})")
    if np.any(arr < 0):
        bad = tuple(int(i) for i in np.argwhere(arr < 0)[0])
        raise ValueError(f"{what} holds negative probabilities (first at index {bad}: {arr[bad]})")
    sums = arr.sum(axis=-1)
    off = np.abs(sums - 1.0) > _ROW_TOLERANCE
    if np.any(off):
        bad = tuple(int(i) for i in np.argwhere(off)[0])
        raise ValueError(f"{what} rows must sum to 1 (tolerance {_ROW_TOLERANCE}); row {bad} sums to {sums[bad]:.6f}")
    arr = arr / sums[..., None]  # remove the residual rounding error
    arr.setflags(write=False)
    return arr


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _ordered_logit(z: np.ndarray, cut1: float, gap: float) -> np.ndarray:
    """Three-category ordered logit: returns probabilities along a new last axis."""
    above1 = _sigmoid(z - cut1)
    above2 = _sigmoid(z - cut1 - gap)
    return np.stack([1.0 - above1, above1 - above2, above2], axis=-1)


def _action_effects(p: PatientParams, prefix: str) -> np.ndarray:
    return np.array([0.0] + [p[f"{prefix}_{a}"] for a in _ACTS])


class Factors(NamedTuple):
    """The three conditional tables of the factored model (for reports and checks).

    ``confusion[c, a, c']``, ``relevance[rp, e, c', a, rp']`` and
    ``emotion[e, c', rp', a, e']``, with ``e`` indexed 0 Neg, 1 Neu, 2 Pos.
    """

    confusion: np.ndarray
    relevance: np.ndarray
    emotion: np.ndarray
    give_choice: np.ndarray


def factor_tables(params: PatientParams) -> Factors:
    """Evaluate the three conditional models and the GiveChoice outcome model."""
    p = params
    # C' | C, a
    conf_act = _action_effects(p, "conf_act")
    conf_fix = np.array([0.0, 0.0, 0.0, p["conf_fix_Repeat"], p["conf_fix_Explain"], p["conf_fix_Comfort"]])
    logit_c = np.stack([p["conf_base_clear"] + conf_act, p["conf_base_confused"] + conf_act + conf_fix])  # (c, a)
    pc1 = _sigmoid(logit_c)
    confusion = np.stack([1.0 - pc1, pc1], axis=-1)  # (c, a, c')

    # RP' | RP, E, C', a
    rel_prev = np.array([0.0, p["rel_prev_IR"], p["rel_prev_RR"]])
    rel_e = np.array([p["rel_neg"], 0.0, p["rel_pos"]])
    rel_c = np.array([0.0, p["rel_confused"]])
    rel_a = _action_effects(p, "rel_act")
    z_rel = rel_prev[:, None, None, None] + rel_e[None, :, None, None] + rel_c[None, None, :, None] + rel_a
    relevance = _ordered_logit(z_rel, p["rel_cut_ir"], p["rel_gap_rr"])  # (rp, e, c', a, rp')

    # E' | E, C', RP', a  (a higher emo_cut_neu means more Neg)
    emo_prev = np.array([p["emo_prev_Neg"], 0.0, p["emo_prev_Pos"]])
    emo_c = np.array([0.0, p["emo_confused"]])
    emo_rel = np.array([0.0, p["emo_rel_IR"], p["emo_rel_RR"]])
    emo_a = np.broadcast_to(_action_effects(p, "emo_act"), (3, N_ROBOT_ACTIONS)).copy()
    emo_a[0, 5] += p["emo_comfort_neg"]  # Comfort soothes a patient in Neg
    z_emo = (
        emo_prev[:, None, None, None]
        + emo_c[None, :, None, None]
        + emo_rel[None, None, :, None]
        + emo_a[:, None, None, :]
    )
    emotion = _ordered_logit(z_emo, p["emo_cut_neu"], p["emo_gap_pos"])  # (e, c', rp', a, e')

    # GiveChoice outcome | E, C  (continue is the reference outcome)
    neg = (STATE_E == -1).astype(float)
    conf = STATE_C.astype(float)
    stop = p["choice_stop_base"] + p["choice_stop_neg"] * neg + p["choice_stop_confused"] * conf
    new = p["choice_new_base"] + p["choice_new_neg"] * neg + p["choice_new_confused"] * conf
    logits = np.stack([stop, new, np.zeros(N_STATES)], axis=-1)
    ex = np.exp(logits - logits.max(axis=-1, keepdims=True))
    give_choice = ex / ex.sum(axis=-1, keepdims=True)
    return Factors(confusion, relevance, emotion, give_choice)


def compile_params(params: PatientParams, name: str = "custom") -> PatientModel:
    """Compile parameters into a [`PatientModel`][].

    :param params: the factored model's parameters.
    :param name: a label for the result.
    """
    f = factor_tables(params)
    rp, e, c = STATE_RP, STATE_E + 1, STATE_C
    # joint[s, a, c', rp', e'] = P(c'|c,a) P(rp'|rp,e,c',a) P(e'|e,c',rp',a)
    pc = f.confusion[c]  # (s, a, c')
    prp = f.relevance[rp, e]  # (s, c', a, rp')
    pe = f.emotion[e]  # (s, c', rp', a, e')
    joint = (
        pc.transpose(0, 1, 2)[:, :, :, None, None]
        * prp.transpose(0, 2, 1, 3)[:, :, :, :, None]
        * pe.transpose(0, 3, 1, 2, 4)
    )  # (s, a, c', rp', e')
    # reorder to the flat index 6*rp' + 2*e' + c'
    transitions = joint.transpose(0, 1, 3, 4, 2).reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES)
    return PatientModel(transitions, f.give_choice, name=name, params=params)


# --- personas ---------------------------------------------------------------------------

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


def known_personas() -> tuple[str, ...]:
    """Every persona name [`make_patient`][] accepts: [`PERSONAS`][], then [`ENSEMBLE_PERSONAS`][]."""
    return PERSONAS + ENSEMBLE_PERSONAS


def _known_text() -> str:
    return f"{list(PERSONAS)} and the ensemble's {ENSEMBLE_PERSONAS[0]!r} ... {ENSEMBLE_PERSONAS[-1]!r}"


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


def with_severity(params: PatientParams, severity: float) -> PatientParams:
    """Shift parameters along [`SEVERITY_SHIFT`][] (0 leaves them unchanged)."""
    return params.replace(**{k: params[k] + severity * v for k, v in SEVERITY_SHIFT.items()})


def persona_params(persona: str) -> PatientParams:
    """Parameters of a named persona.

    :param persona: one of [`known_personas`][] (the default, its severity shifts, the ensemble).
    """
    if persona in ENSEMBLE_PERSONAS:
        return ensemble_params(persona)
    if persona not in PERSONA_SEVERITY:
        raise ValueError(f"unknown persona {persona!r}; known personas are {_known_text()}")
    return with_severity(default_params(), PERSONA_SEVERITY[persona])


@lru_cache(maxsize=32)
def _persona_model(persona: str) -> PatientModel:
    return compile_params(persona_params(persona), name=persona)


def make_patient(
    persona: str | os.PathLike[str] | PatientModel | PatientParams = "default",
    params: Mapping[str, float] | None = None,
) -> PatientModel:
    """Resolve what ``gym.make(..., persona=..., params=...)`` was given into a model.

    :param persona: a persona name, a table file (``.json`` / ``.npz``), a compiled
        [`PatientModel`][] or a [`PatientParams`][].
    :param params: parameter overrides on top of a parametric persona.
    """
    if params is not None and not isinstance(params, Mapping):
        raise TypeError(f"params must map parameter names to numbers, got {type(params).__name__}")
    if isinstance(persona, PatientModel):
        if params:
            if persona.params is None:
                raise ValueError("params overrides need a parametric persona, not a table")
            return compile_params(persona.params.replace(**params), name=persona.name)
        return persona
    if isinstance(persona, PatientParams):
        return compile_params(persona.replace(**(params or {})))
    if isinstance(persona, os.PathLike) or (isinstance(persona, str) and persona.endswith((".json", ".npz"))):
        if params:
            raise ValueError("params overrides need a parametric persona, not a table file")
        return load_table(persona)
    if not isinstance(persona, str):
        raise TypeError(f"persona must be a name, a table path or a model, got {type(persona).__name__}")
    known = known_personas()
    if persona not in known and os.path.exists(persona):
        # a path the user meant as a table, not a misspelt persona name
        what = "is a folder" if os.path.isdir(persona) else "is not a table file"
        raise ValueError(
            f"{persona}: {what}, expected a persona name {list(PERSONAS)} or a table file (.json/.npz), "
            f"or an ensemble fit {ENSEMBLE_PERSONAS[0]!r} ... {ENSEMBLE_PERSONAS[-1]!r}"
        )
    if params:
        return compile_params(persona_params(persona).replace(**params), name=f"{persona}+overrides")
    if persona not in known:
        raise ValueError(f"unknown persona {persona!r}; known personas are {_known_text()}")
    return _persona_model(persona)


def perturbed(params: PatientParams, scale: float, rng: np.random.Generator) -> PatientParams:
    """Per-episode parameter noise: add ``scale * N(0, 1)`` to every logit parameter.

    Gap parameters stay above their lower bound so the ordered logits remain ordered, and every
    value is clipped to ``[-PARAM_LIMIT, PARAM_LIMIT]`` so that a large ``scale`` saturates the
    probabilities instead of failing at a reset.
    """
    vector = np.clip(params.vector() + scale * rng.standard_normal(len(PARAM_NAMES)), -PARAM_LIMIT, PARAM_LIMIT)
    for i, name in enumerate(PARAM_NAMES):
        if name.endswith("_gap_rr") or name.endswith("_gap_pos"):
            vector[i] = max(vector[i], PARAM_SPECS[name].lower)
    return PatientParams.from_vector(vector)


def load_table(path: str | os.PathLike[str]) -> PatientModel:
    """Load a user's empirical transition table.

    Two formats are accepted (both validated: shapes, no NaN or negatives, rows summing to 1):

    * ``.json``: ``{"format": "crl_sb3.transition_table", "version": 1, "transitions":
      18x6x18 nested lists (state, robot action 0-5, next state), "give_choice": 18x3
      [stop, new trigger, continue]}``; optional ``"states"`` and ``"actions"`` label lists
      must match the package's order if present.
    * ``.npz``: arrays ``transitions`` and ``give_choice`` of the same shapes.

    :param path: the file.
    """
    path = Path(path)
    expected = "a transition table (.json or .npz)"
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, expected {expected}")
    if not path.is_file():
        raise FileNotFoundError(f"transition table not found: {path}")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:  # BadZipFile: a damaged archive
            raise ValueError(f"{path}: not a readable .npz file ({exc})") from None
        missing = sorted({"transitions", "give_choice"} - set(arrays))
        if missing:
            raise ValueError(f"{path}: missing arrays {missing}")
        try:
            return PatientModel(arrays["transitions"], arrays["give_choice"], name=path.stem)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    if path.suffix != ".json":
        raise ValueError(f"table files end in .json or .npz, got {path.name!r}")
    doc = read_json_file(path, expected)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a JSON object with 'transitions' and 'give_choice'")
    if (kind := json_kind(doc)) not in (None, "a transition table"):
        raise ValueError(f"{path}: not a transition table but {kind}")
    if doc.get("format", TABLE_FORMAT) != TABLE_FORMAT or doc.get("version", TABLE_VERSION) != TABLE_VERSION:
        raise ValueError(
            f"{path}: format {doc.get('format')!r} version {doc.get('version')!r} is not "
            f"{TABLE_FORMAT!r} version {TABLE_VERSION}"
        )
    for key, expected_labels in (("states", list(STATE_LABELS)), ("actions", list(ACTION_NAMES[:N_ROBOT_ACTIONS]))):
        if key in doc and doc[key] != expected_labels:
            raise ValueError(f"{path}: '{key}' must list {expected_labels} in this order")
    missing = [k for k in ("transitions", "give_choice") if k not in doc]
    if missing:
        raise ValueError(f"{path}: missing keys {missing}")
    try:
        return PatientModel(doc["transitions"], doc["give_choice"], name=str(doc.get("name", path.stem)))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
