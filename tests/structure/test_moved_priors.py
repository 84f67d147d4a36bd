"""The prior's old import paths still work for one release, with a DeprecationWarning (the priors move)."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

MOVED = [
    *(
        ("crl_sb3.common.prior", name, "crl_sb3.priors")
        for name in (
            "BoundPrior",
            "Prior",
            "PriorError",
            "PriorLike",
            "bind_prior",
            "check_prior_actions",
            "prior_actions",
            "table_prior",
        )
    ),
    ("crl_sb3.common.prior", "require_prior", "crl_sb3.common.methods"),
    *(
        ("crl_sb3.causal.prior", name, "crl_sb3.priors.causal_prior")
        for name in (
            "CausalPrior",
            "CausalPriorError",
            "load_overrides",
            "library_versions",
            "PRIOR_SCHEMA",
            "PRIOR_SCHEMA_VERSION",
            "ROBOT_ACTIONS",
        )
    ),
    *(
        ("crl_sb3.causal", name, "crl_sb3.priors.causal_prior")
        for name in ("CausalPrior", "CausalPriorError", "load_overrides")
    ),
    *(
        ("crl_sb3.causal", name, "crl_sb3.priors.discover")
        for name in ("FactoredDiscovery", "discover_prior", "run_discovery")
    ),
    *(
        ("crl_sb3.causal.pipeline", name, "crl_sb3.priors.discover")
        for name in (
            "FactoredDiscovery",
            "discover_prior",
            "learned_prior",
            "run_discovery",
            "OUTPUTS",
            "STAGES",
            "LINEAR_STAGE",
        )
    ),
    *(
        ("crl_sb3.causal.report", name, "crl_sb3.priors.discover_review")
        for name in ("write_report", "linear_section", "describe_state", "ACTION_TEXT", "VARIABLE_TEXT")
    ),
    ("crl_sb3.envs.reference", "oracle_prior", "crl_sb3.priors.oracle"),
    ("crl_sb3.harness", "oracle_prior", "crl_sb3.priors.oracle"),
    ("crl_sb3.harness", "resolve_prior", "crl_sb3.priors.resolve"),
    ("crl_sb3.harness", "learned_prior", "crl_sb3.priors.discover"),
    ("crl_sb3.harness", "learned_world_model", "crl_sb3.world_model.learn"),
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_an_old_prior_path_warns_and_forwards(old: str, name: str, new: str) -> None:
    assert_moved(old, name, new)


def test_the_top_level_names_come_from_the_new_homes() -> None:
    import crl_sb3
    from crl_sb3.priors.discover import learned_prior
    from crl_sb3.priors.oracle import oracle_prior

    assert crl_sb3.oracle_prior is oracle_prior and crl_sb3.learned_prior is learned_prior
