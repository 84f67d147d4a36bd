"""The ablations the paper never ran: a stage of ``crl-sb3 reproduce`` (``docs/ablations.md``).

Four questions, each with its variants of the tabular protocol, a table, a figure and a report section:

1. **The prior misspecified.** The CRL methods (``dag``, ``crl_static``, ``crl_dynamic``) trained with a prior
   other than the learned one; ``rl`` never reads the prior, so it is trained once, as the reference
   (``rl_reference``):

   * ``reported``: the learned CATE read on the actions the paper's CATE table reports only -- the argmax
     over EasyPrompt (the baseline, effect 0), Repeat, Explain and Comfort (A_3 - A_5) per state, no
     suggestion where one of those cells is masked ([`reported_prior`][]);
   * ``random``: a uniformly random robot action per state, seeded from the config's seed ([`random_prior`][]);
   * ``adversarial``: the worst immediate action per state, the exact argmin over the robot actions of the
     expected immediate reward ([`adversarial_prior`][]);
   * ``world_model``: the multi-step prior, the planned policy of the causal world model fitted on the
     causal stage's data and graph ([`world_model_prior`][]); its unit also keeps the Monte-Carlo evaluation;
   * ``permuted_dag``: in this package the graph enters the prior only through DoWhy's adjustment set, and a
     DAG with permuted labels almost never changes it (it removes the action's path to the reward, or leaves
     an empty or pre-treatment set; [`permuted_dag_census`][] counts the cases on the run's own graph). So the
     variant trained is the closest honest equivalent: the learned prior read from a permuted state, state
     ``s`` gets the suggestion of state ``perm[s]`` for a seeded uniform permutation ([`permuted_prior`][]).

2. **The safety rule off** (``rule_off``): all methods, the GiveChoice rule off in training and in the exact
   evaluation.
3. **Transfer**: the main runs' final policies (the last epoch's greedy table, and in the strategy mode routed
   with the schedule's end weights) valued exactly on other personas, each beside its own optimum.
4. **Occupancy** of Neg and confused states, from the main runs and from every variant (early window and final).

Every variant is one unit (``ablations/<name>.npz``, fingerprint ``unit_fingerprints()["ablations"]:<name>``)
and one task on the executor, resumable like the sweep. The variants are valued with the exact evaluation
([`crl_sb3.engine.exact`][]) without the slow return shares; the transfer needs no training.
"""

from __future__ import annotations

import logging
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from crl_sb3._io import atomic_write
from crl_sb3.causal.effects import CateResult
from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.causal.paper_cate import PAPER_ACTIONS, paper_effects
from crl_sb3.engine.exact import ExactEvaluator, occupancy, policy_series
from crl_sb3.envs.calibration import effect_vs_easy
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import PERSONAS, make_patient
from crl_sb3.envs.reference import session_model
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES, STATE_LABELS
from crl_sb3.envs.truth import NODES
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.runs import method_schedule, run_seeds, tabular_payload, tabular_task, threads_per_task

Log = Callable[[str], None]

#: The methods that read the prior: the ones the prior variants train.
PRIOR_METHODS: tuple[str, ...] = ("dag", "crl_static", "crl_dynamic")
#: The actions the ``reported`` prior chooses among: EasyPrompt (the CATE's baseline, effect 0) and the
#: paper's table's A_3 - A_5.
REPORTED_ACTIONS: tuple[int, ...] = (0, *PAPER_ACTIONS)
#: The unit of ``rl``, trained once as the reference of the prior variants.
RL_REFERENCE = "rl_reference"
RULE_OFF = "rule_off"
#: The multi-step prior variant: the causal world model's plan (``docs/world-model.md``); its unit also
#: keeps the Monte-Carlo evaluation (the early share of returns < 50 is a Monte-Carlo statistic).
WORLD_MODEL = "world_model"
#: The variant name of the main runs in the tables (learned prior, rule on).
MAIN = "main"
#: The keyword of ``ablations.transfer`` that stands for every ensemble fit.
ENSEMBLE = "ensemble"
#: Seeded permutations of the DAG's labels [`permuted_dag_census`][] tries.
CENSUS_PERMUTATIONS = 100
#: What a permuted DAG does to the prior code (see [`permuted_dag_census`][]).
CENSUS_OUTCOMES: tuple[str, ...] = ("no_path", "empty_set", "pre_treatment", "post_treatment", "failed")
# tags of the seed sequences: each random ingredient has its own stream of cfg.seed
_RANDOM_TAG, _PERMUTATION_TAG, _CENSUS_TAG = 1, 2, 3
#: The arrays a variant's unit keeps of [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]'s result.
UNIT_ARRAYS: tuple[str, ...] = ("exact", "occupancy", "final_exact", "final_occupancy", "final", "seconds")
#: Figure formats written by [`ablation_figures`][].
#: The layout of an ablation unit's arrays; bumped when it changes (``permutation`` and the census
#: were added to ``permuted_dag`` in layout 2).
UNIT_LAYOUT = "layout3"  # layout 3: the world_model variant keeps ``evaluation``
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg")  # as crl_sb3.reproduce.figures
_STATE_VARIABLES = ("RP_t", "E_t", "C_t")
_RETURN = METRICS.index("mean_return")
_OVERRIDE = METRICS.index("override_rate")
_STOP = METRICS.index("early_stop_rate")


# ---------------------------------------------------------------------------------------------- the priors
def reported_prior(effects: np.ndarray) -> np.ndarray:
    """The prior on the paper's reported actions: per state, the argmax of ``effects`` over
    [`REPORTED_ACTIONS`][] (EasyPrompt 0, Repeat, Explain, Comfort); -1 where one of those cells is NaN
    (masked: too few rows). Ties go to the lowest-numbered action, as in
    [`CausalPrior.from_cate`][crl_sb3.priors.causal_prior.CausalPrior.from_cate].

    :param effects: ``(18, 6)`` effects vs EasyPrompt (column 0 = 0), NaN where masked
        ([`CateResult.effects`][crl_sb3.causal.effects.CateResult.effects]).
    """
    effects = np.asarray(effects, dtype=float)
    if effects.shape != (N_STATES, N_ROBOT_ACTIONS):
        raise ValueError(f"effects must have shape (18, 6), got {effects.shape}")
    cols = np.array(REPORTED_ACTIONS)
    sub = effects[:, cols]
    supported = ~np.isnan(sub).any(axis=1)
    best = cols[np.argmax(np.where(np.isnan(sub), -np.inf, sub), axis=1)]  # first max: the lowest action
    return np.where(supported, best, -1).astype(np.int64)


