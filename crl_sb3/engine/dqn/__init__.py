"""The batched DQN engine: many DQN runs of the epoch protocol in lockstep, in one process.

SB3's DQN pays Python and torch dispatch costs per env step per run; on an 18-state env that is
nearly all of its time. Here the runs' Q-networks are one stack of parameters
([`StackedQNetworks`][crl_sb3.engine.dqn.networks.StackedQNetworks]), their envs, rule, router
and replay buffers step together in compiled code, and one Adam step updates every run. Same
hyperparameters, update schedule and routing semantics as [`CRLDQN`][crl_sb3.dqn.CRLDQN]
through the harness (``docs/performance.md``, ``tests/engine/test_dqn_engine.py``). Needs the
``sb3`` extra (torch) and the ``engine`` extra (numba).
"""

from crl_sb3.engine.dqn.dqn_run import run_dqn
from crl_sb3.engine.dqn.spec import DQNBatchResult, DQNHyperparameters, DQNRunSpec

__all__ = ["DQNBatchResult", "DQNHyperparameters", "DQNRunSpec", "run_dqn"]
