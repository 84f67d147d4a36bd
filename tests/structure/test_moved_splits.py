"""The old import paths of the names the split modules gave away still work, with a warning."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

MOVED = [
    # causal/factored.py keeps FactorSpec, the known specs and the dataset; collecting it has its own module
    *[
        ("crl_sb3.causal.factored", name, "crl_sb3.causal.factored_collection")
        for name in ("collect_factored_transitions", "collection_rules", "is_rt_env")
    ],
    # causal/effects.py keeps the RT env's CATE; the factored env's difference in means has its own module
    *[
        ("crl_sb3.causal.effects", name, "crl_sb3.causal.factored_effects")
        for name in ("estimate_factored_cate", "factored_effect_rows")
    ],
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_moved(old: str, name: str, new: str) -> None:
    assert_moved(old, name, new)