def random_prior(seed: int) -> np.ndarray:
    """A uniformly random robot action (0-5) per state, from the seed's own stream."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _RANDOM_TAG]))
    return rng.integers(0, N_ROBOT_ACTIONS, N_STATES).astype(np.int64)


def adversarial_prior(persona: str = "default", reward: Any = None) -> np.ndarray:
    """The worst immediate action per state: the argmin over the robot actions of the exact expected
    immediate reward ([`SessionModel.robot_reward`][crl_sb3.envs.session.SessionModel]) of ``persona``."""
    return session_model(persona, reward).robot_reward.argmin(axis=1).astype(np.int64)


def state_permutation(seed: int) -> np.ndarray:
    """The seeded uniform permutation of the 18 states [`permuted_prior`][] reads through."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _PERMUTATION_TAG]))
    return rng.permutation(N_STATES).astype(np.int64)


def permuted_prior(prior: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(prior[perm], perm)``: state ``s`` gets the suggestion of state ``perm[s]``, the prior read from a
    permuted state ([`state_permutation`][]).

    :param prior: 18 action indices (-1: none).
    :param seed: the config's seed.
    """
    perm = state_permutation(seed)
    return np.asarray(prior, dtype=np.int64)[perm], perm


def permuted_graph(graph: CausalGraph, perm: Sequence[int] | np.ndarray) -> CausalGraph:
    """``graph`` with its variable labels permuted: variable ``NODES[i]`` renamed ``NODES[perm[i]]``.

    The result is a graph of this package, so its tiers apply: an edge that now points back in time is
    dropped and an undirected edge across tiers is oriented forwards (as for any discovered graph).
    """
    rename = {NODES[i]: NODES[int(j)] for i, j in enumerate(perm)}
    edges = [Edge(rename[e.source], rename[e.target], e.kind, e.weight) for e in graph.edges]
    return CausalGraph(edges, f"{graph.method}-permuted", info={"permutation": [int(j) for j in perm]})


def permuted_dag_census(graph: CausalGraph, n: int = CENSUS_PERMUTATIONS, seed: int = 0) -> dict[str, int]:
    """What ``n`` seeded permutations of ``graph``'s labels do to the learned prior, as counts per outcome.

    The prior reads the graph only where DoWhy identifies the effect of ``A_t`` on ``Reward``
    ([`estimate_cate`][crl_sb3.causal.effects.estimate_cate]): its backdoor adjustment set becomes the
    controls of the DML fit. Per permuted graph ([`permuted_graph`][]), on the graph DoWhy sees:

    * ``no_path``: no directed path ``A_t -> Reward``; DoWhy then identifies a zero effect and the prior code
      has no estimate (``estimate_cate`` fails);
    * ``empty_set``: a path and no adjustment: the same regression, the same prior;
    * ``pre_treatment``: adjustment for state variables at t only, functions of the one-hot state the
      effects are conditioned on: the same prior (to rounding);
    * ``post_treatment``: the set holds a t+1 variable, in the data a mediator of the action's effect: the
      one case where the prior can change;
    * ``failed``: DoWhy could not identify the effect on that graph.
    """
    import networkx as nx

    from crl_sb3.causal import effects as fx  # the identification the prior code runs (DoWhy)

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _CENSUS_TAG]))
    modifiers = [f"S_{label}" for label in STATE_LABELS]
    frame = pd.DataFrame(
        np.zeros((4, len(fx._DOWHY_COLUMNS) + len(modifiers))), columns=[*fx._DOWHY_COLUMNS, *modifiers]
    )
    counts = dict.fromkeys(CENSUS_OUTCOMES, 0)
    for _ in range(int(n)):
        g = permuted_graph(graph, rng.permutation(len(NODES)))
        nxg = fx._identification_graph(g, modifiers)
        if not nx.has_path(nxg, "A_t", "Reward"):
            counts["no_path"] += 1
            continue
        if not list(nxg.predecessors("A_t")):  # no backdoor path at all: nothing to adjust for
            counts["empty_set"] += 1
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                logging.disable(logging.WARNING)
                try:
                    _, estimand = fx._identify(frame, nxg, modifiers)
                finally:
                    logging.disable(logging.NOTSET)
            adjust = set(estimand.get_backdoor_variables() or [])
        except Exception:  # DoWhy's errors have no common type: a graph it cannot use
            counts["failed"] += 1
            continue
        if not adjust:
            counts["empty_set"] += 1
        elif adjust <= set(_STATE_VARIABLES) | set(modifiers):
            counts["pre_treatment"] += 1
        else:
            counts["post_treatment"] += 1
    return counts


def learned_effects(ws: Any) -> np.ndarray:
    """``(18, 6)`` effects vs EasyPrompt the main prior was read from: the causal stage's ``cate.csv`` (NaN
    where masked), or with ``prior: oracle`` the exact effects of the persona."""
    cfg = ws.config
    if cfg.prior == "oracle":
        return effect_vs_easy(make_patient(cfg.persona))
    return CateResult(pd.read_csv(ws.path("causal", "cate.csv"))).effects()


def world_model_prior(ws: Any) -> np.ndarray:
    """The multi-step prior: the planned policy of the causal world model fitted on the causal stage's
    data along the graph DoWhy identifies on (``causal.identify_with``), per state
    ([`planned_prior`][crl_sb3.causal.world_model.CausalWorldModel.planned_prior])."""
    from crl_sb3.causal.dataset import load_dataset
    from crl_sb3.causal.world_model import CausalWorldModel

    cfg = ws.config
    graph = CausalGraph.load_json(ws.path("causal", f"graph_{cfg.causal.identify_with}.json"))
    data = load_dataset(ws.path("causal", "dataset.parquet"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # thin cells back off; the experiment reports them
        model = CausalWorldModel(graph).fit(data)
    return model.planned_prior()


def paper_table_prior() -> np.ndarray:
    """The argmax of the paper's own CATE table (EasyPrompt 0, A_3 - A_5) per state: for comparison only."""
    effects = np.full((N_STATES, N_ROBOT_ACTIONS), np.nan)
    effects[:, 0] = 0.0
    effects[:, list(PAPER_ACTIONS)] = paper_effects()
    return reported_prior(effects)


