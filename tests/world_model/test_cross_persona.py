"""The confusion-mood persona: a real cross-factor effect that the own-past factorisation cannot represent."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.envs.patient import known_personas, make_patient
from crl_sb3.envs.personas import VARIANT_PERSONAS, persona_params, variant_params


def test_the_variant_is_data_the_default_with_one_override():
    assert "confusion-mood" in VARIANT_PERSONAS and "confusion-mood" in known_personas()
    default, variant = persona_params("default"), variant_params("confusion-mood")
    changed = [n for n in default if default[n] != variant[n]]
    assert changed == ["emo_confused"] and variant["emo_confused"] == -4.0
    assert make_patient("confusion-mood").name == "confusion-mood"
    with pytest.raises(ValueError, match="variant"):
        variant_params("nope")


def _neg_given_confusion(persona: str) -> list[tuple[float, float]]:
    """Per (E_t, A_t) cell with enough rows: P(E'=Neg | C'=Yes) - P(E'=Neg | C'=No) and its standard error.

    The own-past factorisation says E_t1 depends on E_t and A_t alone, so within such a cell this difference is 0."""
    data = collect_transitions(20_000, seed=5, persona=persona)
    robot = data[data["A_t"] < 6]
    out = []
    for _, cell in robot.groupby(["E_t", "A_t"]):
        yes, no = cell[cell["C_t1"] == 1], cell[cell["C_t1"] == 0]
        if len(yes) < 40 or len(no) < 40:
            continue
        p1, p0 = (yes["E_t1"] == -1).mean(), (no["E_t1"] == -1).mean()
        se = np.sqrt(p1 * (1 - p1) / len(yes) + p0 * (1 - p0) / len(no) + 1e-12)
        out.append((float(p1 - p0), float(se)))
    return out


def test_confusion_drives_the_mood_where_the_naive_graph_says_it_cannot():
    cells = _neg_given_confusion("confusion-mood")
    assert len(cells) >= 6
    # in most cells the difference is beyond 4 standard errors of the sampling error, and never negative beyond 2
    beyond = [d > 4 * se for d, se in cells]
    assert sum(beyond) >= len(cells) // 2, cells
    assert all(d > -2 * se for d, se in cells)
    # the largest effect is large: at least 0.3 in probability
    assert max(d for d, _ in cells) > 0.3


def test_the_default_personas_effect_is_much_weaker():
    variant = max(d for d, _ in _neg_given_confusion("confusion-mood"))
    default = max(d for d, _ in _neg_given_confusion("default"))
    assert variant > default + 0.2
