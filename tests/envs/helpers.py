"""Scripted patients for exact tests: deterministic tables."""

from __future__ import annotations

import numpy as np

from crl_sb3.envs.patient import PatientModel


def scripted_patient(next_state: int | np.ndarray, give_choice: tuple[float, float, float] = (0, 0, 1)) -> PatientModel:
    """Every robot action in every state leads to ``next_state`` (an int, or ``(18, 6)`` ints);
    GiveChoice outcomes have the given probabilities (stop, new trigger, continue)."""
    targets = np.broadcast_to(np.asarray(next_state), (18, 6))
    transitions = np.zeros((18, 6, 18))
    for s in range(18):
        for a in range(6):
            transitions[s, a, targets[s, a]] = 1.0
    return PatientModel(transitions, np.tile(np.asarray(give_choice, dtype=float), (18, 1)), name="scripted")
