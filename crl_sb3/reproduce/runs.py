"""The units of work of a reproduction: a method's tabular runs, one DQN run, one sweep variant.

Each task function is module-level and takes a plain payload (numbers, lists, arrays), so it runs
alike in this process, on a local worker process or on a Ray worker, and returns arrays that
the pipeline saves atomically.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crl_sb3.common.methods import PAPER_HYPERPARAMETERS, get_method
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.exact import (
    EngineBatch,
    EngineSpec,
    ExactEvaluator,
    exact_curves,
    exact_final,
    occupancy,
    policy_series,
)
from crl_sb3.engine.tensorboard import write_curves
from crl_sb3.envs.reward import RewardConfig

if TYPE_CHECKING:
    from crl_sb3.reproduce.config import ReproduceConfig
    from crl_sb3.reproduce.dqn_protocol import DQNProtocolResult

#: The random branch of the paper's presets (1 - w_RL - w_DAG).
PAPER_EXPLORATION = PAPER_HYPERPARAMETERS["exploration"]


def method_schedule(
    method: str,
    exploration: float = PAPER_EXPLORATION,
    dynamic_start: tuple[float, float] | None = None,
    dynamic_end: tuple[float, float] | None = None,
) -> WeightSchedule:
    """The preset's (w_RL, w_DAG) schedule with a random branch of ``exploration``.

    The paper fixes exploration at 0.1; another value rescales both weights by
    ``(1 - exploration) / 0.9`` so that the RL/DAG balance of the method is kept.
    ``dynamic_start`` / ``dynamic_end`` replace CRL-Dynamic's endpoints (as given, not rescaled).
    """
    base = get_method(method).schedule
    if dynamic_start is not None or dynamic_end is not None:
        if method != "crl_dynamic":
            return _scaled(base, exploration)
        assert base.w_rl_end is not None and base.w_dag_end is not None
        start = dynamic_start or (base.w_rl_start, base.w_dag_start)
        end = dynamic_end or (base.w_rl_end, base.w_dag_end)
        return WeightSchedule(float(start[0]), float(start[1]), float(end[0]), float(end[1]))
    return _scaled(base, exploration)


def _scaled(schedule: WeightSchedule, exploration: float) -> WeightSchedule:
    if not 0 <= exploration < 1:
        raise ValueError(f"exploration must be in [0, 1), got {exploration!r}")
    if exploration == PAPER_EXPLORATION:
        return schedule
    f = (1 - exploration) / (1 - PAPER_EXPLORATION)
    assert schedule.w_rl_end is not None and schedule.w_dag_end is not None
    return WeightSchedule(
        schedule.w_rl_start * f, schedule.w_dag_start * f, schedule.w_rl_end * f, schedule.w_dag_end * f
    )


def run_seeds(base: int, n: int) -> list[int]:
    """The seeds of ``n`` runs: the same for every method (common random numbers)."""
    return [base * 1000 + k for k in range(n)]


def tabular_payload(
    cfg: ReproduceConfig,
    prior: np.ndarray,
    methods: list[str],
    seeds: list[int],
    epochs: int,
    threads: int | None,
    tensorboard: str | None,
) -> dict[str, Any]:
    """The [`tabular_task`][] payload of a config's tabular settings (the sweep changes some of them)."""
    tab = cfg.tabular
    return {
        "methods": list(methods),
        "seeds": list(seeds),
        "prior": np.asarray(prior).tolist(),
        "epochs": epochs,
        "episodes_per_epoch": tab.episodes_per_epoch,
        "eval_episodes": cfg.evaluation.episodes_per_epoch,
        "final_episodes": cfg.evaluation.final_episodes,
        "learning_rate": tab.learning_rate,
        "gamma": tab.gamma,
        "exploration": tab.exploration,
        "persona": cfg.persona,
        "threads": threads,
        "tensorboard": tensorboard,
        "exact": cfg.evaluation.exact,
        "exact_shares": cfg.evaluation.exact_share_seeds,
        "bootstrap": "forced",
    }