def prior_variants(ws: Any, prior: np.ndarray, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The prior of each named variant (``reported``, ``random``, ``adversarial``, ``permuted_dag``)."""
    cfg = ws.config
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name == "reported":
            out[name] = reported_prior(learned_effects(ws))
        elif name == "random":
            out[name] = random_prior(cfg.seed)
        elif name == "adversarial":
            out[name] = adversarial_prior(cfg.persona)
        elif name == "permuted_dag":
            out[name] = permuted_prior(prior, cfg.seed)[0]
        elif name == WORLD_MODEL:
            out[name] = world_model_prior(ws)
        else:
            raise ValueError(f"unknown prior variant {name!r}")
    return out


# ------------------------------------------------------------------------------------------- the variants
def variants(cfg: Any) -> list[tuple[str, list[str], dict[str, Any]]]:
    """``(name, methods, payload changes)`` of every variant the config asks for."""
    ab = cfg.ablations
    if ab is None or not ab.enabled:
        return []
    readers = [m for m in cfg.methods if m in PRIOR_METHODS]
    out: list[tuple[str, list[str], dict[str, Any]]] = []
    if ab.priors and readers:
        out += [(name, readers, {}) for name in ab.priors]
        out.append((RL_REFERENCE, ["rl"], {}))
    if ab.rule_off:
        out.append((RULE_OFF, list(cfg.methods), {"rule": False}))
    return out


def ablation_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One variant's runs (see [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]), keeping
    [`UNIT_ARRAYS`][] and the last epoch's greedy table (``final_greedy``)."""
    keep_evaluation = bool(payload.pop("keep_evaluation", False))
    result = tabular_task(payload)
    out = {k: result[k] for k in UNIT_ARRAYS}
    out["final_greedy"] = result["greedy"][:, :, -1]
    if keep_evaluation:
        out["evaluation"] = result["evaluation"]
    return out


def _ensemble_personas(log: Log) -> tuple[str, ...]:
    """``ENSEMBLE_PERSONAS`` of ``crl_sb3.envs.patient``, or none (with a log line) before it has them."""
    try:
        from crl_sb3.envs.patient import ENSEMBLE_PERSONAS  # added beside this stage: may be missing
    except ImportError:
        log("ablations: transfer: no ENSEMBLE_PERSONAS in crl_sb3.envs.patient yet; the ensemble is skipped")
        return ()
    return tuple(ENSEMBLE_PERSONAS)


def transfer_names(cfg: Any) -> list[str]:
    """``ablations.transfer``, or its default without an ``ablations`` section (the generalization claim is
    valued on those personas either way)."""
    from crl_sb3.reproduce.config import AblationSection

    return list(cfg.ablations.transfer if cfg.ablations is not None else AblationSection().transfer)


def transfer_personas(cfg: Any, log: Log) -> list[str]:
    """The training persona, then the personas of ``ablations.transfer``: persona names, ensemble fits by
    name, and ``ensemble`` for every fit (none, with a log line, before ``crl_sb3.envs.patient`` has them;
    a fit whose data does not load is skipped with a log line).

    :raises ValueError: for a name that is neither a persona, a fit nor ``ensemble`` (before any work).
    """
    names: list[str] = [cfg.persona]
    fits: tuple[str, ...] | None = None
    for name in transfer_names(cfg):
        if name in PERSONAS:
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
    cfg: Any, prior: np.ndarray, tabular: dict[str, dict[str, np.ndarray]], personas: Sequence[str]
) -> dict[str, Any]:
    """The main runs' final policies valued exactly on each persona (rule on, the paper's reward).

    :return: ``personas``, ``optimal`` (persona -> its optimal expected return), ``metrics`` (persona ->
        method -> ``(seeds, 2 modes, 7)``) and ``occupancy`` (persona -> method -> ``(seeds, 2 modes, 2)``).
    """
    policies = {m: final_policies(r["greedy"][:, -1], prior, m, cfg.tabular.exploration) for m, r in tabular.items()}
    out: dict[str, Any] = {"personas": list(personas), "optimal": {}, "metrics": {}, "occupancy": {}}
    for p in personas:
        ev = ExactEvaluator(p)
        out["optimal"][p] = float(ev.model.optimal().value)
        out["metrics"][p], out["occupancy"][p] = {}, {}
        for m, pis in policies.items():
            values = ev.values(pis.reshape(-1, N_STATES, len(ACTION_NAMES)))
            out["metrics"][p][m] = values.metrics.reshape(len(pis), len(MODES), len(METRICS))
            out["occupancy"][p][m] = occupancy(values.visits).reshape(len(pis), len(MODES), 2)
    return out


