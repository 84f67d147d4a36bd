"""Sweep tasks and executors: in-process, local processes and a local Ray instance agree exactly."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from crl_sb3.common.methods import get_method
from crl_sb3.priors import oracle_prior
from crl_sb3.reproduce.driver import reproduce
from crl_sb3.reproduce.executors import LocalExecutor, RayExecutor, make_executor
from crl_sb3.reproduce.runs import method_schedule
from crl_sb3.reproduce.stages.sweep import sweep_task, variant_name, variant_payload, variants


def _payload(**extra):
    base = {
        "methods": ["rl", "crl_dynamic"],
        "seeds": [0, 1],
        "prior": oracle_prior().tolist(),
        "epochs": 5,
        "episodes_per_epoch": 3,
        "eval_episodes": 2,
        "final_episodes": 2,
        "learning_rate": 0.05,
        "gamma": 0.95,
        "exploration": 0.1,
        "persona": "default",
        "threads": 1,
        "tensorboard": None,
    }
    return {**base, **extra}


TASKS = [("base", _payload()), ("delta", _payload(reward={"delta": 1.0})), ("lr", _payload(learning_rate=0.2))]


def _same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key]["returns"], b[key]["returns"])
        np.testing.assert_array_equal(a[key]["final"], b[key]["final"])


def test_local_processes_give_the_in_process_results():
    inline = dict(LocalExecutor(1).run(sweep_task, TASKS))
    pooled = dict(LocalExecutor(2).run(sweep_task, TASKS))
    _same(inline, pooled)
    # and the variants differ from each other (the payload reaches the engine)
    assert not np.array_equal(inline["base"]["returns"], inline["delta"]["returns"])
    assert not np.array_equal(inline["base"]["returns"], inline["lr"]["returns"])
    assert inline["base"]["returns"].shape == (2, 2, 5, 2)


@pytest.mark.slow  # ~45 s: Ray's start-up and two pipeline runs (CI runs it: make test)
def test_a_local_ray_instance_gives_the_same_results_and_runs_the_pipeline(tmp_path, tiny_config):
    import ray

    _same(dict(LocalExecutor(1).run(sweep_task, TASKS)), dict(RayExecutor(None, 2).run(sweep_task, TASKS)))
    assert not ray.is_initialized()  # a local instance it started is shut down again
    local = reproduce(tiny_config, tmp_path / "local", executor="local", progress=False, log=lambda m: None)
    on_ray = reproduce(tiny_config, tmp_path / "ray", executor="ray", progress=False, log=lambda m: None)
    assert local["claims"] == on_ray["claims"]
    for table in ("sweep", "summary"):
        pd.testing.assert_frame_equal(
            pd.read_csv(tmp_path / "local" / "stats" / f"{table}.csv"),
            pd.read_csv(tmp_path / "ray" / "stats" / f"{table}.csv"),
        )


def test_executor_choice_is_checked():
    with pytest.raises(ValueError, match="unknown executor 'slurm'"):
        make_executor("slurm")
    with pytest.raises(ValueError, match="positive integer"):
        LocalExecutor(0)
    assert list(LocalExecutor(2).run(sweep_task, [])) == []


def test_exploration_rescales_the_weights_and_keeps_the_balance():
    for method in ("rl", "dag", "crl_static", "crl_dynamic"):
        assert method_schedule(method, 0.1) == get_method(method).schedule
        s = method_schedule(method, 0.2)
        base = get_method(method).schedule
        for p in (0.0, 0.5, 1.0):
            w_rl, w_dag = s.weights(p)
            b_rl, b_dag = base.weights(p)
            assert w_rl + w_dag == pytest.approx(0.8)  # the random branch is 0.2
            assert w_rl * b_dag == pytest.approx(w_dag * b_rl)  # same RL/DAG balance
    with pytest.raises(ValueError, match="exploration"):
        method_schedule("rl", 1.0)


def test_dynamic_endpoints_replace_only_crl_dynamic():
    s = method_schedule("crl_dynamic", dynamic_start=(0.1, 0.8), dynamic_end=(0.9, 0.0))
    assert s.weights(0.0) == pytest.approx((0.1, 0.8)) and s.weights(1.0) == pytest.approx((0.9, 0.0))
    assert method_schedule("crl_dynamic", dynamic_end=(0.9, 0.0)).weights(0.0) == pytest.approx((0.2, 0.7))
    assert method_schedule("rl", dynamic_start=(0.1, 0.8)) == get_method("rl").schedule


def test_variants_cover_every_factor_value(tiny_config):
    from crl_sb3.reproduce.config import load_config

    cfg = load_config(tiny_config)
    names = [v[0] for v in variants(cfg)]
    assert names == ["baseline", "lambda_stop=-100", "dynamic_end=0.9-0"]
    prior = oracle_prior()
    assert variant_payload(cfg, prior, "lambda_stop", -100.0, 1)["reward"] == {"lambda_stop": -100.0}
    assert variant_payload(cfg, prior, "gamma", 0.9, 1)["gamma"] == 0.9
    assert variant_payload(cfg, prior, "dynamic_end", [0.9, 0.0], 1)["dynamic_end"] == [0.9, 0.0]
    assert "reward" not in variant_payload(cfg, prior, None, None, 1)
    assert variant_name("dynamic_start", [0.1, 0.8]) == "dynamic_start=0.1-0.8"
