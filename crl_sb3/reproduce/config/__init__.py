"""The experiment config: a YAML file, every value validated on load, before any work starts.

``load_config(path)`` returns a [`ReproduceConfig`][crl_sb3.reproduce.config.reproduce_config.ReproduceConfig];
anything wrong raises [`ConfigError`][crl_sb3.reproduce.config.loading.ConfigError] naming the file,
every offending key and its line. The sections are [`crl_sb3.reproduce.config.sections`][] (the
``dqn`` one: [`crl_sb3.reproduce.config.dqn_section`][]), the whole and its fingerprints
[`crl_sb3.reproduce.config.reproduce_config`][], reading and error messages
[`crl_sb3.reproduce.config.loading`][], the built-in configs [`crl_sb3.reproduce.config.presets`][].
"""

from crl_sb3.reproduce.config.dqn_section import DQNHyperparameters, DQNSection
from crl_sb3.reproduce.config.loading import ConfigError, load_config, parse_config
from crl_sb3.reproduce.config.presets import BUILTIN_CONFIGS, resolve_config_path
from crl_sb3.reproduce.config.replications_section import ReplicationSection
from crl_sb3.reproduce.config.reproduce_config import ReproduceConfig
from crl_sb3.reproduce.config.sections import (
    MAX_EPISODES,
    MAX_EPOCHS,
    MAX_RUN_EPOCHS,
    MAX_SEED,
    MAX_SEEDS,
    MAX_STEPS,
    WORLD_MODEL_SIZES,
    AblationPrior,
    AblationSection,
    CausalSection,
    EnsembleSection,
    EvaluationSection,
    ExecutorSection,
    MethodName,
    StatisticsSection,
    SweepSection,
    TabularSection,
    WorldModelSection,
)

__all__ = [
    "BUILTIN_CONFIGS",
    "MAX_EPISODES",
    "MAX_EPOCHS",
    "MAX_RUN_EPOCHS",
    "MAX_SEED",
    "MAX_SEEDS",
    "MAX_STEPS",
    "WORLD_MODEL_SIZES",
    "AblationPrior",
    "AblationSection",
    "CausalSection",
    "ConfigError",
    "DQNHyperparameters",
    "DQNSection",
    "EnsembleSection",
    "EvaluationSection",
    "ExecutorSection",
    "MethodName",
    "ReplicationSection",
    "ReproduceConfig",
    "StatisticsSection",
    "SweepSection",
    "TabularSection",
    "WorldModelSection",
    "load_config",
    "parse_config",
    "resolve_config_path",
]