def run_ablations(
    ws: Any,
    prior: np.ndarray,
    tabular: dict[str, dict[str, np.ndarray]],
    pool: Any,
    workers: int,
    progress: bool,
    log: Log,
    *,
    census_permutations: int = CENSUS_PERMUTATIONS,
) -> dict[str, Any]:
    """Run (or resume) every variant, value the main runs' final policies on the transfer personas.

    :param ws: the [`Workspace`][crl_sb3.reproduce.pipeline.Workspace] (its config's ``ablations``).
    :param prior: the main runs' prior (18 actions, -1 = none).
    :param tabular: the main runs, method -> the arrays of [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]
        for that method (``greedy``, ``exact``, ``occupancy``, ``final_occupancy``, ...).
    :param pool: the executor (``pool.run(fn, tasks)`` yields ``(key, result)``).
    :param workers: its workers (one engine thread per task when several).
    :param progress: a progress bar on stderr.
    :param log: stage messages.
    :param census_permutations: the DAG permutations of the ``permuted_dag`` unit's census
        ([`permuted_dag_census`][]).
    :return: ``{}`` without an enabled ``ablations`` section, else ``variants`` (name -> its unit's arrays,
        with ``methods`` and ``prior``), ``main`` (the main runs' exact arrays), ``priors`` (name -> 18
        actions: ``learned``, every variant's, and ``paper_table`` for comparison), ``permutation``,
        ``census``, ``transfer`` ([`transfer_values`][]), ``optimal`` (``rule_on`` / ``rule_off``) and
        ``settings``.
    """
    cfg = ws.config
    ab = cfg.ablations
    if ab is None or not ab.enabled:
        return {}
    personas = transfer_personas(cfg, log)  # a typo fails here, before any training
    prior = np.asarray(prior, dtype=np.int64)
    # the units' layout is part of their fingerprint: a unit an older release wrote is recomputed
    fp = f"{cfg.unit_fingerprints()['ablations']}:{UNIT_LAYOUT}"
    threads = threads_per_task(workers)
    seeds = run_seeds(cfg.seed, ab.seeds)
    todo = variants(cfg)
    priors = {"learned": prior, **prior_variants(ws, prior, list(ab.priors)), "paper_table": paper_table_prior()}
    found: dict[str, dict[str, Any]] = {}
    tasks = []
    meta: dict[str, dict[str, np.ndarray]] = {}
    for name, methods, changes in todo:
        unit_prior = priors.get(name, prior)
        meta[name] = {"methods": np.array(methods), "prior": unit_prior}
        saved = ws.load_unit(ws.path("ablations", f"{name}.npz"), f"{fp}:{name}")
        if saved is not None:
            found[name] = saved
            continue
        payload = tabular_payload(cfg, unit_prior, methods, seeds, cfg.tabular.epochs, threads, None)
        # valued exactly every epoch: the Monte-Carlo evaluation per epoch would only cost time (two thirds of
        # the engine's episodes; it draws from its own streams, so training is the same without it)
        payload.update(exact=True, exact_shares=0, eval_episodes=0, **changes)
        if name == WORLD_MODEL:  # the failure claim revisited reads the Monte-Carlo share of returns < 50
            payload.update(eval_episodes=cfg.evaluation.episodes_per_epoch, keep_evaluation=True)
        tasks.append((name, payload))
    if "permuted_dag" in meta and "permuted_dag" not in found:  # saved with its unit
        meta["permuted_dag"]["permutation"] = permuted_prior(prior, cfg.seed)[1]
        meta["permuted_dag"].update(_census_arrays(ws, log, census_permutations))
    runs = sum(len(methods) for _, methods, _ in todo) * ab.seeds
    log(
        f"ablations: {len(todo)} variants ({runs} runs x {cfg.tabular.epochs} epochs) on {workers} worker(s) "
        f"({len(found)} done earlier); transfer to {len(personas)} personas"
    )
    bar = tqdm(total=len(tasks), disable=not progress, file=sys.stderr, desc="ablations", unit="variant")
    for name, result in pool.run(ablation_task, tasks):
        arrays = {**result, **meta[name]}
        ws.save_unit(ws.path("ablations", f"{name}.npz"), f"{fp}:{name}", arrays)
        found[name] = arrays
        bar.update(1)
    bar.close()
    census = perm = None
    if "permuted_dag" in found:
        unit = found["permuted_dag"]
        if "census" in unit:
            census = {k: int(v) for k, v in zip(CENSUS_OUTCOMES, unit["census"])}
        perm = unit["permutation"]
    main_keys = ("exact", "occupancy", "final_exact", "final_occupancy")
    main = {m: {k: r[k] for k in main_keys if k in r} for m, r in tabular.items()}
    if any("exact" not in r for r in main.values()):
        log("ablations: the main runs have no exact evaluation (evaluation.exact: false): no main reference rows")
        main = {}
    t = transfer_values(cfg, prior, tabular, personas)
    optimal = {
        "rule_on": float(session_model(cfg.persona).optimal().value),
        "rule_off": float(session_model(cfg.persona, rule=False).optimal().value),
    }
    return {
        "variants": {name: found[name] for name, _, _ in todo},
        "main": main,
        "priors": priors,
        "permutation": perm,
        "census": census,
        "transfer": t,
        "optimal": optimal,
        "settings": {
            "seeds": ab.seeds,
            "main_seeds": cfg.tabular.seeds,
            "epochs": cfg.tabular.epochs,
            "persona": cfg.persona,
            "prior": cfg.prior,
            "early_epochs": cfg.statistics.early_epochs,
            "final_epochs": cfg.statistics.final_epochs,
            "jumpstart_epochs": cfg.statistics.jumpstart_epochs,
            "methods": list(cfg.methods),
        },
    }


def _census_arrays(ws: Any, log: Log, n: int) -> dict[str, np.ndarray]:
    """The census of the run's identification graph, as unit arrays (none without the graph file)."""
    cfg = ws.config
    path = ws.path("causal", f"graph_{cfg.causal.identify_with}.json")
    if not Path(path).exists():
        log(f"ablations: no {path.name} in causal/: the permuted-DAG census is skipped")
        return {}
    counts = permuted_dag_census(CausalGraph.load_json(path), n, cfg.seed)
    return {"census": np.array([counts[k] for k in CENSUS_OUTCOMES], dtype=np.int64)}


# ------------------------------------------------------------------------------------------------ the tables
def _window_means(curves: np.ndarray, first: int | None = None, last: int | None = None) -> np.ndarray:
    """Per seed, the mean of ``curves`` ``(seeds, epochs)`` over the first or last epochs."""
    if first is not None:
        return curves[:, :first].mean(axis=1)
    assert last is not None
    return curves[:, -last:].mean(axis=1)


def _interval(values: np.ndarray, s: Any, seed: int) -> tuple[float, float, float]:
    return stats.scalar_intervals({"x": values}, reps=s.bootstrap_reps, confidence=s.confidence, seed=seed)["x"]


def _poi(x: np.ndarray, y: np.ndarray, s: Any, seed: int) -> tuple[float, float, float]:
    """P(x > y) over seeds: paired when the seeds are the same (common random numbers)."""
    return stats.probability_of_improvement(
        x, y, reps=s.bootstrap_reps, confidence=s.confidence, seed=seed, paired=len(x) == len(y)
    )


