import math

import numpy as np
import pytest

from crl_sb3.common.methods import METHODS, get_method
from crl_sb3.common.routing import BRANCHES, Router
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import GiveChoiceRule, SafetyTracker
from crl_sb3.envs.spaces import encode

Z = 4.0  # per-share bound; ~1e-4 two-sided


def within_binomial(count, n, p):
    return abs(count / n - p) <= Z * math.sqrt(p * (1 - p) / n) + 1e-12


@pytest.mark.parametrize("method", list(METHODS))
def test_static_and_dynamic_branch_shares_match_the_weights(method, prior):
    schedule = METHODS[method].schedule
    router = Router(schedule, prior if METHODS[method].needs_prior else None, seed=1)
    n_envs, steps = 8, 4000
    learner = np.zeros(n_envs, dtype=np.int64)
    states = np.full(n_envs, 2)
    for bucket in range(4):  # progress buckets: the dynamic schedule moves, the static does not
        router.counts[:] = 0
        lo = bucket / 4
        weights = []
        for k in range(steps // 4):
            p = lo + (k + 0.5) / steps
            router.route(learner, states, np.zeros(n_envs, dtype=bool), p)
            weights.append(schedule.weights(p))
        n = int(router.counts.sum())
        w_rl, w_dag = np.mean(weights, axis=0)
        assert within_binomial(router.counts[BRANCHES.index("rl")], n, w_rl)
        assert within_binomial(router.counts[BRANCHES.index("dag")], n, w_dag)
        assert within_binomial(router.counts[BRANCHES.index("random")], n, 1 - w_rl - w_dag)


def test_router_actions_by_branch(prior):
    router = Router(WeightSchedule.static(0.0, 1.0), prior, seed=0)
    states = np.arange(18)
    actions, branches = router.route(np.zeros(18, dtype=np.int64), states, np.zeros(18, dtype=bool), 0.0)
    np.testing.assert_array_equal(actions, prior)
    forced = np.zeros(18, dtype=bool)
    forced[[3, 7]] = True
    actions, branches = router.route(np.zeros(18, dtype=np.int64), states, forced, 0.0)
    assert (actions[forced] == 6).all() and (branches[forced] == 0).all()
    # a state without a suggestion falls back to the learner's action
    holes = prior.copy()
    holes[5] = -1
    router = Router(WeightSchedule.static(0.0, 1.0), holes, seed=0)
    actions, branches = router.route(np.full(18, 4, dtype=np.int64), states, np.zeros(18, dtype=bool), 0.0)
    assert actions[5] == 4 and branches[5] == BRANCHES.index("dag_none")


def test_router_is_seeded_with_one_coin_per_env(prior):
    a = Router(METHODS["crl_static"].schedule, prior, seed=3)
    b = Router(METHODS["crl_static"].schedule, prior, seed=3)
    args = (np.zeros(4, dtype=np.int64), np.arange(4), np.zeros(4, dtype=bool), 0.5)
    for _ in range(50):
        x, y = a.route(*args), b.route(*args)
        np.testing.assert_array_equal(x[0], y[0])
    branches = np.array([a.route(*args)[1] for _ in range(200)])
    assert len({tuple(col) for col in branches.T}) == 4  # envs get their own coins


def test_tracker_counts_streaks_per_env_and_resets():
    tracker = SafetyTracker(GiveChoiceRule(k_neg=2, k_conf=3), n_envs=2)
    neg_clear, neu_confused = encode(0, -1, 0), encode(0, 0, 1)
    tracker.update(np.array([0, 0]), np.array([neg_clear, neu_confused]), np.array([False, False]))
    assert list(tracker.forced()) == [False, False]
    fires = tracker.update(np.array([0, 0]), np.array([neg_clear, neu_confused]), np.array([False, True]))
    assert list(fires) == [True, False] and list(tracker.forced()) == [True, False]
    assert list(tracker.conf) == [0, 0]  # env 1's episode ended: counters reset
    tracker.update(np.array([6, 0]), np.array([neg_clear, neu_confused]), np.array([False, False]))
    assert list(tracker.neg) == [0, 0]  # GiveChoice resets


@pytest.mark.parametrize(
    ("args", "message"),
    [((-0.1, 0.5), "w_rl must be >= 0"), ((0.6, 0.5), "must be <= 1"), ((0.2, 0.7, 0.9, 0.2), "schedule end")],
)
def test_bad_weights(args, message):
    with pytest.raises(ValueError, match=message):
        WeightSchedule(*args)


def test_unknown_method_and_missing_prior():
    with pytest.raises(ValueError, match="unknown method 'crl'"):
        get_method("crl")
    with pytest.raises(ValueError, match="no prior was given"):
        Router(METHODS["dag"].schedule, None)
    with pytest.raises(ValueError, match=r"shape \(18,\)"):
        Router(METHODS["dag"].schedule, np.zeros(16, dtype=int))
    with pytest.raises(ValueError, match="robot actions 0-5"):
        Router(METHODS["dag"].schedule, np.full(18, 6))
