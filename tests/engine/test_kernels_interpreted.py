"""The numba kernels' twin tests once more with ``NUMBA_DISABLE_JIT=1``, so that coverage measures the kernel code.

Compiled code is invisible to coverage; interpreted, the same kernels run as Python. The twin
tests (each holds a kernel to its Python reference) run in a subprocess, which coverage measures
when the suite runs under ``--cov`` (``patch = ["subprocess"]`` in ``[tool.coverage.run]``). The
test files are found by name anywhere under ``tests/``, so a file that moves is still run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]

#: test file -> the tests of it that drive the kernels (small enough to run interpreted)
TWINS: dict[str, list[str]] = {
    "test_rule_twin.py": ["test_numba_rule_equals_the_python_rule_on_random_sequences", "test_kernel_constants"],
    "test_engine.py": [
        "test_engine_update_gives_the_reference_q_table_exactly",
        "test_same_seed_same_results_whatever_the_threads",
        "test_evaluating_the_leading_epochs_only_changes_nothing_else",
    ],
    "test_dyna.py": [
        "test_the_compiled_refit_is_the_world_models_fit_bit_for_bit",
        "test_before_any_give_choice_outcome_the_compiled_refit_uses_the_fallback",
        "test_the_compiled_planning_update_is_the_references",
        "test_without_planning_steps_dyna_is_rl_exactly",
    ],
    "test_dqn_engine.py": [
        "test_a_run_takes_sb3s_gradient_steps_exactly",
        "test_the_written_out_gradient_is_autograds",
        "test_the_numba_adam_is_torchs_adam",
        "test_stored_transitions_follow_the_patient_the_rewards_and_the_rule",
    ],
    "test_exact.py": ["test_values_match_the_reference_forward_pass", "test_strategy_policy_is_the_routers_mixture"],
    "test_stats.py": ["test_resampled_iqm_is_trim_mean_of_the_resample"],
}


def _twin_files() -> list[Path]:
    found = []
    for name in TWINS:
        paths = sorted(TESTS.rglob(name))
        assert len(paths) == 1, f"expected one {name} under tests/, found {paths}"
        found.append(paths[0])
    return found


@pytest.mark.slow
def test_the_kernels_twin_tests_pass_interpreted() -> None:
    files = _twin_files()
    selection = " or ".join(test for tests in TWINS.values() for test in tests)
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0", "-m", "slow or not slow"]
    result = subprocess.run(
        [*command, "-W", "ignore::RuntimeWarning", "-k", selection, *map(str, files)],
        cwd=TESTS.parent,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert " passed" in result.stdout and " failed" not in result.stdout