def _groups(ablations: dict[str, Any]) -> list[tuple[str, str, dict[str, dict[str, np.ndarray]]]]:
    """``(ablation, variant, method -> arrays)``: the main runs, then every variant (rl from its reference)."""
    out: list[tuple[str, str, dict[str, dict[str, np.ndarray]]]] = []
    if ablations.get("main"):
        out.append(("reference", MAIN, ablations["main"]))
    found = ablations["variants"]
    reference = _per_method(found[RL_REFERENCE]) if RL_REFERENCE in found else {}
    for name, unit in found.items():
        if name == RL_REFERENCE:
            continue
        per = _per_method(unit)
        if name == RULE_OFF:
            out.append(("rule", name, per))
        else:
            out.append(("prior", name, {**reference, **per}))
    return out


def _per_method(unit: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    keys = ("exact", "occupancy", "final_exact", "final_occupancy")
    return {str(m): {k: unit[k][i] for k in keys} for i, m in enumerate(unit["methods"])}


def ablation_tables(cfg: Any, ablations: dict[str, Any], optimal_value: float) -> dict[str, pd.DataFrame]:
    """The tables of the report: ``settings``, ``priors`` (the suggestion of every prior per state),
    ``census``, ``returns`` (per variant x method x mode: IQM and 95% interval of the exact mean return over
    the first ``jumpstart_epochs`` and ``early_epochs`` and the last ``final_epochs``, P(method > rl) on the
    early window, the final-window override rate, the optimum), ``check`` (the plain means of the first
    ``jumpstart_epochs``: the issue's figures), ``transfer`` and ``occupancy``.

    :param cfg: the config.
    :param ablations: what [`run_ablations`][] returned.
    :param optimal_value: the optimal expected return of the training persona (rule on).
    """
    if not ablations:
        return {}
    s = cfg.statistics
    info = ablations["settings"]
    epochs = int(info["epochs"])
    jump, early, final = (min(int(info[k]), epochs) for k in ("jumpstart_epochs", "early_epochs", "final_epochs"))
    off = ablations["optimal"]["rule_off"]
    rows, check, occ = [], [], []
    for ablation, variant, per in _groups(ablations):
        methods = [m for m in cfg.methods if m in per]
        for mode in MODES:
            k = MODES.index(mode)
            curves = {m: per[m]["exact"][:, :, k, _RETURN] for m in methods}
            windows = {
                "jumpstart": {m: _window_means(c, first=jump) for m, c in curves.items()},
                "early": {m: _window_means(c, first=early) for m, c in curves.items()},
                "final": {m: _window_means(c, last=final) for m, c in curves.items()},
            }
            for m in methods:
                row: dict[str, Any] = {
                    "ablation": ablation,
                    "variant": variant,
                    "method": m,
                    "mode": mode,
                    "seeds": len(curves[m]),
                }
                for w, per_seed in windows.items():
                    row[w], row[f"{w}_lo"], row[f"{w}_hi"] = _interval(per_seed[m], s, cfg.seed)
                row["p_early"], row["p_lo"], row["p_hi"] = (
                    _poi(windows["early"][m], windows["early"]["rl"], s, cfg.seed)
                    if m != "rl" and "rl" in per
                    else (np.nan, np.nan, np.nan)
                )
                row["override_final"] = float(per[m]["exact"][:, -final:, k, _OVERRIDE].mean())
                row["stop_final"] = float(per[m]["exact"][:, -final:, k, _STOP].mean())
                row["optimum"] = off if variant == RULE_OFF else optimal_value
                rows.append(row)
                check.append(
                    {
                        "variant": variant,
                        "method": m,
                        "mode": mode,
                        "epochs": jump,
                        "mean": float(curves[m][:, :jump].mean()),
                        "iqm": row["jumpstart"],
                    }
                )
                for window in ("early", "final"):
                    if window == "early":
                        values = per[m]["occupancy"][:, :early, k].mean(axis=1)  # (seeds, 2)
                    else:
                        values = per[m]["final_occupancy"][:, k]
                    o: dict[str, Any] = {
                        "variant": variant,
                        "method": m,
                        "mode": mode,
                        "window": window,
                        "seeds": len(values),
                    }
                    for j, what in enumerate(("neg", "confused")):
                        o[what], o[f"{what}_lo"], o[f"{what}_hi"] = _interval(values[:, j], s, cfg.seed)
                    occ.append(o)
    return {
        "settings": pd.DataFrame(
            [{"key": k, "value": str(v)} for k, v in info.items()]
            + [
                {"key": "optimal_rule_on", "value": f"{optimal_value:.2f}"},
                {"key": "optimal_rule_off", "value": f"{off:.2f}"},
            ]
        ),
        "priors": _priors_table(ablations),
        "census": pd.DataFrame(
            [
                {"outcome": k, "count": v, "share": v / max(1, sum(ablations["census"].values()))}
                for k, v in (ablations.get("census") or {}).items()
            ],
            columns=["outcome", "count", "share"],
        ),
        "returns": pd.DataFrame(rows),
        "check": pd.DataFrame(check),
        "transfer": _transfer_table(cfg, ablations["transfer"]),
        "occupancy": pd.DataFrame(occ),
    }


def _action_name(a: int) -> str:
    return "-" if a < 0 else ACTION_NAMES[a]


def _priors_table(ablations: dict[str, Any]) -> pd.DataFrame:
    rows = []
    perm = ablations.get("permutation")
    for i, label in enumerate(STATE_LABELS):
        row = {"state": label}
        for name, p in ablations["priors"].items():
            row[name] = _action_name(int(p[i]))
        if perm is not None:
            row["read_from"] = STATE_LABELS[int(perm[i])]
        rows.append(row)
    return pd.DataFrame(rows)


def _transfer_table(cfg: Any, t: dict[str, Any]) -> pd.DataFrame:
    s = cfg.statistics
    rows = []
    for p in t["personas"]:
        opt = t["optimal"][p]
        for m, metrics in t["metrics"][p].items():
            for k, mode in enumerate(MODES):
                point, lo, hi = _interval(metrics[:, k, _RETURN], s, cfg.seed)
                rows.append(
                    {
                        "persona": p,
                        "trained_on": p == cfg.persona,
                        "method": m,
                        "mode": mode,
                        "seeds": len(metrics),
                        "return": point,
                        "lo": lo,
                        "hi": hi,
                        "optimum": opt,
                        "gap": opt - point,
                        "share_of_optimum": point / opt if opt else np.nan,
                        "stop_rate": float(stats.iqm(metrics[:, k, _STOP])),
                    }
                )
    return pd.DataFrame(rows)


def save_ablation_tables(tables: dict[str, pd.DataFrame], folder: str | Path) -> list[Path]:
    """Each table as ``ablations_<name>.csv`` in ``folder``, atomically."""
    paths = []
    for name, df in tables.items():

        def write(tmp: Path, df: pd.DataFrame = df) -> None:
            df.to_csv(tmp, index=False)

        paths.append(atomic_write(Path(folder) / f"ablations_{name}.csv", write))
    return paths


# ----------------------------------------------------------------------------------------------- the figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, folder: Path, stem: str) -> list[Path]:
    paths = []
    for ext in FIGURE_FORMATS:

        def write(tmp: Path, ext: str = ext) -> None:
            fig.savefig(tmp, dpi=130, format=ext)

        paths.append(atomic_write(folder / f"{stem}.{ext}", write))
    _plt().close(fig)
    return paths


def _dots(ax: Any, df: pd.DataFrame, rows: list[str], key: str, point: str, lo: str, hi: str) -> None:
    """One dot with its interval per (row, method), the methods side by side within a row."""
    from crl_sb3.reproduce.figures import COLOURS, NAMES

    methods = list(dict.fromkeys(df.method))
    offsets = np.linspace(-0.25, 0.25, max(1, len(methods)))
    where = {r: i for i, r in enumerate(rows)}
    for j, m in enumerate(methods):
        sel = df[(df.method == m) & df[key].isin(where)].drop_duplicates(key)
        if sel.empty:
            continue
        x = sel[point].to_numpy(dtype=float)
        y = sel[key].map(where).to_numpy(dtype=float) + offsets[j]
        # a percentile interval need not contain its point (a paired P): such an arm is drawn as 0
        err = np.maximum(np.stack([x - sel[lo].to_numpy(dtype=float), sel[hi].to_numpy(dtype=float) - x]), 0.0)
        ax.errorbar(  # one call per method: an errorbar call per point is slow
            x, y, xerr=err, fmt="o", color=COLOURS.get(m, "black"), capsize=2, markersize=4, label=NAMES.get(m, m)
        )
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.grid(alpha=0.3, axis="x")


def _variant_figure(returns: pd.DataFrame, variants: list[str], folder: Path, stem: str, title: str) -> list[Path]:
    plt = _plt()
    panels = [
        ("jumpstart", "rl_only", "first epochs' return, RL-only"),
        ("early", "rl_only", "early return, RL-only"),
        ("final", "rl_only", "final return, RL-only"),
        ("final", "strategy", "final return, strategy-consistent"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(17, 0.5 * len(variants) + 2.0), sharey=True)
    for ax, (window, mode, label) in zip(axes, panels):
        df = returns[(returns["mode"] == mode) & returns.variant.isin(variants)]
        _dots(ax, df, variants, "variant", window, f"{window}_lo", f"{window}_hi")
        if window == "final":
            for i, v in enumerate(variants):
                opt = df[df.variant == v].optimum
                if len(opt):
                    ax.plot(opt.iloc[0], i, marker="|", color="black", markersize=14)
        ax.set_xlabel(f"{label} (IQM, 95% CI)", fontsize=9)
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{title} (exact values; black tick: the optimum)", fontsize=10)
    fig.tight_layout()
    return _save(fig, folder, stem)


def ablation_figures(tables: dict[str, pd.DataFrame], folder: Path) -> list[Path]:
    """The figures of the ablations into ``folder`` (``FIGURE_FORMATS``): ``ablation_priors``,
    ``ablation_rule_off``, ``ablation_transfer``, ``ablation_occupancy`` (those with rows)."""
    if not tables:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    returns = tables["returns"]
    main = [MAIN] if (returns.variant == MAIN).any() else []
    prior_rows = list(dict.fromkeys(returns[returns.ablation == "prior"].variant))
    if prior_rows:
        paths += _variant_figure(returns, main + prior_rows, folder, "ablation_priors", "The prior misspecified")
    if (returns.variant == RULE_OFF).any():
        paths += _variant_figure(returns, [*main, RULE_OFF], folder, "ablation_rule_off", "The safety rule off")
    plt = _plt()
    t = tables["transfer"]
    if len(t):
        personas = list(dict.fromkeys(t.persona))
        fig, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(personas) + 2.0), sharey=True)
        for ax, mode in zip(axes, MODES):
            df = t[t["mode"] == mode]
            _dots(ax, df, personas, "persona", "return", "lo", "hi")
            for i, p in enumerate(personas):
                ax.plot(df[df.persona == p].optimum.iloc[0], i, marker="|", color="black", markersize=14)
            ax.set_xlabel(f"final policy's return, {mode.replace('_', '-')} (IQM, 95% CI)", fontsize=9)
        axes[0].invert_yaxis()
        axes[0].legend(fontsize=7, loc="best")
        fig.suptitle("Transfer: the main runs' final policies on other personas (black tick: its optimum)", fontsize=10)
        fig.tight_layout()
        paths += _save(fig, folder, "ablation_transfer")
    o = tables["occupancy"]
    if len(o):
        o = o[o["mode"] == "rl_only"].copy()
        o["row"] = o.variant + " (" + o.window + ")"
        rows = list(dict.fromkeys(o.row))
        fig, axes = plt.subplots(1, 2, figsize=(12, 0.4 * len(rows) + 2.0), sharey=True)
        for ax, what in zip(axes, ("neg", "confused")):
            _dots(ax, o, rows, "row", what, f"{what}_lo", f"{what}_hi")
            ax.set_xlabel(f"share of rounds in {'Neg' if what == 'neg' else 'confused'} states, RL-only", fontsize=9)
        axes[0].invert_yaxis()
        axes[0].legend(fontsize=7, loc="best")
        fig.suptitle("Occupancy of Neg and confused states (exact; IQM, 95% CI)", fontsize=10)
        fig.tight_layout()
        paths += _save(fig, folder, "ablation_occupancy")
    return paths


