"""Exact tabular MDP maths: arrays and their checks, finite-horizon dynamic programming, policy evaluation.

numpy only; nothing here imports the env or the learners, so every layer above can call it.
"""

from crl_sb3.mdp.arrays import MDPArrays, check_distribution, check_horizon, check_mdp, one_blas_thread
from crl_sb3.mdp.finite_horizon import FinitePlan, finite_horizon_dp, optimal_value, random_value, value_in

__all__ = [
    "FinitePlan",
    "MDPArrays",
    "check_distribution",
    "check_horizon",
    "check_mdp",
    "finite_horizon_dp",
    "one_blas_thread",
    "optimal_value",
    "random_value",
    "value_in",
]
