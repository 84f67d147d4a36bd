"""The bounds ``python -m crl_sb3.zoo`` holds sizes and counts to: far above any run of this
package, below what would fail later with a ``MemoryError`` or run for months (docs/zoo.md)."""

#: ``n_timesteps`` (the file's, and ``-n``): at most a billion steps (about two months of CRLDQN on
#: the RT env on one core); more is a typo, not a run
MAX_TIMESTEPS = 10**9
#: ``buffer_size``: at most ten million transitions (about 0.4 GB on the RT env, 0.6 GB on CartPole;
#: SB3 allocates the whole buffer when the model is built)
MAX_BUFFER_SIZE = 10**7
#: ``batch_size``: at most 100,000 samples per gradient step
MAX_BATCH_SIZE = 10**5
#: ``n_envs``: at most 256 parallel envs
MAX_N_ENVS = 256
#: ``--seed``: NumPy's seeds are 0 .. 2**32 - 1 (a negative seed: the zoo picks one)
MAX_SEED = 2**32 - 1
#: key -> (lowest, highest, whether a float with a whole value is accepted)
INTEGER_BOUNDS: dict[str, tuple[int, int, bool]] = {
    "n_timesteps": (1, MAX_TIMESTEPS, True),  # the zoo takes int() of it: 2e4 is fine
    "buffer_size": (1, MAX_BUFFER_SIZE, False),
    "batch_size": (1, MAX_BATCH_SIZE, False),
    "n_envs": (1, MAX_N_ENVS, False),
    "learning_starts": (0, MAX_TIMESTEPS, True),
    "target_update_interval": (1, MAX_TIMESTEPS, True),
}