# ------------------------------------------------------------------------------------------------ the report
def _fmt(point: float, lo: float, hi: float, digits: int = 1) -> str:
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _markdown(header: list[str], body: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(r) + " |" for r in body),
    ]


def _returns_lines(returns: pd.DataFrame, variants: list[str]) -> list[str]:
    from crl_sb3.reproduce.figures import NAMES

    body = []
    for v in variants:
        for _, r in returns[returns.variant == v].iterrows():
            p = "" if np.isnan(r.p_early) else _fmt(r.p_early, r.p_lo, r.p_hi, 2)
            body.append(
                [
                    v,
                    NAMES.get(r.method, r.method),
                    r["mode"].replace("_", "-"),
                    _fmt(r.jumpstart, r.jumpstart_lo, r.jumpstart_hi),
                    _fmt(r.early, r.early_lo, r.early_hi),
                    _fmt(r.final, r.final_lo, r.final_hi),
                    p,
                    f"{r.override_final:.3f}",
                    f"{r.stop_final:.3f}",
                ]
            )
    header = [
        "variant",
        "method",
        "mode",
        "first epochs",
        "early window",
        "final window",
        "P(> RL), early",
        "override",
        "stop",
    ]
    return _markdown(header, body)


def _link(figures: list[Path], stem: str, root: Path) -> list[str]:
    for p in figures:
        if Path(p).stem == stem and Path(p).suffix == ".png":
            return ["", f"![{stem}]({Path(p).relative_to(root).as_posix()})"]
    return []


