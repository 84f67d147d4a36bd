"""Dyna's cost: the planning updates and the per-epoch refit, each beside what it adds to.

* the batch engine: 4 runs of ``rl`` and of ``dyna`` (10 planning updates per step, the true
  graph), 200 epochs each, steps per second side by side; the ratio is the cost of planning;
* the refit: the compiled refit (``dyna_kernels.refit``) against the reference
  (``CausalWorldModel.fit_counts``) on the same counts, the best of 20;
* the SB3 path: ``DynaQ`` against ``QLearning`` (``rl``), 60 episodes each.

    python benchmarks/dyna_speed.py
"""

from __future__ import annotations

import time
import warnings

import gymnasium as gym
import numpy as np
from _timing import best_of  # benchmarks/_timing.py (run as python benchmarks/<name>.py)

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.dyna import DynaQ
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine import dyna_kernels as dk
from crl_sb3.engine.kernel_inputs import dyna_arrays
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.harness import train
from crl_sb3.qlearning import QLearning
from crl_sb3.world_model import CausalWorldModel
from crl_sb3.world_model.dyna_counts import UNIFORM_GIVE_CHOICE


def main() -> None:
    patient = make_patient("default")
    truth = CausalGraph.from_truth(ground_truth_graph(patient))

    # the engine, side by side
    def engine(method: str) -> float:
        specs = [RunSpec(method, seed=s, epochs=200, eval_episodes=0, world_model=truth) for s in range(4)]
        run(specs[:1])  # compiled
        start = time.perf_counter()
        result = run(specs)
        return float(result.steps.sum()) / (time.perf_counter() - start)

    rl, dyna = engine("rl"), engine("dyna")
    print(f"engine, 4 runs x 200 epochs: rl {rl:,.0f} steps/s, dyna (k=10) {dyna:,.0f} steps/s: {rl / dyna:.1f}x")

    # the refit
    transitions = np.random.default_rng(0).poisson(40 * patient.transitions).astype(float)
    give_choice = np.random.default_rng(1).poisson(10 * patient.give_choice).astype(float)
    graphs, settings, codes, sizes, fallback = dyna_arrays([RunSpec("dyna", world_model=truth)])
    g, prob = graphs[0], np.zeros(codes.shape[1])
    p, c = np.zeros((18, 6, 18)), np.zeros((18, 3))

    def compiled() -> None:
        dk.refit(transitions.ravel(), give_choice, codes, sizes, g[0], g[1:4], g[4], int(settings[0, 2]),
                 settings[0, 0], settings[0, 1], fallback, prob, p, c)  # fmt: skip

    def reference() -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            CausalWorldModel(truth, give_choice_fallback=UNIFORM_GIVE_CHOICE).fit_counts(transitions, give_choice)

    compiled()
    t_compiled, t_reference = best_of(compiled, 20), best_of(reference, 20)
    print(
        f"refit (true graph): compiled {t_compiled * 1e6:,.0f} us, reference {t_reference * 1e3:,.1f} ms: "
        f"{t_reference / t_compiled:.0f}x"
    )

    # the SB3 path, side by side
    def sb3(model: object) -> float:
        start = time.perf_counter()
        train(model, episodes=60)
        return float(model.num_timesteps) / (time.perf_counter() - start)  # type: ignore[attr-defined]

    env = gym.make("ReminiscenceTherapy-v0")
    q = sb3(QLearning("TabularPolicy", env, method="rl", seed=0))
    d = sb3(DynaQ("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), world_model=truth, seed=0))
    print(f"SB3 path, 60 episodes: QLearning {q:,.0f} steps/s, DynaQ (k=10) {d:,.0f} steps/s: {q / d:.1f}x")


if __name__ == "__main__":
    main()