def tabular_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """Train every seed of one configuration on the compiled engine.

    ``payload``: ``methods`` (list), ``seeds`` (list), ``prior`` (18 ints), ``epochs``,
    ``episodes_per_epoch``, ``eval_episodes``, ``final_episodes``, ``learning_rate``, ``gamma``,
    ``exploration``, ``persona``, optional ``priors`` (one prior per seed, in place of ``prior``),
    optional ``reward`` (overrides), ``dynamic_start`` /
    ``dynamic_end``, ``threads`` (``None``: all cores), ``tensorboard`` (a folder or ``None``),
    optional ``rule`` (``False``: the GiveChoice rule off), ``bootstrap`` (``"forced"``, the
    default, or ``"max"``: the learner, ``RunSpec.bootstrap``), ``exact_shares`` (the number of leading
    seeds whose final policies get the exact return shares; default all), ``exact`` (default
    true: the exact evaluation, [`crl_sb3.engine.exact`][]) and ``eval_epochs`` (the Monte-Carlo
    evaluation of the first that many epochs only; default every epoch).
    Returns ``evaluation`` ``(methods, seeds, epochs, 2, 7)`` (Monte Carlo, the paper's),
    ``final`` ``(methods, seeds, 2, 7)``, ``q_tables`` ``(methods, seeds, 18, 7)``, ``greedy``
    ``(methods, seeds, epochs, 18)``, ``steps`` and ``seconds``; with the exact evaluation also
    ``exact`` (the layout of ``evaluation``, return shares NaN), ``occupancy`` ``(methods, seeds,
    epochs, 2, 2)``, ``final_exact`` ``(methods, seeds, 2, 7)``, ``final_occupancy`` and
    ``share_error`` ``(methods, seeds, 2)``.
    """
    methods, seeds = list(payload["methods"]), [int(s) for s in payload["seeds"]]
    reward = RewardConfig.from_any(payload.get("reward")) if payload.get("reward") else None
    specs: list[RunSpec] = []
    for m in methods:
        schedule = method_schedule(
            m,
            float(payload.get("exploration", PAPER_EXPLORATION)),
            _pair(payload.get("dynamic_start")),
            _pair(payload.get("dynamic_end")),
        )
        base = RunSpec(
            m,
            prior=np.asarray(payload["prior"]),
            learning_rate=float(payload["learning_rate"]),
            gamma=float(payload["gamma"]),
            epochs=int(payload["epochs"]),
            episodes_per_epoch=int(payload["episodes_per_epoch"]),
            eval_episodes=int(payload["eval_episodes"]),
            eval_epochs=None if payload.get("eval_epochs") is None else int(payload["eval_epochs"]),
            final_episodes=int(payload["final_episodes"]),
            persona=str(payload.get("persona", "default")),
            reward=reward,
            schedule=schedule,
        )
        if payload.get("rule") is False:  # the ablation without the GiveChoice rule
            base = replace(base, rule=None)
        if payload.get("bootstrap", "forced") != "forced":  # the learner (config key ``learners``)
            base = replace(base, bootstrap=payload["bootstrap"])
        if payload.get("priors") is not None:  # one prior per seed (the full replications)
            per_seed = [np.asarray(p) for p in payload["priors"]]
            specs.extend(replace(base, seed=s, prior=p) for s, p in zip(seeds, per_seed, strict=True))
        else:
            specs.extend(replace(base, seed=s) for s in seeds)
    result = run(specs, n_threads=payload.get("threads"))
    shape = (len(methods), len(seeds))
    if payload.get("tensorboard"):
        _tensorboard(result, Path(payload["tensorboard"]))
    out = {
        "evaluation": result.evaluation.reshape(shape + result.evaluation.shape[1:]),
        "final": result.final.reshape(shape + result.final.shape[1:]),
        "q_tables": result.q_tables.reshape(shape + result.q_tables.shape[1:]),
        "greedy": result.greedy.reshape(shape + result.greedy.shape[1:]),
        "steps": result.steps.reshape(shape),
        "seconds": np.array(result.seconds),
    }
    if payload.get("exact", True):
        out.update(exact_arrays(result, shape, payload.get("exact_shares")))
    return out


def exact_arrays(result: EngineBatch, shape: tuple[int, int], share_seeds: int | None = None) -> dict[str, np.ndarray]:
    """The exact evaluation of a batch of ``shape`` (methods, seeds), as [`tabular_task`][] returns it.

    :param share_seeds: the leading seeds of each method whose final policies get the exact return
        shares (about a second per policy; ``None``: all).
    """
    curves = exact_curves(result)
    seeds = shape[1]
    k = seeds if share_seeds is None else min(int(share_seeds), seeds)
    want = np.tile(np.arange(seeds) < k, shape[0])
    final = exact_final(result, shares=want)
    return {
        "exact": curves.metrics.reshape(shape + curves.metrics.shape[1:]),
        "occupancy": curves.occupancy.reshape(shape + curves.occupancy.shape[1:]),
        "final_exact": final.metrics.reshape(shape + final.metrics.shape[1:]),
        "final_occupancy": final.occupancy.reshape(shape + final.occupancy.shape[1:]),
        "share_error": final.share_error.reshape(shape + final.share_error.shape[1:]),
    }


def _tensorboard(result: EngineBatch, root: Path) -> None:
    """Each run of a tabular or a batched DQN result as ``<method>_seed<seed>`` under ``root``."""
    specs: list[EngineSpec] = list(result.specs)
    for i, spec in enumerate(specs):
        name = f"{spec.method}_seed{spec.seed}"
        shutil.rmtree(root / name, ignore_errors=True)  # a resumed unit rewrites its curves, not appends
        write_curves(result, i, root, name)


def _pair(value: Any) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))


