"""The numba twin of the GiveChoice rule (engine/session_kernels.py) equals the rule of envs/rule.py."""

import numpy as np
import pytest

from crl_sb3.engine import session_kernels as kernels
from crl_sb3.envs.metrics import METRICS
from crl_sb3.envs.rule import IS_CONFUSED, IS_NEG, GiveChoiceRule, SafetyTracker, next_streaks
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, START_STATE

RULES = [GiveChoiceRule(), GiveChoiceRule(1, 1), GiveChoiceRule(3, None), GiveChoiceRule(None, 2), None]


def ks(rule):
    """The kernels' encoding of a rule: k = 0 turns that part off."""
    if rule is None:
        return 0, 0
    return rule.k_neg or 0, rule.k_conf or 0


@pytest.mark.parametrize("rule", RULES, ids=repr)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numba_rule_equals_the_python_rule_on_random_sequences(rule, seed):
    rng = np.random.default_rng(seed)
    n_envs, steps = 4, 3000
    # GiveChoice rarer than the rest, so that long streaks occur
    actions = rng.choice(N_ACTIONS, size=(steps, n_envs), p=[0.16] * 6 + [0.04])
    states = rng.integers(0, N_STATES, size=(steps, n_envs))
    dones = rng.random((steps, n_envs)) < 0.05
    k_neg, k_conf = ks(rule)
    is_neg, is_conf = IS_NEG.astype(np.bool_), IS_CONFUSED.astype(np.bool_)  # as engine.run passes them
    tracker = SafetyTracker(rule, n_envs)
    py = [(0, 0)] * n_envs
    nb = [(0, 0)] * n_envs
    fired = 0
    for t in range(steps):
        forced_now = tracker.forced()
        for i in range(n_envs):
            py_fires = rule is not None and rule.fires(*py[i])
            assert kernels.rule_fires(*nb[i], k_neg, k_conf) == py_fires == forced_now[i]
        fires_next = tracker.update(actions[t], states[t], dones[t])
        for i in range(n_envs):
            a, s = int(actions[t, i]), int(states[t, i])
            py[i] = next_streaks(*py[i], a, s)
            nb[i] = tuple(kernels.rule_next_streaks(*nb[i], a, s, is_neg, is_conf))
            assert nb[i] == py[i]
            # what a learner bootstraps with: the rule in the reached state, before the episode's reset
            py_fires = rule is not None and rule.fires(*py[i])
            assert kernels.rule_fires(*nb[i], k_neg, k_conf) == py_fires == fires_next[i]
            fired += py_fires
            if dones[t, i]:
                py[i] = nb[i] = (0, 0)
            assert (int(tracker.neg[i]), int(tracker.conf[i])) == py[i]
    assert fired > 0 or rule is None  # the sequences exercise the rule


def test_kernel_constants_are_the_package_constants():
    assert kernels.GIVE_CHOICE == GIVE_CHOICE == 6 and type(kernels.GIVE_CHOICE) is int
    assert kernels.START == START_STATE and kernels.N_ROBOT == N_ROBOT_ACTIONS
    columns = [
        kernels.M_RETURN,
        kernels.M_GT150,
        kernels.M_LT50,
        kernels.M_LENGTH,
        kernels.M_GE40,
        kernels.M_OVERRIDES,
        kernels.M_STOPS,
    ]
    assert columns == list(range(len(METRICS))) and len(METRICS) == kernels.N_METRICS
