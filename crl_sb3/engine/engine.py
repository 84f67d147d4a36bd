"""Deprecated: the batch engine is ``crl_sb3.engine.tabular_run``, its arrays ``crl_sb3.engine.kernel_inputs``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.engine.tabular_run": ["BatchResult", "RunSpec", "check_counts", "run"],
        "crl_sb3.engine.kernel_inputs": ["ModelArrays", "compile_models", "dyna_arrays", "prior_tables"],
    },
)
