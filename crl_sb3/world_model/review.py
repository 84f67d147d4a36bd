"""The world model for a clinician: its conditionals as tables, their overrides, the review report's section.

[`conditional_table`][] shows ``P(child | parents)`` with the rows behind each estimate and its
Dirichlet-posterior interval (and the simulator's probability beside it when known);
[`apply_overrides`][] replaces distributions by a clinician's and recompiles;
[`review_markdown`][] is section 7 of the causal review report.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3._io import read_json_file
from crl_sb3.envs.patient import PatientParams
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES
from crl_sb3.world_model.rt_record import SIMULATOR_PARENTS, VALUES, simulator_conditional
from crl_sb3.world_model.tables import check_tables, config_index

if TYPE_CHECKING:
    from crl_sb3.world_model.session_head import CausalWorldModel


def conditional_table(
    model: CausalWorldModel, child: str, confidence: float = 0.95, simulator: PatientParams | None = None
) -> pd.DataFrame:
    """``P(child | parents)`` for a clinician to read: one row per parent configuration, with
    the rows behind the estimate (after any backoff), each value's fitted probability and its
    Dirichlet-posterior interval, and -- given the ``simulator``'s parameters, when the
    model's parents of ``child`` are the simulator's own -- the simulator's probability.

    :raises KeyError: an unknown variable.
    """
    from scipy import stats  # the causal extra

    model._check_fitted()
    if child not in model.tables_:
        raise KeyError(f"no conditional for {child!r}; the model's variables are {list(model.tables_)}")
    parents = model.parents_[child]
    values = VALUES.get(child, tuple(range(model.tables_[child].shape[1])))
    used = {(b.child, tuple(b.config.items())): b.used_count for b in model.backoffs_}
    true_parents = SIMULATOR_PARENTS.get(child)
    compare = simulator is not None and true_parents is not None and set(parents) == set(true_parents)
    rows = []
    sizes = [len(VALUES[p]) if p in VALUES else N_STATES for p in parents]
    for u, codes in enumerate(np.ndindex(*sizes) if sizes else [()]):
        config = {p: int(c + (VALUES[p][0] if p in VALUES else 0)) for p, c in zip(parents, codes)}
        n = used.get((child, tuple(config.items())), int(model.counts_[child][u].sum()))
        total = n + float(model.alpha) * len(values)
        row: dict[str, Any] = {**config, "rows": n}
        truth = simulator_conditional(child, config, simulator) if compare and simulator is not None else None
        for j, v in enumerate(values):
            p = float(model.tables_[child][u, j])
            lo, hi = stats.beta.ppf([(1 - confidence) / 2, (1 + confidence) / 2], p * total, (1 - p) * total)
            row[f"P={v}"], row[f"lo={v}"], row[f"hi={v}"] = p, float(lo), float(hi)
            if truth is not None:
                row[f"simulator P={v}"] = float(truth[j])
        rows.append(row)
    return pd.DataFrame(rows)


def apply_overrides(model: CausalWorldModel, overrides: Mapping[str, Any] | str | os.PathLike[str]) -> CausalWorldModel:
    """Replace conditional distributions by a clinician's, then recompile; recorded in ``overrides_``.

    ``overrides`` (a mapping or a JSON file): ``{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"},
    "p": [0.4, 0.6]}], ...}`` -- ``when`` names every parent of the variable (an action by its
    name or index), ``p`` one probability per value of the variable in order (``C``: No, Yes;
    ``RP``: NR, IR, RR; ``E``: Neg, Neu, Pos).

    A ``when`` given twice for one variable (by action name or index alike) is refused: nothing is
    applied, rather than one entry silently replacing the other. Applying a later file that names a
    situation again replaces it (both are recorded in ``overrides_``, in order).

    :raises ValueError: an override for an unknown variable, a ``when`` that does not name exactly
        the parents or names an impossible value, the same ``when`` twice, or ``p`` that is not a
        distribution over the values (nothing is applied then).
    """
    model._check_fitted()
    doc: Any = overrides
    source = ""  # the file's name, in front of every message about it
    if not isinstance(overrides, Mapping):
        doc = read_json_file(Path(overrides), "world-model overrides (.json)")
        source = f"{overrides}: "
    if not isinstance(doc, Mapping):
        raise ValueError("overrides must map a t+1 variable to a list of {'when': ..., 'p': [...]} entries")
    applied = []
    tables = {k: v.copy() for k, v in model.tables_.items()}  # the model changes only if every entry is good
    seen: dict[tuple[str, int], str] = {}  # (variable, parent configuration) -> the entry that set it
    for child, entries in doc.items():
        if child not in model.tables_ or child not in VALUES:
            raise ValueError(f"override for {child!r}: the model's conditionals are {list(model.tables_)}")
        parents = model.parents_[child]
        for k, entry in enumerate(entries if isinstance(entries, list) else [entries]):
            where = f"{source}override {child}[{k}]"
            if not isinstance(entry, Mapping) or set(entry) != {"when", "p"}:
                raise ValueError(f"{where}: expected {{'when': {{...}}, 'p': [...]}}, got {entry!r}")
            when = dict(entry["when"])
            if set(when) != set(parents):
                raise ValueError(f"{where}: 'when' must name the parents {list(parents)}, got {sorted(when)}")
            codes = []
            for p in parents:
                v = when[p]
                if p == "A_t" and isinstance(v, str):
                    if v not in ACTION_NAMES[:N_ROBOT_ACTIONS]:
                        raise ValueError(f"{where}: unknown action {v!r}")
                    v = ACTION_NAMES.index(v)
                if not is_int(v) or v not in VALUES[p]:
                    raise ValueError(f"{where}: {p} = {v!r} is not one of {list(VALUES[p])}")
                codes.append(int(v) - VALUES[p][0])
            probs = np.asarray(entry["p"], dtype=float)
            if probs.shape != (len(VALUES[child]),) or not np.all(np.isfinite(probs)) or (probs < 0).any():
                raise ValueError(f"{where}: 'p' must be {len(VALUES[child])} probabilities, got {entry['p']!r}")
            if abs(probs.sum() - 1.0) > 1e-6:
                raise ValueError(f"{where}: 'p' sums to {probs.sum():g}, not 1")
            u = int(config_index([np.array([c]) for c in codes], [len(VALUES[p]) for p in parents], 1)[0])
            if (child, u) in seen:
                raise ValueError(
                    f"{where}: the same 'when' as {seen[child, u].removeprefix(source)} ({when}); give each "
                    "situation once (which of the two should win is for the clinician to say)"
                )
            seen[child, u] = where
            tables[child][u] = probs / probs.sum()
            applied.append({"variable": child, "when": when, "p": probs.tolist()})
    check_tables(tables)
    model.tables_ = tables
    model.overrides_ = [*getattr(model, "overrides_", []), *applied]
    return model.recompile()


def review_markdown(model: CausalWorldModel, simulator: PatientParams | None = None) -> list[str]:
    """The review report's section: per t+1 variable its parents and its fitted conditional
    (rows, probability and 95% interval per value, the simulator's beside it when known)."""
    model._check_fitted()
    lines = [
        "## 7. What happens next: the world model",
        "",
        "The graph above, turned into a model of the patient: for each factor after the robot's action, "
        "the chance of each value given its causes in the graph, counted in the data (Dirichlet "
        f"smoothing, alpha = {float(model.alpha):g}; a situation seen fewer than {int(model.min_count)} "
        "times borrows the estimate of a broader situation, listed below). A planner can look ahead with "
        "it. To change a distribution, write `world_model_overrides.json` (see `docs/world-model.md`): "
        '`{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.5, 0.5]}]}`.',
        "",
    ]
    for child in model.order_:
        if child not in VALUES:
            continue
        table = conditional_table(model, child, simulator=simulator)
        parents = list(model.parents_[child])
        values = VALUES[child]
        lines += [f"### {child}: given {', '.join(parents) if parents else 'nothing'}", ""]
        sim = any(c.startswith("simulator") for c in table.columns)
        head = [*parents, "rows", *(f"P({child}={v}) [95%]" for v in values)]
        head += [f"simulator P({child}={v})" for v in values] if sim else []
        lines += ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
        for r in table.to_dict("records"):
            cells = [str(r[p]) for p in parents] + [str(r["rows"])]
            cells += [f"{r[f'P={v}']:.2f} [{r[f'lo={v}']:.2f}, {r[f'hi={v}']:.2f}]" for v in values]
            cells += [f"{r[f'simulator P={v}']:.2f}" for v in values] if sim else []
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if model.backoffs_:
        lines += [f"{len(model.backoffs_)} situation(s) had too few rows and borrowed a broader estimate.", ""]
    return lines
