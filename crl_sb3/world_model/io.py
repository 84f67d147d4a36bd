"""The RT world model as a JSON file, written atomically and validated on the way back.

[`save_model`][] writes the settings, parents, counts and probabilities atomically (standard JSON
only); [`load_model`][] refuses a damaged or hand-edited file with an error naming the key and,
for a table, the row.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crl_sb3._checks import is_int, is_number
from crl_sb3._io import atomic_write_text, json_kind, read_json_file
from crl_sb3.envs.patient import PatientModel
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import N_STATES
from crl_sb3.world_model.rt_graph import graph_parents
from crl_sb3.world_model.rt_record import VALUES
from crl_sb3.world_model.tables import UNFACTORED, Backoff, Parents, WorldModelError, topological

if TYPE_CHECKING:
    from crl_sb3.world_model.session_head import CausalWorldModel

MODEL_FORMAT = "crl_sb3.causal_world_model"
MODEL_VERSION = 1


def is_world_model_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a JSON file [`save_model`][] wrote (by its ``format``; any
    unreadable or other file: ``False``)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return json_kind(doc) == "a causal world model"


#: the keys of a saved model's file ([`model_json`][]; ``overrides`` may be absent)
_FILE_KEYS = (
    "graph", "alpha", "min_count", "reward", "n_rows", "parents", "tables", "counts", "transitions",
    "give_choice", "give_choice_counts", "ambiguous_give_choice", "backoffs",
)  # fmt: skip
#: how far a file's table rows may be from summing to 1 (``check_tables``' tolerance)
_ROW_TOLERANCE = 1e-9
#: how far a file's tables, compiled, may be from its ``transitions`` (rounding; they are renormalised)
_FILE_TOLERANCE = 1e-6


def _keys(names: Sequence[str]) -> str:
    return (
        ("the key " if len(names) == 1 else "the keys ")
        + ", ".join(repr(n) for n in names)
        + (" is" if len(names) == 1 else " are")
    )


def _checked_alpha(value: Any) -> float:
    """A file's ``alpha``: a positive, finite number (as the constructor's check, before any fit)."""
    if not is_number(value) or not np.isfinite(value) or value <= 0:
        raise WorldModelError(f"'alpha' must be a positive number of pseudo-counts, got {value!r}")
    return float(value)


def _checked_count(doc: Mapping[str, Any], key: str) -> int:
    """A file's whole number ``doc[key]`` >= 0 (``min_count``, ``n_rows``, ...)."""
    value = doc[key]
    if not is_int(value) or value < 0:
        raise WorldModelError(f"{key!r} must be a whole number >= 0, got {value!r}")
    return int(value)


def _checked_graph(doc: Mapping[str, Any]) -> tuple[Mapping[str, tuple[str, ...]] | str, Parents]:
    """A file's ``graph`` and ``parents``: valid (acyclic, a cycle named), and the same graph."""
    graph, stored = doc["graph"], doc["parents"]
    if not isinstance(stored, Mapping) or not all(isinstance(v, list) for v in stored.values()):
        raise WorldModelError(f"'parents' must map each variable to a list of its parents, got {stored!r}")
    if graph == UNFACTORED:
        unfactored: Parents = {"s_t1": ("A_t", "s_t")}
        if {k: tuple(v) for k, v in stored.items()} != unfactored:
            raise WorldModelError(f"'parents' of an unfactored model must be {unfactored}, got {stored!r}")
        return UNFACTORED, unfactored
    if not isinstance(graph, Mapping) or not all(isinstance(v, list) for v in graph.values()):
        raise WorldModelError(f"'graph' must be {UNFACTORED!r} or map each t+1 variable to its parents, got {graph!r}")
    checked = []
    for key, mapping in (("graph", graph), ("parents", stored)):
        try:
            checked.append(graph_parents(mapping))
        except WorldModelError as exc:
            raise WorldModelError(f"{key!r}: {exc}") from None
    from_graph, parents = checked
    if from_graph != parents:
        raise WorldModelError(f"'parents' {dict(stored)} are not the parents of 'graph' {dict(graph)}")
    return {k: tuple(v) for k, v in graph.items()}, parents


