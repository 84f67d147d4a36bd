"""The patient model's parameters: what each one means, its bounds, and the named vector.

The 41 parameters of the factored model ([`PARAM_SPECS`][]) are all on the logit scale;
[`PatientParams`][] is one full, checked, read-only set of them, which
[`compile_params`][crl_sb3.envs.patient.compile_params] turns into a patient.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from crl_sb3._checks import is_finite_number

#: Largest magnitude any model parameter may take. Every parameter is on the logit scale, and
#: sigmoid(20) is within 2e-9 of 1: beyond that a probability is 0 or 1 to float precision and
#: the model stops being stochastic (``conf_base_clear=1e9`` would make every patient confused).
PARAM_LIMIT = 20.0


class ParamSpec(NamedTuple):
    """One model parameter: its box bounds (used by the calibration) and what it means."""

    lower: float
    upper: float
    doc: str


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
