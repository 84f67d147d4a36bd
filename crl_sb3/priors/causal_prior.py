"""The causal prior: a per-state action suggestion with provenance and clinician overrides.

``CausalPrior.from_cate`` suggests, in each state, the action with the best estimated effect
on the immediate reward (EasyPrompt's effect is 0 by definition, so it wins when every other
effect is negative) -- only where every action's cell has at least ``min_count`` rows; elsewhere
the suggestion is ``None``. A clinician-overrides file (state -> action, or ``null`` to withdraw
a suggestion) wins over the estimate. Saved as JSON with a schema version.

A prior is over the RT env's 18 states and six robot actions, or over any env's states and
actions (``states=`` / ``actions=``, e.g. from
[`estimate_factored_cate`][crl_sb3.causal.factored_effects.estimate_factored_cate]): then its file has
one more field, ``"space": {"states": [...], "actions": [...]}``, and
[`as_array`][crl_sb3.priors.causal_prior.CausalPrior.as_array] has one entry per state (-1: no
suggestion) -- the contract the CRL routers take.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from crl_sb3._io import atomic_write_text, json_kind, read_json_file
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, STATE_LABELS

if TYPE_CHECKING:  # the causal extra (pandas): only for the annotations, so the prior loads without it
    from crl_sb3.causal.effects import CateResult

PRIOR_SCHEMA = "crl_sb3.causal_prior"
PRIOR_SCHEMA_VERSION = 1
_LIBRARIES = ("crl-sb3", "numpy", "pandas", "causal-learn", "lingam", "econml", "dowhy", "scikit-learn", "gymnasium")
#: The actions an RT prior may suggest: the six robot actions (GiveChoice is the safety rule's).
ROBOT_ACTIONS: tuple[str, ...] = ACTION_NAMES[:N_ROBOT_ACTIONS]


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


def _action(value: Any, where: str, actions: tuple[str, ...] = ROBOT_ACTIONS) -> str | None:
    if value is None:
        return None
    if isinstance(value, str) and value in actions:
        return value
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(actions):
        return actions[value]
    what = "a robot action" if actions == ROBOT_ACTIONS else "an action of this prior"
    raise CausalPriorError(f"{where}: {value!r} is not {what}; expected one of {_listed(actions)} or null")


def _state(label: Any, where: str, states: tuple[str, ...] = STATE_LABELS) -> str:
    if not isinstance(label, str) or label not in states:
        example = "NR_Neu_No" if states == STATE_LABELS else states[0]
        raise CausalPriorError(f"{where}: unknown state {label!r}; expected labels such as {example!r}")
    return label


def _listed(names: tuple[str, ...], limit: int = 12) -> str:
    shown = [*names[:limit], *(["..."] if len(names) > limit else [])]
    return str(shown)


def _space(states: Any, actions: Any) -> tuple[tuple[str, ...] | None, tuple[str, ...] | None]:
    """The prior's states and actions, checked; ``(None, None)`` for the RT env's."""
    out = []
    for what, names, default in (("states", states, STATE_LABELS), ("actions", actions, ROBOT_ACTIONS)):
        if names is None:
            out.append(default)
            continue
        items = tuple(names) if isinstance(names, (list, tuple)) else None
        if not items or not all(isinstance(n, str) and n for n in items) or len(set(items)) != len(items):
            raise CausalPriorError(f"the prior's {what} must be distinct non-empty strings, got {names!r}")
        out.append(items)
    if tuple(out) == (STATE_LABELS, ROBOT_ACTIONS):
        return None, None  # the RT env's: the file stays in the RT format
    return out[0], out[1]


@dataclass
class CausalPrior:
    """Per-state suggested actions.

    :param estimated: the data's suggestion per state label (``None`` where unsupported).
    :param overrides: clinician overrides, state label -> action name or ``None``.
    :param effects: the estimated effects behind the suggestion, per state and action.
    :param provenance: dataset hash, methods, seed, settings, library versions.
    :param states: the state labels in index order (``None``: the RT env's 18, ``STATE_LABELS``).
    :param actions: the action names it may suggest, in index order (``None``: the RT env's six
        robot actions). Given as the RT env's, both become ``None``.
    """

    estimated: dict[str, str | None]
    overrides: dict[str, str | None] = field(default_factory=dict)
    effects: dict[str, dict[str, float | None]] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    states: tuple[str, ...] | None = None
    actions: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.states, self.actions = _space(self.states, self.actions)
        labels, names = self.state_labels, self.action_names
        if set(self.estimated) != set(labels):
            missing = sorted(set(labels) - set(self.estimated))
            extra = sorted(set(self.estimated) - set(labels))
            raise CausalPriorError(
                f"the prior must cover the {len(labels)} states: missing {_listed(tuple(missing))}, "
                f"unknown {_listed(tuple(map(str, extra)))}"
            )
        self.estimated = {s: _action(a, f"suggestion for {s}", names) for s, a in self.estimated.items()}
        self.effects = _checked_effects(self.effects)
        self.overrides = {
            _state(s, "override", labels): _action(a, f"override for {s}", names) for s, a in self.overrides.items()
        }

    @property
    def state_labels(self) -> tuple[str, ...]:
        """The state labels in index order."""
        return STATE_LABELS if self.states is None else self.states

    @property
    def action_names(self) -> tuple[str, ...]:
        """The names of the actions the prior may suggest, in index order."""
        return ROBOT_ACTIONS if self.actions is None else self.actions

    # -- building ------------------------------------------------------------------------
    @classmethod
    def from_cate(
        cls, cate: CateResult, provenance: dict[str, Any] | None = None, ties: Literal["lowest", "none"] = "lowest"
    ) -> CausalPrior:
        """Suggest the best-effect action (EasyPrompt = 0) in every fully supported state.

        On a factored env's table (``cate.states`` set): in each state with at least one allowed
        action and no masked allowed cell, the allowed action with the best effect (the state's
        reference counts 0); actions not allowed there are left out, and a state with a thin cell
        or none allowed gets ``None``.

        :param cate: the effect table.
        :param provenance: recorded in the prior (dataset hash, seed, ...).
        :param ties: when several actions share the best effect (to 1e-12): ``"lowest"`` suggests
            the lowest-numbered of them (the RT pipeline's rule; its estimates never tie), ``"none"``
            suggests nothing -- the data do not prefer one, as in a deterministic env whose moves all
            cost the same (Taxi).
        """
        if ties not in ("lowest", "none"):
            raise ValueError(f"ties must be 'lowest' or 'none', got {ties!r}")
        prov = {
            "min_count": cate.settings.get("min_count"),
            "estimator": cate.settings.get("estimator"),
            "libraries": library_versions(),
            **(provenance or {}),
        }
        if cate.states is not None and cate.actions is not None:
            suggested, behind = _factored_suggestions(cate, ties)
            return cls(suggested, {}, behind, prov, states=cate.states, actions=cate.actions)
        table = cate.table
        estimated: dict[str, str | None] = {}
        effects: dict[str, dict[str, float | None]] = {}
        for label in STATE_LABELS:
            rows = table[table["state"] == label]
            supported = not rows["masked"].any()
            effects[label] = {ACTION_NAMES[0]: 0.0}
            for row in rows.itertuples():
                effects[label][str(row.action)] = None if row.masked else float(row.effect)
            values = {a: v for a, v in effects[label].items() if v is not None}
            estimated[label] = _best(values, ACTION_NAMES, ties) if supported else None
        return cls(estimated, {}, effects, prov)

    # -- queries -------------------------------------------------------------------------
    @property
    def suggestions(self) -> dict[str, str | None]:
        """The suggestion per state with the overrides applied."""
        return {s: self.overrides.get(s, a) if s in self.overrides else a for s, a in self.estimated.items()}

    def action(self, state: int) -> int | None:
        """The suggested action index for a state index, or ``None``."""
        labels = self.state_labels
        if not 0 <= int(state) < len(labels):
            raise ValueError(f"state index must be in [0, {len(labels)}), got {state!r}")
        name = self.suggestions[labels[int(state)]]
        return None if name is None else self.action_names.index(name)

    def as_array(self) -> np.ndarray:
        """Suggested action per state index, -1 where there is none (for routers and engines):
        int64, one entry per state."""
        index = {name: i for i, name in enumerate(self.action_names)}
        suggestions = self.suggestions
        return np.array(
            [-1 if (a := suggestions[label]) is None else index[a] for label in self.state_labels], dtype=np.int64
        )

    def with_overrides(self, overrides: dict[str, Any] | str | os.PathLike[str]) -> CausalPrior:
        """A copy with clinician overrides (a mapping or a JSON file ``{"state": "Action"}``)."""
        if not isinstance(overrides, dict):
            overrides = load_overrides(overrides, states=self.state_labels, actions=self.action_names)
        merged = {**self.overrides, **overrides}
        return CausalPrior(
            dict(self.estimated), merged, self.effects, dict(self.provenance), states=self.states, actions=self.actions
        )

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
        if self.states is not None:  # another env's prior: name its states and actions
            doc["space"] = {"states": list(self.state_labels), "actions": list(self.action_names)}
        copied: dict[str, Any] = json.loads(json.dumps(doc))
        return copied

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the prior as JSON, atomically: standard JSON, so a non-finite number anywhere (which
        Python would write as a bare ``NaN``/``Infinity`` that other JSON readers reject) is refused.

        :raises CausalPriorError: naming the field that holds a non-finite number; nothing is written.
        """
        doc = self.to_json_dict()
        where = _non_finite(doc)
        if where is not None:
            raise CausalPriorError(f"cannot write {path}: {where} is not a finite number (JSON has no NaN or infinity)")
        atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=False, allow_nan=False) + "\n")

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
            space = doc.get("space")
            if space is not None and not (isinstance(space, dict) and set(space) == {"states", "actions"}):
                raise CausalPriorError(f"'space' must be an object with 'states' and 'actions', got {space!r}")
            prior = cls(
                dict(doc["estimated"]),
                dict(doc.get("overrides", {})),
                dict(doc.get("effects", {})),
                dict(doc.get("provenance", {})),
                states=None if space is None else space["states"],
                actions=None if space is None else space["actions"],
            )
        except CausalPriorError as exc:
            raise CausalPriorError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:  # ValueError: dict() of a string or a list of pairs
            raise CausalPriorError(f"{path}: malformed prior ({exc!r})") from None
        if "suggestions" in doc and doc["suggestions"] != prior.suggestions:
            raise CausalPriorError(f"{path}: 'suggestions' disagree with 'estimated' + 'overrides' (edited by hand?)")
        return prior


