"""Deprecated: the batch engine is ``crl_sb3.engine.tabular_run``, its arrays ``crl_sb3.engine.kernel_inputs``."""

from crl_sb3._deprecated import moved

_FORWARD = {
    name: moved(__name__, new, names)
    for new, names in {
        "crl_sb3.engine.tabular_run": ["BatchResult", "RunSpec", "check_counts", "run"],
        "crl_sb3.engine.kernel_inputs": ["ModelArrays", "compile_models", "dyna_arrays", "prior_tables"],
    }.items()
    for name in names
}


def __getattr__(name: str) -> object:
    if name not in _FORWARD:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return _FORWARD[name](name)
