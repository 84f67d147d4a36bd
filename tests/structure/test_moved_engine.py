"""The engine's old import paths (renamed modules) still work, with a DeprecationWarning."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

_SESSION_KERNELS = ("GIVE_CHOICE", "START", "N_ROBOT", "M_RETURN", "M_OVERRIDES", "N_METRICS", "rule_fires",
                    "rule_next_streaks", "route_unforced", "session_step")  # fmt: skip
_RUN = ("BatchResult", "RunSpec", "check_counts", "run")
_INPUTS = ("ModelArrays", "compile_models", "dyna_arrays", "prior_tables")
_DQN_KERNELS = ("collect", "evaluate_tables", "sample", "sample_indices", "N_INT_COLUMNS", "N_STATE_COLUMNS")

MOVED = [
    *(("crl_sb3.engine.engine", name, "crl_sb3.engine.tabular_run") for name in _RUN),
    *(("crl_sb3.engine.engine", name, "crl_sb3.engine.kernel_inputs") for name in _INPUTS),
    *(("crl_sb3.engine.kernels", name, "crl_sb3.engine.session_kernels") for name in _SESSION_KERNELS),
    ("crl_sb3.engine.kernels", "run_batch", "crl_sb3.engine.tabular_kernels"),
    ("crl_sb3.engine.kernels", "td_update", "crl_sb3.engine.tabular_kernels"),
    ("crl_sb3.engine.kernels", "new_dyna", "crl_sb3.engine.dyna_kernels"),
    ("crl_sb3.engine.dqn.engine", "run_dqn", "crl_sb3.engine.dqn.dqn_run"),
    ("crl_sb3.engine.dqn.engine", "epoch_weights", "crl_sb3.engine.dqn.dqn_run"),
    *(("crl_sb3.engine.dqn.kernels", name, "crl_sb3.engine.dqn.dqn_kernels") for name in _DQN_KERNELS),
]  # fmt: skip


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_old_engine_path_still_works(old: str, name: str, new: str) -> None:
    assert_moved(old, name, new)


@pytest.mark.parametrize("old", ["crl_sb3.engine.engine", "crl_sb3.engine.kernels"])
def test_an_unknown_name_of_an_old_path_is_an_attribute_error(old: str) -> None:
    import importlib

    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        getattr(importlib.import_module(old), "nothing")  # noqa: B009
