"""Transfer: the main runs' final policies valued exactly on other personas (no training).

The ablations stage reports them per persona; the generalization claim reads them too.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crl_sb3.engine.exact import ExactEvaluator, occupancy, policy_series
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import PERSONAS, make_patient
from crl_sb3.envs.personas import VARIANT_PERSONAS
from crl_sb3.envs.spaces import ACTION_NAMES, N_STATES
from crl_sb3.reproduce.config import AblationSection, ReproduceConfig
from crl_sb3.reproduce.runs import method_schedule
from crl_sb3.reproduce.stages.protocol import TransferValues
from crl_sb3.reproduce.workspace import Log

#: The keyword of ``ablations.transfer`` that stands for every ensemble fit.
ENSEMBLE = "ensemble"


def _ensemble_personas(log: Log) -> tuple[str, ...]:
    """``ENSEMBLE_PERSONAS`` of ``crl_sb3.envs.patient``, or none (with a log line) before it has them."""
    try:
        from crl_sb3.envs.patient import ENSEMBLE_PERSONAS  # added beside this stage: may be missing
    except ImportError:
        log("ablations: transfer: no ENSEMBLE_PERSONAS in crl_sb3.envs.patient yet; the ensemble is skipped")
        return ()
    return tuple(ENSEMBLE_PERSONAS)


def transfer_names(cfg: ReproduceConfig) -> list[str]:
    """``ablations.transfer``, or its default without an ``ablations`` section (the generalization claim is
    valued on those personas either way)."""
    return list(cfg.ablations.transfer if cfg.ablations is not None else AblationSection().transfer)


def transfer_personas(cfg: ReproduceConfig, log: Log) -> list[str]:
    """The training persona, then the personas of ``ablations.transfer``: persona names, ensemble fits by
    name, and ``ensemble`` for every fit (none, with a log line, before ``crl_sb3.envs.patient`` has them;
    a fit whose data does not load is skipped with a log line).

    :raises ValueError: for a name that is neither a persona, a fit nor ``ensemble`` (before any work).
    """
    names: list[str] = [cfg.persona]
    fits: tuple[str, ...] | None = None
    for name in transfer_names(cfg):
        if name in PERSONAS or name in VARIANT_PERSONAS:  # named personas, not ensemble fits
            names.append(name)
            continue
        fits = _ensemble_personas(log) if fits is None else fits
        if name != ENSEMBLE and name not in fits:
            raise ValueError(f"ablations.transfer: unknown persona {name!r}; known: {[*PERSONAS, ENSEMBLE, *fits]}")
        for fit in fits if name == ENSEMBLE else (name,):
            try:
                make_patient(fit)
            except (ValueError, OSError, KeyError) as exc:
                log(f"ablations: transfer: ensemble persona {fit!r} skipped ({exc})")
                continue
            names.append(fit)
    return list(dict.fromkeys(names))


def final_policies(greedy: np.ndarray, prior: np.ndarray, method: str, exploration: float) -> np.ndarray:
    """``(seeds, 2 modes, 18, 7)``: a method's final policies from the last greedy tables ``(seeds, 18)``:
    the greedy one (RL-only) and the routed one with the schedule's end weights (strategy-consistent)."""
    sc = method_schedule(method, exploration)
    greedy = np.asarray(greedy, dtype=np.int64)
    # one (greedy, routed) pair per seed: policy_series' rows, with the schedule's end weights on each
    return policy_series(greedy, prior, np.tile(sc.weights(1.0), (len(greedy), 1)))


def transfer_values(
    cfg: ReproduceConfig, prior: np.ndarray, tabular: dict[str, dict[str, np.ndarray]], personas: Sequence[str]
) -> TransferValues:
    """The main runs' final policies valued exactly on each persona (rule on, the paper's reward).

    :return: ``personas``, ``optimal`` (persona -> its optimal expected return), ``metrics`` (persona ->
        method -> ``(seeds, 2 modes, 7)``) and ``occupancy`` (persona -> method -> ``(seeds, 2 modes, 2)``).
    """
    policies = {m: final_policies(r["greedy"][:, -1], prior, m, cfg.tabular.exploration) for m, r in tabular.items()}
    out: TransferValues = {"personas": list(personas), "optimal": {}, "metrics": {}, "occupancy": {}}
    for p in personas:
        ev = ExactEvaluator(p)
        out["optimal"][p] = float(ev.model.optimal().value)
        out["metrics"][p], out["occupancy"][p] = {}, {}
        for m, pis in policies.items():
            values = ev.values(pis.reshape(-1, N_STATES, len(ACTION_NAMES)))
            out["metrics"][p][m] = values.metrics.reshape(len(pis), len(MODES), len(METRICS))
            out["occupancy"][p][m] = occupancy(values.visits).reshape(len(pis), len(MODES), 2)
    return out


__all__ = ["ENSEMBLE", "final_policies", "transfer_names", "transfer_personas", "transfer_values"]