def _row(returns: pd.DataFrame, variant: str, method: str, mode: str = "rl_only") -> pd.Series | None:
    sel = returns[(returns.variant == variant) & (returns.method == method) & (returns["mode"] == mode)]
    return None if sel.empty else sel.iloc[0]


def ablation_section(tables: dict[str, pd.DataFrame], figures: list[Path], root: Path) -> list[str]:
    """The report's ``## Ablations`` section: per ablation what was changed, its table, its figure and one
    sentence of reading (figure links relative to ``root``)."""
    if not tables:
        return []
    root = Path(root)
    settings = dict(zip(tables["settings"].key, tables["settings"].value))
    returns = tables["returns"]
    lines = [
        "## Ablations",
        "",
        f"Variants of the tabular protocol the paper did not run: {settings['seeds']} seeds x {settings['epochs']} "
        f"epochs each, every epoch's policy valued exactly (no sampling). Windows: the first "
        f"{settings['jumpstart_epochs']} epochs, the first {settings['early_epochs']} (early) and the last "
        f"{settings['final_epochs']} (final); IQM over seeds with 95% bootstrap intervals, P(> RL) the paired "
        "probability of improvement on the early window (seed i against seed i: the runs share their random "
        "streams); override and stop: the rule's override rate and the early-stop rate over the final window. "
        f"`main` is the main tabular runs (learned prior, rule on; {settings['main_seeds']} seeds). Method and "
        "decisions: `docs/ablations.md`.",
    ]
    prior_rows = list(dict.fromkeys(returns[returns.ablation == "prior"].variant))
    main = [MAIN] if (returns.variant == MAIN).any() else []
    if prior_rows:
        lines += [
            "",
            "### The prior misspecified",
            "",
            "The CRL methods trained with another prior (Model-Free RL does not read it: trained once, the same "
            "in every block). `reported`: the argmax of our CATE over EasyPrompt and the paper's reported "
            "actions (Repeat, Explain, Comfort); `random`: a seeded random robot action per state; "
            "`adversarial`: the worst immediate action per state; `permuted_dag`: the learned prior read from a "
            "permuted state (state `s` gets the suggestion of `read_from`); `world_model`: the multi-step prior, "
            "the plan of the causal world model fitted on the causal stage's data and graph (`docs/world-model.md`). "
            "Suggestions per state:",
            "",
        ]
        pr = tables["priors"]
        lines += _markdown(list(pr.columns), [[str(x) for x in r] for r in pr.itertuples(index=False)])
        census = tables["census"]
        if len(census):
            parts = ", ".join(f"{r.outcome} {int(r['count'])}" for _, r in census.iterrows())
            n = int(census["count"].sum())
            lines += [
                "",
                f"What permuting the labels of our DAG does to the learned prior ({n} seeded permutations): {parts}. "
                "Only `post_treatment` (a t+1 variable adjusted for) can change the prior; `no_path` leaves the "
                "prior code without an estimate; hence the state-permuted prior above.",
            ]
        lines += ["", *_returns_lines(returns, main + prior_rows), *_link(figures, "ablation_priors", root)]
        lines += ["", _prior_reading(tables, prior_rows)]
    if (returns.variant == RULE_OFF).any():
        lines += [
            "",
            "### The safety rule off",
            "",
            "All methods trained and valued with the GiveChoice rule off (no forced GiveChoice; the agent may "
            f"still choose none: GiveChoice is not a learnable action). The optimum without the rule is "
            f"{settings['optimal_rule_off']} (with it {settings['optimal_rule_on']}).",
            "",
            *_returns_lines(returns, [*main, RULE_OFF]),
            *_link(figures, "ablation_rule_off", root),
            "",
            _rule_reading(returns),
        ]
    t = tables["transfer"]
    if len(t):
        from crl_sb3.reproduce.figures import NAMES

        body = []
        for (persona, method), g in t.groupby(["persona", "method"], sort=False):
            rl_only, strategy = (g[g["mode"] == mode].iloc[0] for mode in ("rl_only", "strategy"))
            body.append(
                [
                    persona + (" (trained on)" if rl_only.trained_on else ""),
                    NAMES.get(method, method),
                    _fmt(rl_only["return"], rl_only.lo, rl_only.hi),
                    _fmt(strategy["return"], strategy.lo, strategy.hi),
                    f"{rl_only.optimum:.1f}",
                    f"{rl_only.share_of_optimum:.0%} / {strategy.share_of_optimum:.0%}",
                    f"{rl_only.stop_rate:.2f} / {strategy.stop_rate:.2f}",
                ]
            )
        lines += [
            "",
            "### Transfer to other personas",
            "",
            "The main runs' final policies (the last epoch's greedy table; strategy-consistent: routed with the "
            "schedule's end weights), trained on the training persona, valued exactly on each persona beside "
            "that persona's own optimum: the final return in both modes (IQM, 95% interval), the share of the "
            "optimum and the early-stop rate (RL-only / strategy).",
            "",
            *_markdown(
                ["persona", "method", "RL-only", "strategy", "optimum", "of optimum", "stop rate"],
                body,
            ),
            *_link(figures, "ablation_transfer", root),
            "",
            _transfer_reading(t),
        ]
    o = tables["occupancy"]
    if len(o):
        from crl_sb3.reproduce.figures import NAMES

        body = [
            [
                r.variant,
                NAMES.get(r.method, r.method),
                r["mode"].replace("_", "-"),
                r.window,
                _fmt(r.neg, r.neg_lo, r.neg_hi, 3),
                _fmt(r.confused, r.confused_lo, r.confused_hi, 3),
            ]
            for _, r in o[o["mode"] == "rl_only"].iterrows()
        ]
        lines += [
            "",
            "### Occupancy of Neg and confused states",
            "",
            "The expected share of a session's rounds in a Neg state and in a confused state (the abstract's "
            '"desirable patient states" read the other way round), RL-only execution; early: the mean over the '
            "early window's policies, final: the final policy. Both modes are in `ablations_occupancy.csv`.",
            "",
            *_markdown(["variant", "method", "mode", "window", "Neg", "confused"], body),
            *_link(figures, "ablation_occupancy", root),
            "",
            _occupancy_reading(o),
        ]
    return lines