def _row_name(parents: Sequence[str], sizes: Sequence[int], row: int) -> str:
    """``A_t=Explain, C_t=1``: the parent values of a table's row (its mixed-radix index)."""
    from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS

    if not parents:
        return "the only row"
    codes = np.unravel_index(row, tuple(sizes))
    shown = []
    for p, c in zip(parents, codes):
        value = ACTION_NAMES[int(c)] if p == "A_t" else STATE_LABELS[int(c)] if p == "s_t" else int(c) + VALUES[p][0]
        shown.append(f"{p}={value}")
    return ", ".join(shown)


def _checked_tables(
    doc: Mapping[str, Any], key: str, parents: Parents, *, distributions: bool
) -> dict[str, np.ndarray]:
    """A file's ``tables`` (``distributions``: each row one probability distribution)
    or ``counts`` (finite, non-negative): one per variable of ``parents``, of the shape they give."""
    raw = doc[key]
    if not isinstance(raw, Mapping) or set(raw) != set(parents):
        shown = sorted(raw) if isinstance(raw, Mapping) else type(raw).__name__
        raise WorldModelError(f"{key!r} must hold one table per variable {list(parents)}, got {shown}")
    out = {}
    for child, ps in parents.items():
        sizes = [N_STATES if p == "s_t" else len(VALUES[p]) for p in ps]
        n_values = N_STATES if child == "s_t1" else len(VALUES[child])
        shape = (int(np.prod(sizes)), n_values)
        try:
            table = np.asarray(raw[child], dtype=float)
        except (TypeError, ValueError):
            table = np.zeros(0)
        where = f"{key}[{child!r}]"
        if table.shape != shape:
            raise WorldModelError(
                f"{where} must be {shape[0]} rows (one per value of {list(ps) or 'no parents'}) of {n_values} "
                f"numbers (one per value of {child}), got shape {table.shape}"
            )
        for row in range(shape[0]):
            values = table[row]
            problem = None
            if not np.all(np.isfinite(values)) or (values < 0).any():
                problem = (
                    "holds a negative or non-finite number" if distributions else "holds a negative or non-finite count"
                )
            elif distributions and abs(values.sum() - 1.0) > _ROW_TOLERANCE:
                problem = f"sums to {values.sum():.6g}, not 1"
            if problem is not None:
                raise WorldModelError(
                    f"{where} row {row} ({_row_name(ps, sizes, row)}) {values.tolist()} {problem}"
                    + (f": each row is one probability distribution over {child}'s values" if distributions else "")
                )
        out[child] = table
    return out


