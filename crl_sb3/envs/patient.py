"""The simulated patient: a factored, parameterized model compiled into plain arrays.

The original simulator drew the next state from an unpublished table ``P(s' | s, a)``. We
rebuild it as three small conditional models, chained in this order within one round:

    C'  | C, a            confusion (Repeat / Explain clarify, hard prompts confuse)
    RP' | RP, E, C', a    response relevance, an ordered logit (NR < IR < RR)
    E'  | E, C', RP', a   emotion, an ordered logit (Neg < Neu < Pos)

and the outcome of GiveChoice (stop / new memory trigger / continue) as a multinomial logit
in ``(E, C)``. [`compile_params`][] turns the 41 parameters
([`PatientParams`][crl_sb3.envs.patient_params.PatientParams]) into the arrays of
[`PatientModel`][] -- ``transitions[s, a, s']`` for the six robot actions and
``give_choice[s]`` -- which are the single source of truth for every simulator path (the
Gymnasium env, the exact reference computations, the calibration). [`make_patient`][] resolves
a persona name ([`crl_sb3.envs.personas`][]), a table file or a model into one.

The parameters' and the personas' public names are importable from here too.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from crl_sb3._io import atomic_save_npz, atomic_write_text, existing_file, json_kind, read_json_file
from crl_sb3.envs.patient_params import PARAM_LIMIT, PARAM_NAMES, PARAM_SPECS, ParamSpec, PatientParams, perturbed
from crl_sb3.envs.personas import (
    ENSEMBLE_PERSONAS,
    PERSONA_SEVERITY,
    PERSONAS,
    SEVERITY_SHIFT,
    default_params,
    ensemble_params,
    known_personas,
    persona_params,
    unknown_persona,
    with_severity,
)
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_C,
    STATE_E,
    STATE_FACTORS,
    STATE_LABELS,
)

#: GiveChoice outcomes, in the column order of ``PatientModel.give_choice``.
CHOICE_OUTCOMES = ("stop", "new_trigger", "continue")
STOP, NEW_TRIGGER, CONTINUE = 0, 1, 2

TABLE_FORMAT = "crl_sb3.transition_table"
TABLE_VERSION = 1
_ROW_TOLERANCE = 1e-6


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


#: the robot actions with their own effects (EasyPrompt, the reference, has none)
_ACTS = ("Moderate", "Difficult", "Repeat", "Explain", "Comfort")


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
    rp, e, c = STATE_FACTORS.T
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
        raise unknown_persona(persona)
    return _persona_model(persona)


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
    expected = "a transition table (.json or .npz)"
    path = existing_file(path, expected, "transition table")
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


__all__ = [
    "CHOICE_OUTCOMES",
    "CONTINUE",
    "ENSEMBLE_PERSONAS",
    "NEW_TRIGGER",
    "PARAM_LIMIT",
    "PARAM_NAMES",
    "PARAM_SPECS",
    "PERSONAS",
    "PERSONA_SEVERITY",
    "SEVERITY_SHIFT",
    "STOP",
    "TABLE_FORMAT",
    "TABLE_VERSION",
    "Factors",
    "ParamSpec",
    "PatientModel",
    "PatientParams",
    "compile_params",
    "default_params",
    "ensemble_params",
    "factor_tables",
    "known_personas",
    "load_table",
    "make_patient",
    "persona_params",
    "perturbed",
    "with_severity",
]
