"""From run specs to the kernels' bundles ([`crl_sb3.engine.layout`][]): the session models, the
runs' settings and Dyna's world models, shared by the tabular and the DQN engines."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crl_sb3.engine import layout
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import IS_CONFUSED, IS_NEG, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES
from crl_sb3.priors import prior_actions

if TYPE_CHECKING:
    from crl_sb3.engine.tabular_run import RunSpec

#: ``compile_models``' arrays: ``cum``, ``choice_cum``, ``reward``, ``events``
ModelArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def compile_models(specs: Sequence[Any]) -> tuple[dict[tuple[str, RewardConfig], int], ModelArrays]:
    """One compiled session model per distinct (persona, reward) of ``specs``: the index of each and
    the kernels' arrays ``cum (models, 18, 6, 18)``, ``choice_cum (models, 18, 3)``, ``reward
    (models, 18, 7)`` and ``events (models, 3)`` (delta, lambda_stop, lambda_goal)."""
    models: dict[tuple[str, RewardConfig], int] = {}
    for s in specs:
        models.setdefault((s.persona, s.reward or RewardConfig()), len(models))
    cum = np.zeros((len(models), N_STATES, N_ROBOT_ACTIONS, N_STATES))
    choice_cum = np.zeros((len(models), N_STATES, 3))
    reward = np.zeros((len(models), N_STATES, N_ACTIONS))
    events = np.zeros((len(models), 3))
    for (persona, rc), k in models.items():
        cum[k], choice_cum[k] = make_patient(persona).cumulative_tables()
        reward[k] = rc.state_table()
        events[k] = (rc.delta, rc.lambda_stop, rc.lambda_goal)
    return models, (cum, choice_cum, reward, events)


def session_models(specs: Sequence[Any]) -> tuple[dict[tuple[str, RewardConfig], int], layout.SessionModels]:
    """[`compile_models`][] as the kernels' bundle, with the rule's conditions (the twin of ``next_streaks``)."""
    models, (cum, choice_cum, reward, events) = compile_models(specs)
    is_neg, is_conf = IS_NEG.astype(np.bool_), IS_CONFUSED.astype(np.bool_)
    return models, layout.SessionModels(cum, choice_cum, reward, events, is_neg, is_conf)


def prior_tables(specs: Sequence[Any]) -> np.ndarray:
    """``(runs, 18)``: each run's prior action per state (-1: no suggestion, in every state without a prior)."""
    no_prior = np.full(N_STATES, -1, dtype=np.int64)
    return np.stack([no_prior if s.prior is None else prior_actions(s.prior) for s in specs])


def rule_ks(rule: GiveChoiceRule | None) -> tuple[int, int]:
    """The kernels' ``(k_neg, k_conf)`` of a rule: 0 turns that part off."""
    if rule is None:
        return 0, 0
    return (0 if rule.k_neg is None else rule.k_neg), (0 if rule.k_conf is None else rule.k_conf)


def schedule_table(specs: Sequence[Any]) -> np.ndarray:
    """``(runs, 4)``: each run's routing weights at the start and at the end (``layout.W_RL_START`` ...)."""
    return np.array(
        [[sc.w_rl_start, sc.w_dag_start, sc.w_rl_end, sc.w_dag_end] for sc in (s.resolved_schedule() for s in specs)],
        dtype=float,
    )


def tabular_runs(specs: Sequence[RunSpec], models: dict[tuple[str, RewardConfig], int]) -> layout.TabularRuns:
    """The settings of tabular runs (validated), with ``models`` the index of [`session_models`][]."""
    ints = np.zeros((len(specs), layout.N_INT_COLUMNS), dtype=np.int64)
    for i, s in enumerate(specs):
        row = ints[i]
        row[layout.EPOCHS] = s.epochs
        row[layout.PER_EPOCH] = s.episodes_per_epoch
        row[layout.EVAL_EPISODES] = s.eval_episodes
        row[layout.K_NEG], row[layout.K_CONF] = rule_ks(s.rule)
        row[layout.MAX_ROUNDS] = s.max_rounds
        row[layout.N_TRIGGERS] = s.n_triggers
        row[layout.FORCED_BOOTSTRAP] = 1 if s.bootstrap == "forced" else 0
        row[layout.MODEL] = models[(s.persona, s.reward or RewardConfig())]
        row[layout.FINAL_EPISODES] = s.final_episodes
        row[layout.EVAL_EPOCHS] = s.epochs if s.eval_epochs is None else min(s.eval_epochs, s.epochs)
        row[layout.PLANNING_STEPS] = s.resolved_planning_steps()
    return layout.TabularRuns(
        priors=prior_tables(specs),
        schedules=schedule_table(specs),
        hyper=np.array([[s.learning_rate, s.gamma] for s in specs], dtype=float),
        ints=ints,
        seeds=np.stack([np.random.SeedSequence(int(s.seed)).generate_state(2, dtype=np.uint64) for s in specs]),
    )


def dyna_arrays(specs: Sequence[RunSpec]) -> layout.DynaTables:
    """The kernels' form of each Dyna run's world model (zeros for the others): ``graphs (runs, 5, 6)``,
    ``settings (runs, 3)``, and the cells' codes, the variables' sizes and the GiveChoice fallback."""
    from crl_sb3.engine import dyna_kernels as dk

    n = len(specs)
    graphs = np.full((n, 5, dk.MAX_PARENTS), -1, dtype=np.int64)
    settings = np.zeros((n, 3))
    codes: np.ndarray = np.zeros((len(dk.VARIABLES), N_STATES * N_ROBOT_ACTIONS * N_STATES), dtype=np.int64)
    fallback = np.full((N_STATES, 3), 1.0 / 3.0)
    planners = [i for i, s in enumerate(specs) if s.resolved_planning_steps() > 0]
    if planners:  # the causal extra: only when a run plans
        from crl_sb3.world_model.dyna_counts import UNIFORM_GIVE_CHOICE, template
        from crl_sb3.world_model.rt_record import cell_codes

        cells = cell_codes()
        codes = np.stack([cells[v] for v in dk.VARIABLES])
        fallback = UNIFORM_GIVE_CHOICE.copy()
        for i in planners:
            model = template(specs[i].world_model, specs[i].reward or RewardConfig())
            parents = model.parents_of()
            graphs[i, 4, :] = 0
            for j, (child, ps) in enumerate(parents.items()):
                graphs[i, 0, j] = dk.VARIABLES.index(child)
                graphs[i, 1 + j, : len(ps)] = [dk.VARIABLES.index(p) for p in ps]
                graphs[i, 4, j] = len(ps)
            settings[i] = (float(model.alpha), float(model.min_count), len(parents))
    return layout.DynaTables(graphs, settings, codes, dk.SIZES.copy(), fallback)