def _checked_counts(doc: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    """A file's array of counts ``doc[key]``: of ``shape``, finite and non-negative."""
    try:
        counts = np.asarray(doc[key], dtype=float)
    except (TypeError, ValueError):
        counts = np.zeros(0)
    if counts.shape != shape or not np.all(np.isfinite(counts)) or (counts < 0).any():
        raise WorldModelError(f"{key!r} must be non-negative counts of shape {shape}, got shape {counts.shape}")
    return counts


def model_json(model: CausalWorldModel) -> dict[str, Any]:
    """A fitted model as JSON: settings, parents, counts and probabilities."""
    model._check_fitted()
    return {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION,
        "graph": UNFACTORED if isinstance(model.graph, str) else {k: list(v) for k, v in model.parents_.items()},
        "alpha": float(model.alpha),
        "min_count": int(model.min_count),
        "reward": RewardConfig.from_any(model.reward).__dict__,
        "n_rows": int(model.n_rows_),
        "parents": {k: list(v) for k, v in model.parents_.items()},
        "tables": {k: v.tolist() for k, v in model.tables_.items()},
        "counts": {k: v.tolist() for k, v in model.counts_.items()},
        "transitions": model.transitions_.tolist(),
        "give_choice": model.give_choice_.tolist(),
        "give_choice_counts": model.give_choice_counts_.tolist(),
        "ambiguous_give_choice": int(model.ambiguous_give_choice_),
        "backoffs": [b.__dict__ | {"used": list(b.used)} for b in model.backoffs_],
        "overrides": list(getattr(model, "overrides_", [])),
    }


def save_model(model: CausalWorldModel, path: str | os.PathLike[str]) -> Path:
    """Write a fitted model as JSON, atomically."""
    path = Path(path)
    atomic_write_text(path, json.dumps(model_json(model), indent=1, allow_nan=False))  # standard JSON only
    return path


def load_model(cls: type[CausalWorldModel], path: str | os.PathLike[str]) -> CausalWorldModel:
    """Read a model [`save_model`][] wrote, validated before anything uses it: the format; every key
    present; ``alpha`` and ``min_count`` as the constructor takes them; ``graph`` and ``parents``
    valid and acyclic (a cycle is named) and the same; every conditional table of the shape its
    parents give, each row one probability distribution (a bad row is named with its parent
    values); the tables compiling to the stored ``transitions`` (a table edited by hand, not
    through ``apply_overrides``, would otherwise be ignored by every planner); the compiled arrays
    distributions.

    :param cls: the class to build (``CausalWorldModel`` or a subclass).
    :param path: the file.
    :raises WorldModelError: (a ``ValueError``) naming the file, the key and, for a table, the row.
    """
    doc = read_json_file(Path(path), "a causal world model (.json)")
    if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT or doc.get("version") != MODEL_VERSION:
        raise WorldModelError(f"{path}: not a {MODEL_FORMAT!r} version {MODEL_VERSION} file")
    missing = [key for key in _FILE_KEYS if key not in doc]
    if missing:
        raise WorldModelError(
            f"{path}: a damaged world-model file: {_keys(missing)} missing (a saved model holds {list(_FILE_KEYS)})"
        )
    try:
        graph, parents = _checked_graph(doc)
        model = cls(graph, alpha=_checked_alpha(doc["alpha"]), min_count=_checked_count(doc, "min_count"),
                    reward=doc["reward"])  # fmt: skip
        RewardConfig.from_any(model.reward)
        model.parents_ = parents
        model.order_ = ("s_t1",) if graph == UNFACTORED else topological(parents)
        model.tables_ = _checked_tables(doc, "tables", parents, distributions=True)
        model.counts_ = _checked_tables(doc, "counts", parents, distributions=False)
        try:
            patient = PatientModel(doc["transitions"], doc["give_choice"])  # validates the distributions
        except (TypeError, ValueError) as exc:
            raise WorldModelError(f"a damaged world-model file ({exc})") from None
        model.transitions_, model.give_choice_ = patient.transitions, patient.give_choice
        model.give_choice_counts_ = _checked_counts(doc, "give_choice_counts", (N_STATES, 3))
        model.ambiguous_give_choice_ = _checked_count(doc, "ambiguous_give_choice")
        model.n_rows_ = _checked_count(doc, "n_rows")
        model.overrides_ = list(doc.get("overrides", []))
        model.backoffs_ = [
            Backoff(b["child"], b["config"], b["count"], tuple(b["used"]), b["used_count"]) for b in doc["backoffs"]
        ]
        compiled = model._compiled_transitions()
        gap = float(np.abs(compiled - model.transitions_).max())
        if gap > _FILE_TOLERANCE:
            raise WorldModelError(
                f"'tables' and 'transitions' disagree (by up to {gap:.3g}): a table was edited by hand; change a "
                "conditional with `crl-sb3 override --world-model` (CausalWorldModel.apply_overrides), which "
                "recompiles the transitions"
            )
    except WorldModelError as exc:
        raise WorldModelError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise WorldModelError(f"{path}: a damaged world-model file ({type(exc).__name__}: {exc})") from None
    return model
