"""Moved: the ablations stage is ``crl_sb3.reproduce.stages`` (its runs, transfer, tables, figures and
report section) and its prior variants are [`crl_sb3.priors.variants`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    [
        "crl_sb3.priors.variants",
        "crl_sb3.reproduce.stages.ablations",
        "crl_sb3.reproduce.stages.transfer",
        "crl_sb3.reproduce.stages.ablation_tables",
        "crl_sb3.reproduce.stages.ablation_figures",
        "crl_sb3.reproduce.stages.ablation_section",
    ],
)
