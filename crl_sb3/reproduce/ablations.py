"""Moved: the ablations stage is ``crl_sb3.reproduce.stages`` (its runs, transfer, tables, figures and
report section) and its prior variants are [`crl_sb3.priors.variants`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.priors.variants": [
            "CENSUS_OUTCOMES",
            "CENSUS_PERMUTATIONS",
            "REPORTED_ACTIONS",
            "adversarial_prior",
            "paper_table_prior",
            "permuted_dag_census",
            "permuted_graph",
            "permuted_prior",
            "random_prior",
            "reported_prior",
            "state_permutation",
        ],
        "crl_sb3.reproduce.stages.ablations": [
            "MAIN",
            "PRIOR_METHODS",
            "RL_REFERENCE",
            "RULE_OFF",
            "UNIT_ARRAYS",
            "UNIT_LAYOUT",
            "WORLD_MODEL",
            "ablation_task",
            "learned_effects",
            "prior_variants",
            "run_ablations",
            "variants",
            "world_model_prior",
        ],
        "crl_sb3.reproduce.stages.transfer": [
            "ENSEMBLE",
            "final_policies",
            "transfer_names",
            "transfer_personas",
            "transfer_values",
        ],
        "crl_sb3.reproduce.stages.ablation_tables": ["ablation_tables", "save_ablation_tables"],
        "crl_sb3.reproduce.stages.ablation_figures": ["ablation_figures"],
        "crl_sb3.reproduce.stages.ablation_section": ["ablation_section"],
    },
)
