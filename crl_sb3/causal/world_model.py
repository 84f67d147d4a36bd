"""Moved to [`crl_sb3.world_model`][]: the RT env's model is ``crl_sb3.world_model.session_head``,
the estimator ``crl_sb3.world_model.tables``, the file ``crl_sb3.world_model.io`` (this path is deprecated)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.world_model.session_head": ["CausalWorldModel"],
        "crl_sb3.world_model.tables": [
            "UNFACTORED", "Backoff", "Parents", "WorldModelError", "check_acyclic", "check_tables", "keep_order",
            "topological",
        ],
        "crl_sb3.world_model.rt_record": ["CHILDREN", "VALUES", "cell_codes"],
        "crl_sb3.world_model.rt_graph": ["graph_parents"],
        "crl_sb3.world_model.io": ["MODEL_FORMAT", "MODEL_VERSION", "is_world_model_file"],
    },
)  # fmt: skip