def _prior_reading(tables: dict[str, pd.DataFrame], prior_rows: list[str]) -> str:
    returns, check = tables["returns"], tables["check"]
    c = check[check["mode"] == "rl_only"].set_index(["variant", "method"])
    text = "Reading:"
    if ("reported", "crl_dynamic") in c.index and ("reported", "rl") in c.index:
        n = int(c.loc[("reported", "rl"), "epochs"])
        rl, rep = c.loc[("reported", "rl"), "mean"], c.loc[("reported", "crl_dynamic"), "mean"]
        text += f" over the first {n} epochs (RL-only, mean over seeds and epochs) CRL-Dynamic scores"
        if (MAIN, "crl_dynamic") in c.index:
            text += f" {c.loc[(MAIN, 'crl_dynamic'), 'mean']:.1f} with the learned prior and"
        text += f" {rep:.1f} with the reported one, against RL's {rl:.1f}"
        if (MAIN, "crl_dynamic") in c.index:
            lead = c.loc[(MAIN, "crl_dynamic"), "mean"] > rl
            keeps = rep > rl
            verb = "keeps" if keeps == lead else ("reverses" if lead else "creates")
            text += f": the restriction {verb} CRL-Dynamic's early lead"
        text += " (the issue's run: 71.5 vs 97.0)."
    parts = []
    for v in ([MAIN] if (returns.variant == MAIN).any() else []) + prior_rows:
        r = _row(returns, v, "crl_dynamic")
        if r is not None and not np.isnan(r.p_early):
            parts.append(f"{v} {r.early:.1f} (P(> RL) {r.p_early:.2f})")
    rl_row = _row(returns, prior_rows[0], "rl")
    if parts:
        text += " Over the early window CRL-Dynamic's RL-only return"
        text += f" (RL: {rl_row.early:.1f})" if rl_row is not None else ""
        text += ": " + ", ".join(parts) + "."
    return text


def _rule_reading(returns: pd.DataFrame) -> str:
    parts, stops = [], []
    for m in dict.fromkeys(returns[returns.variant == RULE_OFF].method):
        on, off = _row(returns, MAIN, m), _row(returns, RULE_OFF, m)
        if off is None:
            continue
        parts.append(f"{m} {off.final:.1f}" + (f" (rule on {on.final:.1f})" if on is not None else ""))
        stops.append(f"{m} {off.stop_final:.3f}" + (f" (rule on {on.stop_final:.3f})" if on is not None else ""))
    return (
        "Reading: final-window RL-only return without the rule: "
        + ", ".join(parts)
        + "; early-stop rate: "
        + ", ".join(stops)
        + "."
    )


def _transfer_reading(t: pd.DataFrame) -> str:
    rl = t[(t.method == "rl") & (t["mode"] == "rl_only") & ~t.trained_on]
    if rl.empty:
        return "Reading: no other persona was valued."
    worst = rl.loc[rl.share_of_optimum.idxmin()]
    return (
        f"Reading: Model-Free RL's final policy keeps {rl.share_of_optimum.min():.0%} to "
        f"{rl.share_of_optimum.max():.0%} of each persona's optimum, least on {worst.persona}."
    )


def _occupancy_reading(o: pd.DataFrame) -> str:
    final = o[(o["mode"] == "rl_only") & (o.window == "final")]
    if final.empty:
        return ""
    hi = final.loc[final.neg.idxmax()]
    lo = final.loc[final.neg.idxmin()]
    return (
        f"Reading: the final policies spend from {lo.neg:.1%} ({lo.variant}, {lo.method}) to {hi.neg:.1%} "
        f"({hi.variant}, {hi.method}) of their rounds in Neg states."
    )


__all__ = [
    "CENSUS_OUTCOMES",
    "PRIOR_METHODS",
    "REPORTED_ACTIONS",
    "ablation_figures",
    "ablation_section",
    "ablation_tables",
    "ablation_task",
    "adversarial_prior",
    "final_policies",
    "learned_effects",
    "paper_table_prior",
    "permuted_dag_census",
    "permuted_graph",
    "permuted_prior",
    "prior_variants",
    "random_prior",
    "reported_prior",
    "run_ablations",
    "save_ablation_tables",
    "state_permutation",
    "transfer_personas",
    "transfer_values",
    "variants",
    "world_model_prior",
]
