"""The batched DQN engine and CRLDQN through SB3 agree statistically, with the power to see a change.

Each run's curves are valued exactly (every epoch's greedy table through the session model), so
the only noise left is the runs' own. 12 seeds per path, 8 epochs of 30 episodes (about 8,600
env steps and 2,000 gradient steps per run); per method, mode and metric, the mean over epochs
is compared with Welch's t-test, 20 tests at a family-wise 1% (Bonferroni). A learning rate of
1e-4 instead of 1e-3 must be detected by the same tests.
"""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy import stats

from crl_sb3.engine.dqn import DQNRunSpec, run_dqn
from crl_sb3.engine.exact import exact_curves
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.priors import oracle_prior, prior_actions

SEEDS, EPOCHS = 12, 8
METHODS = ("rl", "crl_dynamic")
COMPARED = ("mean_return", "mean_length", "early_stop_rate", "share_length_ge_40", "override_rate")
ALPHA = 0.01 / (len(METHODS) * len(MODES) * len(COMPARED))


def _sb3_run(args):
    from crl_sb3.reproduce.dqn_protocol import run_dqn_protocol
    from crl_sb3.reproduce.runs import dqn_exact_arrays

    method, seed, prior = args
    result = run_dqn_protocol(
        method, seed, prior, epochs=EPOCHS, episodes_per_epoch=30, eval_episodes=1, final_episodes=1
    )
    return dqn_exact_arrays(result, {"prior": prior.tolist(), "persona": "default"})["exact"]


def _batched(prior, learning_rate):
    specs = [
        DQNRunSpec(m, seed=s, prior=prior, epochs=EPOCHS, eval_episodes=0, final_episodes=0)
        for m in METHODS
        for s in range(SEEDS)
    ]
    return exact_curves(run_dqn(specs, {"learning_rate": learning_rate})).metrics


def _p_values(a, b):
    a = a.reshape(len(METHODS), SEEDS, EPOCHS, len(MODES), -1).mean(axis=2)
    b = b.reshape(len(METHODS), SEEDS, EPOCHS, len(MODES), -1).mean(axis=2)
    return {
        (method, mode, metric): stats.ttest_ind(
            a[i, :, m, METRICS.index(metric)], b[i, :, m, METRICS.index(metric)], equal_var=False
        ).pvalue
        for i, method in enumerate(METHODS)
        for m, mode in enumerate(MODES)
        for metric in COMPARED
    }


@pytest.mark.slow
def test_batched_and_sb3_dqn_agree_and_a_perturbed_learning_rate_is_detected():
    prior = prior_actions(oracle_prior("default"))
    # spawn: a forked child of a process that already runs torch's OpenMP threads aborts
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        reference = np.stack(list(pool.map(_sb3_run, [(m, 1000 + s, prior) for m in METHODS for s in range(SEEDS)])))
    same = _p_values(reference, _batched(prior, 1e-3))
    assert min(same.values()) >= ALPHA, same
    perturbed = _p_values(reference, _batched(prior, 1e-4))
    assert min(perturbed.values()) < ALPHA, perturbed  # the tests have the power to see a 10x lr change