def _checked_effects(effects: Any) -> dict[str, dict[str, float | None]]:
    """The effects behind the suggestions: per state, per action a finite number or ``None`` (no
    estimate). A NaN or an infinity -- a hand edit, or a file Python wrote as bare ``NaN`` -- is refused
    by name: saved, it would be JSON no other reader accepts, and it is no effect a clinician can weigh."""
    if not isinstance(effects, dict) or not all(isinstance(v, dict) for v in effects.values()):
        raise CausalPriorError(f"'effects' must map each state to {{action: effect or null}}, got {effects!r}")
    out: dict[str, dict[str, float | None]] = {}
    for state, row in effects.items():
        out[state] = {}
        for action, value in row.items():
            if value is not None:
                number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
                if not number or not np.isfinite(value):
                    raise CausalPriorError(
                        f"effect of {action} in {state} is {value!r}: an effect must be a finite number, "
                        "or null where there is no estimate"
                    )
                value = float(value)
            out[state][action] = value
    return out


def _non_finite(doc: Any, where: str = "") -> str | None:
    """The path (``provenance.alpha``) of the first non-finite number in a JSON-able ``doc``, or None."""
    if isinstance(doc, float) and not np.isfinite(doc):
        return where or "the document"
    if isinstance(doc, dict):
        items: Any = doc.items()
    elif isinstance(doc, list):
        items = enumerate(doc)
    else:
        return None
    for key, value in items:
        found = _non_finite(value, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None


def load_overrides(
    path: str | os.PathLike[str], *, states: Sequence[str] | None = None, actions: Sequence[str] | None = None
) -> dict[str, str | None]:
    """Read a clinician-overrides file: a JSON object mapping state labels to action names
    (or ``null`` to withdraw the suggestion), e.g. ``{"NR_Neg_Yes": "Comfort"}``.

    :param states: the prior's state labels (default: the RT env's).
    :param actions: the actions it may suggest (default: the RT env's robot actions).
    """
    path = Path(path)
    labels = STATE_LABELS if states is None else tuple(states)
    names = ROBOT_ACTIONS if actions is None else tuple(actions)
    # a state given twice is an error: json would keep the last value and drop the other silently
    doc = _read_json(path, "a clinician-overrides .json file")
    if not isinstance(doc, dict):
        raise CausalPriorError(f"{path}: expected a JSON object mapping states to actions")
    return {_state(s, f"{path}", labels): _action(a, f"{path}, {s}", names) for s, a in doc.items()}


def _read_json(path: Path, expected: str) -> Any:
    """Parse a JSON file; a missing file stays FileNotFoundError, anything else is our error.

    :param path: the file.
    :param expected: what it should be, for the messages.
    """
    return read_json_file(path, expected, CausalPriorError)


def _best(values: dict[str, float], order: Sequence[str], ties: str) -> str | None:
    """The action with the best effect; a tie (to 1e-12) goes to the lowest-numbered action, or
    to nobody with ``ties="none"``."""
    if not values:
        return None
    index = {a: i for i, a in enumerate(order)}
    if ties == "lowest":  # exact ties, as the RT pipeline always did
        return max(values, key=lambda a: (values[a], -index[a]))
    top = max(values.values())
    best = [a for a, v in values.items() if v >= top - 1e-12 * max(1.0, abs(top))]
    return best[0] if len(best) == 1 else None


def _factored_suggestions(
    cate: CateResult, ties: str = "lowest"
) -> tuple[dict[str, str | None], dict[str, dict[str, float | None]]]:
    """The suggestion and the effects behind it per state of a factored env's table (see
    [`CausalPrior.from_cate`][])."""
    assert cate.states is not None
    estimated: dict[str, str | None] = dict.fromkeys(cate.states)
    effects: dict[str, dict[str, float | None]] = {label: {} for label in cate.states}
    table = cate.table[cate.table["allowed"]]
    thin: set[str] = set()
    for row in table.itertuples():
        label = str(row.state)
        effects[label][str(row.action)] = None if row.masked else float(row.effect)
        if row.masked:
            thin.add(label)
    for label, values in effects.items():
        if label not in thin:  # every allowed cell has a number
            estimated[label] = _best({a: v for a, v in values.items() if v is not None}, cate.actions or (), ties)
    return estimated, effects