def dqn_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One CRLDQN run of the epoch protocol (``crl_sb3.reproduce.dqn_protocol``).

    ``payload``: ``method``, ``seed``, ``prior``, ``epochs``, ``episodes_per_epoch``,
    ``eval_episodes``, ``final_episodes``, ``persona``, ``hyperparameters``, ``tensorboard``.
    """
    from crl_sb3.reproduce.dqn_protocol import run_dqn_protocol  # the sb3 extra (torch): not for tabular tasks

    tb = payload.get("tensorboard")
    name = f"{payload['method']}_seed{payload['seed']}"
    if tb:
        shutil.rmtree(Path(tb) / f"{name}_1", ignore_errors=True)
    result = run_dqn_protocol(
        payload["method"],
        int(payload["seed"]),
        np.asarray(payload["prior"]),
        epochs=int(payload["epochs"]),
        episodes_per_epoch=int(payload["episodes_per_epoch"]),
        eval_episodes=int(payload["eval_episodes"]),
        final_episodes=int(payload["final_episodes"]),
        persona=str(payload.get("persona", "default")),
        dqn_kwargs=dict(payload.get("hyperparameters") or {}),
        tensorboard_log=tb,
        tb_log_name=name,
    )
    out = {
        "evaluation": np.asarray(result.evaluation),
        "final": np.asarray(result.final),
        "steps": np.array(result.steps),
        "seconds": np.array(result.seconds),
        "greedy": np.asarray(result.greedy),
    }
    if payload.get("exact", True):
        out.update(dqn_exact_arrays(result, payload))
    return out


def dqn_batch_task(payload: dict[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """A shard of the DQN track on the batched engine ([`crl_sb3.engine.dqn`][]): its runs in lockstep.

    ``payload``: ``runs`` (a list of ``[method, seed]``), ``prior``, ``epochs``,
    ``episodes_per_epoch``, ``eval_episodes``, ``final_episodes``, ``persona``,
    ``hyperparameters``, ``threads`` (``None``: all cores), ``tensorboard`` (a folder or
    ``None``) and ``bootstrap`` (the TD target, ``run_dqn``'s; default ``"all"``, SB3's).
    Returns ``{"<method>_seed<seed>": arrays}`` with the keys of [`dqn_task`][].
    """
    from crl_sb3.engine.dqn import DQNRunSpec, run_dqn  # the sb3 extra (torch)

    prior = np.asarray(payload["prior"], dtype=np.int64)
    specs = [
        DQNRunSpec(
            str(m),
            seed=int(s),
            prior=prior,
            epochs=int(payload["epochs"]),
            episodes_per_epoch=int(payload["episodes_per_epoch"]),
            eval_episodes=int(payload["eval_episodes"]),
            final_episodes=int(payload["final_episodes"]),
            persona=str(payload.get("persona", "default")),
        )
        for m, s in payload["runs"]
    ]
    threads = payload.get("threads") or cpu_count()
    bootstrap = str(payload.get("bootstrap", "all"))
    result = run_dqn(specs, dict(payload.get("hyperparameters") or {}), n_threads=int(threads), bootstrap=bootstrap)
    names = [f"{spec.method}_seed{spec.seed}" for spec in specs]
    if payload.get("tensorboard"):
        _tensorboard(result, Path(payload["tensorboard"]))
    curves = exact_curves(result) if payload.get("exact", True) else None
    final = exact_final(result, shares=True) if curves is not None else None
    out: dict[str, dict[str, np.ndarray]] = {}
    for i, name in enumerate(names):
        arrays = {
            "evaluation": result.evaluation[i],
            "final": result.final[i],
            "steps": np.array(result.steps[i]),
            "seconds": np.array(result.seconds / len(specs)),  # the shard's time, shared out
            "greedy": result.greedy[i],
            "losses": result.losses[i],
        }
        if curves is not None and final is not None:
            arrays.update(
                exact=curves.metrics[i],
                occupancy=curves.occupancy[i],
                final_exact=final.metrics[i],
                final_occupancy=final.occupancy[i],
                share_error=final.share_error[i],
            )
        out[name] = arrays
    return out


def dqn_exact_arrays(result: DQNProtocolResult, payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """The exact evaluation of one DQN run: each epoch's greedy table (the network's argmax over the
    18 states), both modes, and the final policy with its return shares."""
    from crl_sb3.common.methods import get_method

    evaluator = ExactEvaluator(str(payload.get("persona", "default")))
    prior = np.asarray(payload["prior"], dtype=np.int64)
    # recorded by the protocol's epoch callback whenever the exact evaluation is on
    assert result.greedy is not None and result.weights is not None and result.final_greedy is not None
    epochs = len(result.greedy)
    policies = policy_series(result.greedy, prior, result.weights).reshape(-1, *result.greedy.shape[1:], 7)
    values = evaluator.values(policies)
    final_w = np.array([get_method(result.method).schedule.weights(1.0)])
    final = evaluator.values(policy_series(result.final_greedy[None], prior, final_w)[0], shares=True)
    return {
        "exact": values.metrics.reshape(epochs, 2, -1),
        "occupancy": occupancy(values.visits).reshape(epochs, 2, -1),
        "final_exact": final.metrics,
        "final_occupancy": occupancy(final.visits),
        "share_error": final.share_error,
    }


def threads_per_task(workers: int) -> int | None:
    """Engine threads inside a task: all cores alone, one each when tasks run side by side."""
    return None if workers <= 1 else 1


def cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
