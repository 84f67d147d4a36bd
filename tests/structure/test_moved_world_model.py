"""The world models' old import paths still work, with a DeprecationWarning naming the new home."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

_WM = "crl_sb3.causal.world_model"
_FWM = "crl_sb3.causal.factored_world_model"
_DYNA = "crl_sb3.causal.dyna_model"

#: (old module, name, new module)
MOVED = [
    *((_WM, name, "crl_sb3.world_model.session_head") for name in ("CausalWorldModel",)),
    *(
        (_WM, name, "crl_sb3.world_model.tables")
        for name in (
            "UNFACTORED",
            "Backoff",
            "Parents",
            "WorldModelError",
            "check_acyclic",
            "check_tables",
            "keep_order",
            "topological",
        )
    ),
    *((_WM, name, "crl_sb3.world_model.rt_record") for name in ("CHILDREN", "VALUES", "cell_codes")),
    (_WM, "graph_parents", "crl_sb3.world_model.rt_graph"),
    *((_WM, name, "crl_sb3.world_model.io") for name in ("MODEL_FORMAT", "MODEL_VERSION", "is_world_model_file")),
    *(
        (_FWM, name, "crl_sb3.world_model.factored_model")
        for name in ("REWARD", "FactoredParents", "FactoredWorldModel", "Graph", "factored_parents")
    ),
    *(
        (_FWM, name, "crl_sb3.mdp")
        for name in ("FinitePlan", "MDPArrays", "finite_horizon_dp", "optimal_value", "random_value", "value_in")
    ),
    *(
        (_FWM, name, "crl_sb3.reproduce.taxi")
        for name in (
            "TAXI_HORIZON",
            "summarize_experiment",
            "taxi_action_mask",
            "taxi_experiment",
            "taxi_graph",
            "true_arrays",
        )
    ),
    *(
        (_DYNA, name, "crl_sb3.world_model.dyna_counts")
        for name in ("UNIFORM_GIVE_CHOICE", "DynaModel", "WorldModelSpec", "give_choice_outcome", "template")
    ),
    *(
        ("crl_sb3.causal", name, "crl_sb3.world_model")
        for name in ("CausalWorldModel", "DynaModel", "FactoredWorldModel", "WorldModelError")
    ),
    ("crl_sb3.causal", "taxi_graph", "crl_sb3.reproduce.taxi"),
    ("crl_sb3.causal", "true_arrays", "crl_sb3.reproduce.taxi"),
    ("crl_sb3.causal.pipeline", "learned_world_model", "crl_sb3.world_model.learn"),
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED, ids=[f"{o}.{n}" for o, n, _ in MOVED])
def test_the_old_path_still_works(old: str, name: str, new: str) -> None:
    assert_moved(old, name, new)


@pytest.mark.parametrize("old", [_WM, _FWM, _DYNA])
def test_a_name_that_did_not_move_is_an_attribute_error(old: str) -> None:
    import importlib

    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        _ = importlib.import_module(old).no_such_name
