"""The RT session's record as the world models read it: its variables, their values, the simulator's parents.

The t+1 variables are drawn in the simulator's within-round order ``C_t1 -> RP_t1 -> E_t1``;
[`cell_codes`][] gives every variable's code in each ``(s, a, s')`` cell of ``P[s, a, s']``.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

import numpy as np

from crl_sb3.envs.patient import PatientParams, factor_tables
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS, N_STATES, STATE_C, STATE_E, STATE_RP

#: The t+1 variables the model fits, in the within-round order the simulator draws them
#: (``C_t1 -> RP_t1 -> E_t1``); undirected edges among them are oriented this way.
CHILDREN: tuple[str, ...] = ("C_t1", "RP_t1", "E_t1")
#: The variables a t+1 variable may depend on, with their values.
VALUES: dict[str, tuple[int, ...]] = {
    "RP_t": (0, 1, 2),
    "E_t": (-1, 0, 1),
    "C_t": (0, 1),
    "A_t": tuple(range(N_ROBOT_ACTIONS)),
    "RP_t1": (0, 1, 2),
    "E_t1": (-1, 0, 1),
    "C_t1": (0, 1),
}
#: Each variable's value at code 0 (a [`Backoff`][crl_sb3.world_model.tables.Backoff] names values, not codes).
OFFSETS: dict[str, int] = {name: values[0] for name, values in VALUES.items()}

#: The simulator's own parents of each t+1 variable (``crl_sb3.envs.patient``'s factored model).
SIMULATOR_PARENTS: dict[str, tuple[str, ...]] = {
    "C_t1": ("C_t", "A_t"),
    "RP_t1": ("RP_t", "E_t", "C_t1", "A_t"),
    "E_t1": ("E_t", "C_t1", "RP_t1", "A_t"),
}


def simulator_conditional(child: str, config: Mapping[str, int], params: PatientParams) -> np.ndarray:
    """The simulator's ``P(child | its parents = config)`` from its factored tables."""
    f = factor_tables(params)
    v = {k: val - VALUES[k][0] for k, val in config.items()}
    if child == "C_t1":
        return np.asarray(f.confusion[v["C_t"], v["A_t"]])
    if child == "RP_t1":
        return np.asarray(f.relevance[v["RP_t"], v["E_t"], v["C_t1"], v["A_t"]])
    return np.asarray(f.emotion[v["E_t"], v["C_t1"], v["RP_t1"], v["A_t"]])


@cache
def cell_codes() -> dict[str, np.ndarray]:
    """Every variable's 0-based code in each (s, a, s') cell, cells in ``P[s, a, s']``'s C order
    (``s_t`` / ``s_t1``: the whole state index); read-only."""
    s, a, sp = (
        x.ravel()
        for x in np.meshgrid(np.arange(N_STATES), np.arange(N_ROBOT_ACTIONS), np.arange(N_STATES), indexing="ij")
    )
    codes = {
        "RP_t": STATE_RP[s], "E_t": STATE_E[s] + 1, "C_t": STATE_C[s], "A_t": a,
        "RP_t1": STATE_RP[sp], "E_t1": STATE_E[sp] + 1, "C_t1": STATE_C[sp], "s_t": s, "s_t1": sp,
    }  # fmt: skip
    for v in codes.values():
        v.setflags(write=False)
    return codes
