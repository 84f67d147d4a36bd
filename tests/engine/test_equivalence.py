"""The engine and the reference path (QLearning on the Gymnasium env) agree statistically."""

import gymnasium as gym
import numpy as np
from scipy.stats import mannwhitneyu

from crl_sb3.common.evaluation import evaluate
from crl_sb3.engine import RunSpec, run
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.harness import make_model, train

SEEDS = 12
EPOCHS, PER_EPOCH, EVAL = 10, 30, 30
PAPER_METRICS = ("mean_return", "share_return_gt_150", "share_return_lt_50", "mean_length", "share_length_ge_40")
#: 10 tests (5 metrics x 2 modes) at a family-wise 1%: Bonferroni
ALPHA = 0.01 / (len(PAPER_METRICS) * len(MODES))


def reference_metrics(prior):
    rows = []
    for seed in range(SEEDS):
        model = make_model("crl_dynamic", "tabular", gym.make("ReminiscenceTherapy-v0"), prior=prior, seed=seed)
        train(model, episodes=EPOCHS * PER_EPOCH)
        env = gym.make("ReminiscenceTherapy-v0")
        rows.append({mode: evaluate(model, env, EVAL, mode=mode, seed=1000 + seed).metrics for mode in MODES})
    return rows


def engine_metrics(prior, learning_rate):
    specs = [
        RunSpec(
            "crl_dynamic",
            seed=100 + s,
            prior=prior,
            learning_rate=learning_rate,
            epochs=EPOCHS,
            episodes_per_epoch=PER_EPOCH,
            eval_episodes=EVAL,
        )
        for s in range(SEEDS)
    ]
    last = run(specs).evaluation[:, -1]  # the last epoch's evaluation, (runs, modes, metrics)
    return [{mode: dict(zip(METRICS, last[i, m])) for m, mode in enumerate(MODES)} for i in range(SEEDS)]


def p_values(a, b):
    out = {}
    for mode in MODES:
        for metric in PAPER_METRICS:
            x = [row[mode][metric] for row in a]
            y = [row[mode][metric] for row in b]
            out[(mode, metric)] = 1.0 if np.allclose(x, x[0]) and np.allclose(y, x[0]) else mannwhitneyu(x, y).pvalue
    return out


def test_curves_agree_and_a_perturbed_learning_rate_is_detected(prior):
    reference = reference_metrics(prior)
    same = p_values(reference, engine_metrics(prior, 0.05))
    assert min(same.values()) >= ALPHA, same
    perturbed = p_values(reference, engine_metrics(prior, 0.005))
    assert min(perturbed.values()) < ALPHA, perturbed  # the test has the power to see a 10x lr change
