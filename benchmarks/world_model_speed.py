"""The causal world model's speed: one fit and plan on 20,000 rows, and the data-size experiment.

* fit: ``CausalWorldModel(graph).fit`` on 20,000 random-policy rows (the true graph and the
  unfactored model), then ``SessionModel.optimal`` on the fitted arrays and the exact value of
  that plan in the true simulator; the best of 5 repeats of each;
* the experiment: 6 graphs x 8 sizes x 20 seeds (``crl_sb3.reproduce.stages.planning_data.run_sweep``)
  on 2 worker processes, its wall time, and the figures it measures (the mean share of J* per
  graph and size, and the data each graph needs to reach 95% of J*).

    python benchmarks/world_model_speed.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import time
import warnings

from _timing import best_of  # benchmarks/_timing.py (run as python benchmarks/<name>.py)

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.reproduce.stages.planning_data import SIZES, TARGET, data_to_target, experiment_graphs, run_sweep
from crl_sb3.world_model import CausalWorldModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds of the experiment (default 20)")
    args = parser.parse_args()
    data = collect_transitions(20_000, seed=0)  # the causal stage's data and graphs
    learned = {"pc": discover_pc(data), "lingam": discover_lingam(data)}
    graphs = experiment_graphs("default", learned)
    true = SessionModel(make_patient("default"))
    for name in ("truth", "unfactored"):
        graph = graphs[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            fit = best_of(lambda graph=graph: CausalWorldModel(graph).fit(data), 5)
            model = CausalWorldModel(graph).fit(data)
        planned = SessionModel(model.to_patient_model())
        plan = best_of(planned.optimal, 5)
        value = best_of(lambda planned=planned: true.evaluate(planned.policy_array(planned.optimal())), 5)
        print(f"{name:<11} fit on 20,000 rows {fit:.3f} s, plan {plan:.3f} s, plan + exact value {value:.3f} s")
    start = time.perf_counter()
    frame = run_sweep(graphs, seeds=range(1, args.seeds + 1), sizes=SIZES, workers=2)
    wall = time.perf_counter() - start
    print(f"experiment: {len(graphs)} graphs x {len(SIZES)} sizes x {args.seeds} seeds on 2 workers: {wall:.1f} s")
    table = frame.groupby(["graph", "size"], sort=False)["share"].mean().unstack("size")
    print("mean share of J* in the true simulator:")
    print(table.round(3).to_string())
    need = data_to_target(frame)
    print(f"rows to {TARGET:.0%} of J*: " + ", ".join(f"{g} {n:,.0f}" for g, n in need.items()))


if __name__ == "__main__":
    main()
