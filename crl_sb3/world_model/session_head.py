"""The RT env's world model: the patient's dynamics fitted from logged transitions along a causal graph.

The paper calls its DAG a causal world model but reads only a one-step prior off it.
[`CausalWorldModel`][] turns a graph into a transition model that can be planned with:

* one conditional distribution per t+1 variable (``C_t1``, ``RP_t1``, ``E_t1``) given its
  parents in the graph, estimated by [`smoothed_table`][crl_sb3.world_model.tables.smoothed_table]
  (Dirichlet(``alpha``) counts; a parent configuration seen fewer than ``min_count`` times backs
  off to fewer parents, the action kept longest, then the variable's own past value; every
  backed-off cell is listed in ``backoffs_``, never silently);
* the GiveChoice outcomes (stop / new trigger / continue) per state, from the forced steps,
  with the same smoothing and backoff (to all states pooled);
* the reward is the paper's eq. 1-4 (``RewardConfig``): known, not fitted.

The product of the conditionals, taken in the graph's order within the round, gives the arrays
every simulator path reads (``P[s, a, s']`` and ``give_choice[s]``):
[`to_patient_model`][crl_sb3.world_model.session_head.CausalWorldModel.to_patient_model] makes the
fitted model a persona, ``gym.make("ReminiscenceTherapy-v0", persona=model)``, and
``SessionModel`` plans on it exactly. ``graph="unfactored"`` fits ``P(s' | s, a)`` directly from
the counts per (s, a): the model-based baseline without causal structure. The clinician's review
is [`crl_sb3.world_model.review`][], the file [`crl_sb3.world_model.io`][]. See
``docs/world-model.md``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int, is_number
from crl_sb3.causal.dataset import state_index, validate_dataset
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, PatientModel, PatientParams
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import OptimalSolution, SessionModel, SessionRules
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS, N_STATES, START_STATE
from crl_sb3.world_model import io as model_io
from crl_sb3.world_model import review
from crl_sb3.world_model.rt_graph import graph_parents
from crl_sb3.world_model.rt_record import CHILDREN, OFFSETS, VALUES, cell_codes
from crl_sb3.world_model.tables import (
    Backoff,
    Parents,
    WorldModelError,
    check_tables,
    config_index,
    smoothed_table,
    topological,
    unfactored_graph,
    warn_backoffs,
)

_REWARD_TOLERANCE = 1e-6


def _codes(df: pd.DataFrame, name: str) -> np.ndarray:
    """0-based value codes of column ``name``."""
    return df[name].to_numpy(dtype=np.int64) - VALUES[name][0]


def _give_choice_outcomes(df: pd.DataFrame, reward: RewardConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """The outcome code (stop / new trigger / continue) of every GiveChoice row that shows it.

    Stop adds ``lambda_stop`` to the reward, a new trigger ``delta`` (and resets the state to the
    start), continue nothing. A session that ends with the goal bonus on a GiveChoice step (the
    round cap, or a new trigger after the last one) does not show which: those rows are left out
    and counted.

    :return: ``(states, outcomes, ambiguous rows)``.
    """
    table = reward.state_table()
    s = state_index(df, "t")
    sp = state_index(df, "t1")
    residual = df["Reward"].to_numpy(dtype=float) - table[sp, GIVE_CHOICE]

    def near(x: float) -> np.ndarray:
        return np.abs(residual - x) < _REWARD_TOLERANCE

    stop = near(reward.lambda_stop) & (sp == s)
    new = (near(reward.delta) | near(reward.delta + reward.lambda_goal)) & (sp == START_STATE)
    cont = near(0.0) & (sp == s)
    ambiguous = near(reward.lambda_goal) & (sp == s)
    if abs(reward.delta) < _REWARD_TOLERANCE:  # a new trigger from the start state looks like continue
        ambiguous |= (s == START_STATE) & (new | cont)
        new &= ~ambiguous
        cont &= ~ambiguous
    unexplained = ~(stop | new | cont | ambiguous)
    if unexplained.any():
        row = int(np.flatnonzero(unexplained)[0])
        raise WorldModelError(
            f"{int(unexplained.sum())} GiveChoice row(s) have a reward the reward config does not explain "
            f"(first: row {int(df.index[row])}, reward {float(df['Reward'].iloc[row])!r}); pass the reward= the data "
            "was logged with"
        )
    keep = stop | new | cont
    outcome = np.where(stop, STOP, np.where(new, NEW_TRIGGER, CONTINUE))
    return s[keep], outcome[keep], int(ambiguous.sum())


class CausalWorldModel:
    """The patient's dynamics fitted along a causal graph (see the module docstring).

    scikit-learn style: the constructor stores the settings, [`fit`][] learns the fitted
    attributes (trailing underscore) and returns the model.

    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] (PC's, LiNGAM's, the
        simulator's true graph, one a user edited), a mapping ``t+1 variable -> parents``, or
        ``"unfactored"`` (``P(s' | s, a)`` from the counts per state and action).
    :param alpha: the Dirichlet smoothing: ``alpha`` pseudo-counts per value of every cell
        (1: Laplace's rule).
    :param min_count: a parent configuration with fewer rows backs off to fewer parents.
    :param reward: the reward the data was logged with (it tells the GiveChoice outcomes apart).
    :param give_choice_fallback: ``(18, 3)`` GiveChoice outcome probabilities to use when the data
        has no forced steps (default: such data is an error).

    Fitted attributes: ``parents_`` (t+1 variable -> parents used, in keep order), ``order_``
    (the t+1 variables in drawing order), ``tables_`` (variable -> ``(configs, values)``
    probabilities), ``counts_`` (the same shapes, rows per cell), ``backoffs_``
    ([`Backoff`][crl_sb3.world_model.tables.Backoff] records), ``transitions_`` ``(18, 6, 18)``,
    ``give_choice_`` ``(18, 3)``,
    ``give_choice_counts_`` ``(18, 3)``, ``ambiguous_give_choice_`` (GiveChoice rows whose outcome
    the data does not show), ``n_rows_``; ``overrides_`` once a clinician's override is applied.
    """

    overrides_: list[dict[str, Any]]

    def __init__(
        self,
        graph: CausalGraph | Mapping[str, Sequence[str]] | str,
        alpha: float = 1.0,
        min_count: int = 5,
        reward: RewardConfig | Mapping[str, float] | None = None,
        give_choice_fallback: np.ndarray | None = None,
    ) -> None:
        self.graph = graph
        self.alpha = alpha
        self.min_count = min_count
        self.reward = reward
        self.give_choice_fallback = give_choice_fallback

    # -- fitting ------------------------------------------------------------------------------
    def _check_settings(self) -> None:
        if not is_number(self.alpha) or not self.alpha > 0:
            raise ValueError(f"alpha must be a positive number of pseudo-counts, got {self.alpha!r}")
        if not is_int(self.min_count) or self.min_count < 0:
            raise ValueError(f"min_count must be a whole number >= 0, got {self.min_count!r}")

    def fit(self, df: pd.DataFrame) -> CausalWorldModel:
        """Fit the conditionals and the GiveChoice outcomes on transitions ``df`` (the causal
        stage's record, ``crl_sb3.causal.dataset.SCHEMA``).

        The fit reads only the counts of the record: how often each (s, a, s') occurs among the
        robot steps and each GiveChoice outcome per state. [`fit_counts`][] fits from those counts
        directly (what Dyna's online refit does); both give the same model.

        :raises WorldModelError: an invalid graph, no robot steps, or (without
            ``give_choice_fallback``) no GiveChoice steps whose outcome the data shows.
        :raises crl_sb3.causal.dataset.DatasetError: a frame that is not a transition record.
        """
        self._check_settings()
        df = validate_dataset(df)
        reward = RewardConfig.from_any(self.reward)
        robot = df[df["A_t"] < N_ROBOT_ACTIONS]
        cells = (state_index(robot, "t") * N_ROBOT_ACTIONS + _codes(robot, "A_t")) * N_STATES + state_index(robot, "t1")
        transitions = np.bincount(cells, minlength=N_STATES * N_ROBOT_ACTIONS * N_STATES).astype(float)
        rows = df[df["A_t"] == GIVE_CHOICE]
        states, outcomes, ambiguous = _give_choice_outcomes(rows, reward) if len(rows) else (
            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0)  # fmt: skip
        give_choice = np.bincount(states * 3 + outcomes, minlength=N_STATES * 3).astype(float)
        self._fit(transitions.reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES), give_choice.reshape(N_STATES, 3))
        self.n_rows_ = len(df)
        self.ambiguous_give_choice_ = ambiguous
        return self

    def fit_counts(self, transitions: np.ndarray, give_choice: np.ndarray) -> CausalWorldModel:
        """Fit from counts: ``transitions[s, a, s']``, the robot steps (a in 0-5) from s to s', and
        ``give_choice[s, outcome]``, the GiveChoice outcomes (stop, new trigger, continue) per state.

        :raises ValueError: counts of other shapes, or negative or non-finite ones.
        :raises WorldModelError: as [`fit`][].
        """
        self._check_settings()
        t = np.asarray(transitions, dtype=float)
        g = np.asarray(give_choice, dtype=float)
        for name, arr, shape in (
            ("transitions", t, (N_STATES, N_ROBOT_ACTIONS, N_STATES)),
            ("give_choice", g, (N_STATES, 3)),
        ):
            if arr.shape != shape or not np.all(np.isfinite(arr)) or (arr < 0).any():
                raise ValueError(f"{name} must be non-negative counts of shape {shape}, got shape {arr.shape}")
        self._fit(t, g)
        self.n_rows_ = round(float(t.sum() + g.sum()))
        self.ambiguous_give_choice_ = 0
        return self

    def parents_of(self) -> Parents:
        """The parents each fitted variable is conditioned on (before any backoff), in keep order,
        the variables in the order their conditionals multiply: ``{"s_t1": ("A_t", "s_t")}`` unfactored.

        :raises WorldModelError: as [`graph_parents`][], or a string graph other than ``"unfactored"``.
        """
        if isinstance(self.graph, str):
            unfactored_graph(self.graph)
            return {"s_t1": ("A_t", "s_t")}
        return graph_parents(self.graph)

    def _fit(self, transitions: np.ndarray, give_choice: np.ndarray) -> None:
        unfactored = isinstance(self.graph, str)
        parents = self.parents_of()
        if transitions.sum() == 0:
            raise WorldModelError("the data has no robot steps (A_t in 0-5): nothing to fit the dynamics on")
        self.backoffs_: list[Backoff] = []
        self.tables_: dict[str, np.ndarray] = {}
        self.counts_: dict[str, np.ndarray] = {}
        codes, weights = cell_codes(), transitions.ravel()
        alpha, min_count = float(self.alpha), int(self.min_count)
        if unfactored:
            names = parents["s_t1"]
            table, counts, backoffs = smoothed_table(
                "s_t1", names, (N_ROBOT_ACTIONS, N_STATES), [codes["A_t"], codes["s_t"]], codes["s_t1"], N_STATES,
                alpha, min_count, weights, OFFSETS,
            )  # fmt: skip
            self.parents_: Parents = {"s_t1": names}
            self.order_: tuple[str, ...] = ("s_t1",)
            self.tables_["s_t1"], self.counts_["s_t1"] = table, counts
            self.backoffs_ += backoffs
            # table[a * 18 + s, s'] -> P[s, a, s']
            self.transitions_ = table.reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2).copy()
        else:
            self.parents_ = parents
            self.order_ = topological(parents, CHILDREN)
            for child in CHILDREN:
                ps = parents[child]
                table, counts, backoffs = smoothed_table(
                    child, ps, tuple(len(VALUES[p]) for p in ps), [codes[p] for p in ps], codes[child],
                    len(VALUES[child]), alpha, min_count, weights, OFFSETS,
                )  # fmt: skip
                self.tables_[child], self.counts_[child] = table, counts
                self.backoffs_ += backoffs
            self.transitions_ = self._compile()
        self._fit_give_choice(give_choice)
        warn_backoffs(self.backoffs_, self.min_count, stacklevel=3)

    def _fit_give_choice(self, counts: np.ndarray) -> None:
        self.give_choice_counts_: np.ndarray = counts
        if counts.sum() == 0:
            if self.give_choice_fallback is None:
                raise WorldModelError(
                    "the data has no GiveChoice steps whose outcome it shows (forced steps with the safety rule on): "
                    "log data with the rule on, or pass give_choice_fallback= (18 x 3 outcome probabilities)"
                )
            self.give_choice_ = PatientModel(self.transitions_, self.give_choice_fallback).give_choice
            return
        states, outcomes = np.repeat(np.arange(N_STATES), 3), np.tile(np.arange(3), N_STATES)
        table, _, backoffs = smoothed_table(
            "give_choice", ("s_t",), (N_STATES,), [states], outcomes, 3, float(self.alpha), int(self.min_count),
            counts.ravel(), OFFSETS,
        )  # fmt: skip
        self.backoffs_ += backoffs
        self.give_choice_ = table

    def _compile(self) -> np.ndarray:
        """``P[s, a, s']`` as the product of the conditionals over every (s, a, s')."""
        codes = cell_codes()
        prob = np.ones(N_STATES * N_ROBOT_ACTIONS * N_STATES)
        for child in CHILDREN:
            ps = self.parents_[child]
            config = config_index([codes[p] for p in ps], [len(VALUES[p]) for p in ps], len(prob))
            prob *= self.tables_[child][config, codes[child]]
        return prob.reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES)

    def recompile(self) -> CausalWorldModel:
        """Recompute ``transitions_`` from ``tables_`` after they were edited (a clinician's
        override of a conditional distribution); the edited rows are checked to be distributions.

        :raises ValueError: an edited table that is not one probability distribution per row.
        """
        self._check_fitted()
        check_tables(self.tables_)
        if self.order_ == ("s_t1",):
            table = self.tables_["s_t1"]
            self.transitions_ = table.reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2).copy()
        else:
            self.transitions_ = self._compile()
        return self

    # -- use ----------------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "transitions_"):
            raise RuntimeError("this CausalWorldModel is not fitted yet: call fit(df) first")

    def to_patient_model(self, name: str = "world-model") -> PatientModel:
        """The fitted model as the arrays every simulator path reads: a persona
        (``gym.make("ReminiscenceTherapy-v0", persona=model.to_patient_model())``)."""
        self._check_fitted()
        return PatientModel(self.transitions_, self.give_choice_, name=name)

    def plan(
        self, rules: SessionRules | None = None, actions: Sequence[int] = tuple(range(N_ROBOT_ACTIONS))
    ) -> OptimalSolution:
        """The DP-optimal session policy of the fitted model (``SessionModel.optimal``, on the
        augmented state: round, trigger, GiveChoice streaks, state), with the model's reward.

        :param rules: the session's rules (default: the env's, the GiveChoice rule on).
        :param actions: the actions the plan may choose where the rule does not force GiveChoice
            (default: the robot actions 0-5, the choices a CRL prior can suggest).
        """
        return SessionModel(self.to_patient_model(), RewardConfig.from_any(self.reward), rules).optimal(tuple(actions))

    def planned_prior(self, rules: SessionRules | None = None) -> np.ndarray:
        """A multi-step prior: the planned policy's action per observed state, ``(18,)``.

        The plan is non-stationary (it depends on the round, the trigger and the streaks); a prior
        suggests one action per state. Each state gets the action the plan takes most often in it,
        weighted by how often the plan itself visits each situation (its occupancy in the fitted
        model, rule-forced GiveChoice steps left out); a state the plan never reaches gets the
        plan's action at the start of a session.
        """
        session = SessionModel(self.to_patient_model(), RewardConfig.from_any(self.reward), rules)
        solution = session.optimal(tuple(range(N_ROBOT_ACTIONS)))
        policy = session.policy_array(solution)  # (H, T, N, C, s, a)
        occupancy = session.evaluate(policy, record=True).occupancy
        assert occupancy is not None
        free = occupancy * (~session.forced)[None, None, :, :, None]
        weight = np.einsum("htncs,htncsa->sa", free, policy)[:, :N_ROBOT_ACTIONS]
        fallback = solution.policy[0, 0, 0, 0]  # round 0, first trigger, no streaks
        return np.where(weight.sum(axis=1) > 0, weight.argmax(axis=1), fallback).astype(np.int64)

    def as_array(self) -> np.ndarray:
        """The fitted model as a prior: its [`planned_prior`][] (the env's rules), ``(18,)``.

        This makes a fitted model a [`PriorLike`][crl_sb3.priors.PriorLike]: every CRL
        learner takes it as ``prior=`` (``crl_model`` is CRL-Dynamic on it, ``model`` follows it).
        """
        return self.planned_prior()

    # -- review -------------------------------------------------------------------------------

    # -- review (crl_sb3.world_model.review) ---------------------------------------------------
    def conditional_table(
        self, child: str, confidence: float = 0.95, simulator: PatientParams | None = None
    ) -> pd.DataFrame:
        """[`review.conditional_table`][crl_sb3.world_model.review.conditional_table] of this model."""
        return review.conditional_table(self, child, confidence, simulator)

    def apply_overrides(self, overrides: Mapping[str, Any] | str | os.PathLike[str]) -> CausalWorldModel:
        """[`review.apply_overrides`][crl_sb3.world_model.review.apply_overrides] on this model (in place)."""
        return review.apply_overrides(self, overrides)

    def review_markdown(self, simulator: PatientParams | None = None) -> list[str]:
        """[`review.review_markdown`][crl_sb3.world_model.review.review_markdown] of this model."""
        return review.review_markdown(self, simulator)

    # -- files (crl_sb3.world_model.io) --------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        """The fitted model as JSON: settings, parents, counts and probabilities
        ([`model_json`][crl_sb3.world_model.io.model_json])."""
        return model_io.model_json(self)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the fitted model as JSON, atomically ([`save_model`][crl_sb3.world_model.io.save_model])."""
        return model_io.save_model(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CausalWorldModel:
        """Read a model [`save`][] wrote, validated before anything uses it
        ([`load_model`][crl_sb3.world_model.io.load_model]).

        :raises WorldModelError: (a ``ValueError``) naming the file, the key and, for a table, the row.
        """
        return model_io.load_model(cls, path)

    def _compiled_transitions(self) -> np.ndarray:
        """``P[s, a, s']`` compiled from ``tables_`` (either kind of model)."""
        if self.order_ == ("s_t1",):
            return self.tables_["s_t1"].reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2)
        return self._compile()
