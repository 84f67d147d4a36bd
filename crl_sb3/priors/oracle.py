"""The ``oracle`` prior: what an infinite dataset would give, from the env's exact model."""

from __future__ import annotations

import numpy as np

from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reference import effect_vs_easy


def oracle_prior(persona: str = "default") -> np.ndarray:
    """The prior an infinite dataset would give: per state, the robot action with the best exact
    expected immediate reward (EasyPrompt included), from the env's tabular model.

    :param persona: the patient persona (see [`make_patient`][crl_sb3.envs.patient.make_patient]).
    :return: 18 robot action indices 0-5 (int64).
    """
    effects = effect_vs_easy(make_patient(persona))
    return effects.argmax(axis=1).astype(np.int64)


__all__ = ["oracle_prior"]
