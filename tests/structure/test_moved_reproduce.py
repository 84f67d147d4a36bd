"""The old import paths of ``crl_sb3.reproduce``'s moved modules keep working for one release."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

MOVED = [
    ("crl_sb3.reproduce.pipeline", "reproduce", "crl_sb3.reproduce.driver"),
    ("crl_sb3.reproduce.pipeline", "Workspace", "crl_sb3.reproduce.workspace"),
    ("crl_sb3.reproduce.report", "write_report", "crl_sb3.reproduce.paper_report"),
    ("crl_sb3.reproduce.report", "scorecard", "crl_sb3.reproduce.paper_report"),
    ("crl_sb3.reproduce.executors", "saved_units", "crl_sb3.reproduce.workspace"),
    ("crl_sb3.reproduce.executors", "run_units", "crl_sb3.reproduce.workspace"),
    ("crl_sb3.reproduce.ablations", "reported_prior", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "random_prior", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "adversarial_prior", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "state_permutation", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "permuted_prior", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "permuted_dag_census", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "CENSUS_OUTCOMES", "crl_sb3.priors.variants"),
    ("crl_sb3.reproduce.ablations", "run_ablations", "crl_sb3.reproduce.stages.ablations"),
    ("crl_sb3.reproduce.ablations", "transfer_personas", "crl_sb3.reproduce.stages.transfer"),
    ("crl_sb3.reproduce.ablations", "ablation_tables", "crl_sb3.reproduce.stages.ablation_tables"),
    ("crl_sb3.reproduce.ablations", "ablation_figures", "crl_sb3.reproduce.stages.ablation_figures"),
    ("crl_sb3.reproduce.ablations", "ablation_section", "crl_sb3.reproduce.stages.ablation_section"),
    ("crl_sb3.reproduce.world_model", "experiment_graphs", "crl_sb3.reproduce.stages.planning_data"),
    ("crl_sb3.reproduce.world_model", "run_sweep", "crl_sb3.reproduce.stages.planning_data"),
    ("crl_sb3.reproduce.world_model", "run_stage", "crl_sb3.reproduce.stages.planning"),
    ("crl_sb3.reproduce.world_model", "verdict", "crl_sb3.reproduce.stages.planning"),
    ("crl_sb3.reproduce.world_model", "failure_revisited", "crl_sb3.reproduce.stages.planning_failure"),
    ("crl_sb3.reproduce.ensemble", "run_ensemble", "crl_sb3.reproduce.stages.simulator_fits"),
    ("crl_sb3.reproduce.ensemble", "holds_table", "crl_sb3.reproduce.stages.simulator_fits"),
    ("crl_sb3.reproduce.sweep", "variant_name", "crl_sb3.reproduce.stages.sweep"),
    ("crl_sb3.reproduce.sweep", "run_sweep", "crl_sb3.reproduce.stages.sweep"),
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_moved(old: str, name: str, new: str) -> None:
    assert_moved(old, name, new)


def test_an_unknown_name_is_still_an_error() -> None:
    import crl_sb3.reproduce.ablations as old

    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        _ = old.nothing
