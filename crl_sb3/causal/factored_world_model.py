"""Moved: the model to ``crl_sb3.world_model.factored_model``, the planning maths to ``crl_sb3.mdp``,
the Taxi experiment to ``crl_sb3.reproduce.taxi`` (this path is deprecated)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.world_model.factored_model": [
            "REWARD", "FactoredParents", "FactoredWorldModel", "Graph", "factored_parents",
        ],
        "crl_sb3.mdp": ["FinitePlan", "MDPArrays", "finite_horizon_dp", "optimal_value", "random_value", "value_in"],
        "crl_sb3.reproduce.taxi": [
            "TAXI_HORIZON", "summarize_experiment", "taxi_action_mask", "taxi_experiment", "taxi_graph", "true_arrays",
        ],
    },
)  # fmt: skip
