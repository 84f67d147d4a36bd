"""The prior: its type, binding, the named priors and the ablations' variants."""
