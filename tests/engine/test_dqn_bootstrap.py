"""The batched DQN engine's bootstrap variants: the forced flag in the buffer and the target table."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from crl_sb3.engine.dqn import DQNRunSpec, run_dqn
from crl_sb3.engine.dqn.lockstep import LockstepEnvs
from crl_sb3.engine.dqn.networks import StackedQNetworks
from crl_sb3.engine.dqn.spec import DQNHyperparameters
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES


def test_forced_flag_marks_the_steps_before_a_forced_give_choice() -> None:
    hp = DQNHyperparameters.from_kwargs({"buffer_size": 5000})
    envs = LockstepEnvs.build([DQNRunSpec("rl", seed=1, epochs=1, episodes_per_epoch=40)], hp)
    envs.collect(np.zeros((1, N_STATES), dtype=np.int64), 3000)
    n = int(envs.steps[0])
    cols = envs.filled(0)
    assert envs.forced is not None
    forced, actions, dones = envs.forced[0, :n], cols["actions"], cols["dones"]
    # a flag is set exactly where the episode goes on and the next action is the rule's GiveChoice
    nxt = np.r_[actions[1:], -1]
    assert forced.sum() > 10
    np.testing.assert_array_equal(forced[:-1] == 1, (nxt[:-1] == GIVE_CHOICE) & (dones[:-1] == 0))


@pytest.mark.parametrize("bootstrap", ["all", "max", "forced"])
def test_target_table_per_bootstrap(bootstrap: str) -> None:
    net = StackedQNetworks(2, N_STATES, N_ACTIONS, [16], [0, 1], 1e-3, 0.95, 10.0, bootstrap=bootstrap,
                           n_free=N_ROBOT_ACTIONS)  # fmt: skip
    q = net.q_table(target=True).numpy()
    want = q.max(axis=2) if bootstrap == "all" else q[:, :, :N_ROBOT_ACTIONS].max(axis=2)
    if bootstrap == "forced":
        want = np.concatenate([want, q[:, :, GIVE_CHOICE]], axis=1)
    np.testing.assert_array_equal(net._target_max, want)


def test_bootstrap_is_validated() -> None:
    with pytest.raises(ValueError, match="bootstrap must be one of"):
        run_dqn([DQNRunSpec("rl", epochs=1)], bootstrap="sarsa")
    with pytest.raises(ValueError, match="bootstrap must be one of"):
        StackedQNetworks(1, N_STATES, N_ACTIONS, [8], [0], 1e-3, 0.95, 10.0, bootstrap="mean")


def test_all_is_the_default_and_forced_differs() -> None:
    spec = DQNRunSpec("rl", seed=2, epochs=2, episodes_per_epoch=10)
    hp = {"learning_starts": 50}
    default = run_dqn([spec], hp)
    same = run_dqn([spec], hp, bootstrap="all")
    forced = run_dqn([spec], hp, bootstrap="forced")
    np.testing.assert_array_equal(default.losses, same.losses)
    assert not np.array_equal(default.losses, forced.losses, equal_nan=True)
    assert th.is_tensor(th.zeros(1))
