"""The causal prior: a per-state action suggestion with provenance and clinician overrides.

``CausalPrior.from_cate`` suggests, in each state, the action with the best estimated effect
on the immediate reward (EasyPrompt's effect is 0 by definition, so it wins when every other
effect is negative) -- only where every action's cell has at least ``min_count`` rows; elsewhere
the suggestion is ``None``. A clinician-overrides file (state -> action, or ``null`` to withdraw
a suggestion) wins over the estimate. Saved as JSON with a schema version.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3._io import atomic_write_text, json_kind, read_json_file
from crl_sb3.causal.effects import CateResult
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES, STATE_LABELS

PRIOR_SCHEMA = "crl_sb3.causal_prior"
PRIOR_SCHEMA_VERSION = 1
_LIBRARIES = ("crl-sb3", "numpy", "pandas", "causal-learn", "lingam", "econml", "dowhy", "scikit-learn", "gymnasium")


class CausalPriorError(ValueError):
    """A prior or overrides file that cannot be used."""


def library_versions() -> dict[str, str]:
    """Installed versions of the libraries the pipeline depends on."""
    out = {}
    for name in _LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _action(value: Any, where: str) -> str | None:
    if value is None:
        return None
    if isinstance(value, str) and value in ACTION_NAMES[:N_ROBOT_ACTIONS]:
        return value
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < N_ROBOT_ACTIONS:
        return ACTION_NAMES[value]
    raise CausalPriorError(
        f"{where}: {value!r} is not a robot action; expected one of {list(ACTION_NAMES[:N_ROBOT_ACTIONS])} or null"
    )


def _state(label: Any, where: str) -> str:
    if label not in STATE_LABELS:
        raise CausalPriorError(f"{where}: unknown state {label!r}; expected labels such as 'NR_Neu_No'")
    return str(label)


@dataclass
class CausalPrior:
    """Per-state suggested actions.

    :param estimated: the data's suggestion per state label (``None`` where unsupported).
    :param overrides: clinician overrides, state label -> action name or ``None``.
    :param effects: the estimated effects behind the suggestion, per state and action.
    :param provenance: dataset hash, methods, seed, settings, library versions.
    """

    estimated: dict[str, str | None]
    overrides: dict[str, str | None] = field(default_factory=dict)
    effects: dict[str, dict[str, float | None]] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if set(self.estimated) != set(STATE_LABELS):
            missing = sorted(set(STATE_LABELS) - set(self.estimated))
            extra = sorted(set(self.estimated) - set(STATE_LABELS))
            raise CausalPriorError(f"the prior must cover the 18 states: missing {missing}, unknown {extra}")
        self.estimated = {s: _action(a, f"suggestion for {s}") for s, a in self.estimated.items()}
        self.overrides = {_state(s, "override"): _action(a, f"override for {s}") for s, a in self.overrides.items()}

    # -- building ------------------------------------------------------------------------
    @classmethod
    def from_cate(cls, cate: CateResult, provenance: dict[str, Any] | None = None) -> CausalPrior:
        """Suggest the best-effect action (EasyPrompt = 0) in every fully supported state."""
        table = cate.table
        estimated: dict[str, str | None] = {}
        effects: dict[str, dict[str, float | None]] = {}
        for label in STATE_LABELS:
            rows = table[table["state"] == label]
            supported = not rows["masked"].any()
            effects[label] = {ACTION_NAMES[0]: 0.0}
            for row in rows.itertuples():
                effects[label][str(row.action)] = None if row.masked else float(row.effect)
            if supported:
                values = {a: v for a, v in effects[label].items() if v is not None}
                estimated[label] = max(values, key=lambda a: (values[a], -ACTION_NAMES.index(a)))
            else:
                estimated[label] = None
        prov = {
            "min_count": cate.settings.get("min_count"),
            "estimator": cate.settings.get("estimator"),
            "libraries": library_versions(),
            **(provenance or {}),
        }
        return cls(estimated, {}, effects, prov)

    # -- queries -------------------------------------------------------------------------
    @property
    def suggestions(self) -> dict[str, str | None]:
        """The suggestion per state with the overrides applied."""
        return {s: self.overrides.get(s, a) if s in self.overrides else a for s, a in self.estimated.items()}

    def action(self, state: int) -> int | None:
        """The suggested action index for a state index, or ``None``."""
        if not 0 <= int(state) < N_STATES:
            raise ValueError(f"state index must be in [0, 18), got {state!r}")
        name = self.suggestions[STATE_LABELS[int(state)]]
        return None if name is None else ACTION_NAMES.index(name)

    def as_array(self) -> np.ndarray:
        """Suggested action per state index, -1 where there is none (for routers and engines)."""
        return np.array([-1 if (a := self.action(s)) is None else a for s in range(N_STATES)], dtype=np.int64)

    def with_overrides(self, overrides: dict[str, Any] | str | os.PathLike[str]) -> CausalPrior:
        """A copy with clinician overrides (a mapping or a JSON file ``{"state": "Action"}``)."""
        if not isinstance(overrides, dict):
            overrides = load_overrides(overrides)
        merged = {**self.overrides, **overrides}
        return CausalPrior(dict(self.estimated), merged, self.effects, dict(self.provenance))

    # -- files ---------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        """The file's content (a deep copy: editing it leaves the prior as it was)."""
        doc = {
            "schema": PRIOR_SCHEMA,
            "schema_version": PRIOR_SCHEMA_VERSION,
            "suggestions": self.suggestions,
            "estimated": self.estimated,
            "overrides": self.overrides,
            "effects": self.effects,
            "provenance": self.provenance,
        }
        copied: dict[str, Any] = json.loads(json.dumps(doc))
        return copied

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the prior as JSON, atomically."""
        atomic_write_text(path, json.dumps(self.to_json_dict(), indent=1, sort_keys=False) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CausalPrior:
        """Read and validate a prior file.

        :raises CausalPriorError: on a corrupt file, a wrong schema or version, unknown states
            or actions, or suggestions that disagree with the estimates and overrides.
        """
        path = Path(path)
        doc = _read_json(path, "a causal prior .json file")
        if not isinstance(doc, dict) or doc.get("schema") != PRIOR_SCHEMA:
            if (kind := json_kind(doc)) is not None:
                raise CausalPriorError(f"{path}: not a causal prior but {kind}")
            raise CausalPriorError(
                f"{path}: not a causal prior (schema {doc.get('schema') if isinstance(doc, dict) else None!r})"
            )
        if doc.get("schema_version") != PRIOR_SCHEMA_VERSION:
            raise CausalPriorError(
                f"{path}: schema version {doc.get('schema_version')!r}; "
                f"this crl_sb3 reads version {PRIOR_SCHEMA_VERSION}"
            )
        try:
            prior = cls(
                dict(doc["estimated"]),
                dict(doc.get("overrides", {})),
                dict(doc.get("effects", {})),
                dict(doc.get("provenance", {})),
            )
        except CausalPriorError as exc:
            raise CausalPriorError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:  # ValueError: dict() of a string or a list of pairs
            raise CausalPriorError(f"{path}: malformed prior ({exc!r})") from None
        if "suggestions" in doc and doc["suggestions"] != prior.suggestions:
            raise CausalPriorError(f"{path}: 'suggestions' disagree with 'estimated' + 'overrides' (edited by hand?)")
        return prior


def load_overrides(path: str | os.PathLike[str]) -> dict[str, str | None]:
    """Read a clinician-overrides file: a JSON object mapping state labels to action names
    (or ``null`` to withdraw the suggestion), e.g. ``{"NR_Neg_Yes": "Comfort"}``."""
    path = Path(path)
    # a state given twice is an error: json would keep the last value and drop the other silently
    doc = _read_json(path, "a clinician-overrides .json file")
    if not isinstance(doc, dict):
        raise CausalPriorError(f"{path}: expected a JSON object mapping states to actions")
    return {_state(s, f"{path}"): _action(a, f"{path}, {s}") for s, a in doc.items()}


def _read_json(path: Path, expected: str) -> Any:
    """Parse a JSON file; a missing file stays FileNotFoundError, anything else is our error.

    :param path: the file.
    :param expected: what it should be, for the messages.
    """
    return read_json_file(path, expected, CausalPriorError)
