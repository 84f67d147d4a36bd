"""Moved: the pipeline to [`crl_sb3.priors.discover`][], ``learned_world_model`` to
[`crl_sb3.world_model.learn`][] (this path is removed in 0.3.0)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.priors.discover": [
            "LINEAR_STAGE", "OUTPUTS", "STAGES", "FactoredDiscovery", "discover_prior", "learned_prior",
            "run_discovery",
        ],
        "crl_sb3.world_model.learn": ["learned_world_model"],
    },
)  # fmt: skip
