"""Dyna's counts: the agent's own transitions, counted, the world model refit on them, and the planning update.

[`DynaModel`][] is what [`DynaQ`][crl_sb3.dyna.DynaQ] plans with, and the reference the batch
engine's compiled Dyna mirrors
(``crl_sb3.engine.dyna_kernels``): the same counts, the same refit
([`CausalWorldModel.fit_counts`][crl_sb3.world_model.session_head.CausalWorldModel.fit_counts]) and the
same planning update.

**A planning update** (Dyna-Q with expected updates, Sutton & Barto sec. 8.5): draw one (s, a)
uniformly from the pairs the agent has taken and move ``Q(s, a)`` by ``alpha`` towards its
expected target under the fitted model. For a robot action that is ``sum_s' P(s' | s, a)
(r(s', a) + gamma V(s, a, s'))``; for GiveChoice the same over its outcomes: a stop (the stop
penalty, no bootstrap), a new trigger (the trigger bonus, then the start state) or continue.

**The bootstrap knows the safety rule.** The real update bootstraps with ``Q(s', GiveChoice)``
where the rule fires next (QLearning's ``bootstrap="forced"``), and whether it fires depends on
the streaks, which (s, a) does not hold. So the model also counts, per (s, a, s'), the real steps
after which the rule fired, and ``V(s, a, s') = f Q(s', GiveChoice) + (1 - f) max_b Q(s', b)``
with ``f`` that share (0 with ``bootstrap="max"``). After GiveChoice the streaks are reset, so the
rule never fires: the max. The goal bonus belongs to the round cap, which (s, a) does not know.

Why expected updates and the rule-aware bootstrap (measured, ``docs/world-model.md``): with the
paper's alpha of 0.05, sampled planning updates left the greedy policy flipping between
near-tied actions (on the simulator's own arrays its exact value jumped between 90 and 168, where
expected updates settle on 169.68, within 0.03 of J*); and a max-only bootstrap pulls towards
another fixed point than the real updates', so the mixture plateaued near 135, below ``rl``'s 156.

**Which GiveChoice outcomes are counted**: a stop, a new trigger, and a continue that did not end
the session. A GiveChoice step that ends the session with the goal bonus alone (the round cap,
or a new trigger after the last one) does not show which outcome it was and is left out -- as
[`CausalWorldModel.fit`][crl_sb3.world_model.session_head.CausalWorldModel.fit] leaves those rows out.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, START_STATE
from crl_sb3.world_model.session_head import CausalWorldModel

#: What the agent may give as its world model: a model to copy the settings of, a graph, or "unfactored".
WorldModelSpec = CausalWorldModel | CausalGraph | Mapping[str, Sequence[str]] | str

#: The GiveChoice outcomes' prior before the first one is seen: uniform (the Dirichlet prior's mean).
UNIFORM_GIVE_CHOICE = np.full((N_STATES, 3), 1.0 / 3.0)


def template(spec: WorldModelSpec, reward: RewardConfig) -> CausalWorldModel:
    """An unfitted [`CausalWorldModel`][crl_sb3.world_model.session_head.CausalWorldModel] to refit:
    ``spec``'s settings (a model's graph, ``alpha``, ``min_count``) with the env's ``reward`` and
    the uniform GiveChoice fallback until the agent has seen a GiveChoice outcome."""
    if isinstance(spec, CausalWorldModel):
        graph: CausalGraph | Mapping[str, Sequence[str]] | str = spec.graph
        alpha, min_count = spec.alpha, spec.min_count
    else:
        graph, alpha, min_count = spec, 1.0, 5
    model = CausalWorldModel(graph, alpha=alpha, min_count=min_count, reward=reward,
                             give_choice_fallback=UNIFORM_GIVE_CHOICE)  # fmt: skip
    model._check_settings()
    model.parents_of()  # a bad graph fails now, not at the first refit
    return model


def give_choice_outcome(early_stop: bool, new_trigger: bool, done: bool) -> int:
    """The GiveChoice outcome a step shows (``STOP``, ``NEW_TRIGGER``, ``CONTINUE``), or -1 when it does not."""
    if early_stop:
        return STOP
    if new_trigger:
        return NEW_TRIGGER
    return -1 if done else CONTINUE


class DynaModel:
    """The counts of the agent's transitions, the model refit on them, and the planning updates.

    :param spec: the world model to refit (see [`template`][]).
    :param reward: the env's reward (the planning updates' rewards, the GiveChoice outcomes' readout).
    """

    def __init__(self, spec: WorldModelSpec, reward: RewardConfig) -> None:
        self.model = template(spec, reward)
        self.reward = reward
        self.rewards = reward.state_table()
        self.transitions = np.zeros((N_STATES, N_ROBOT_ACTIONS, N_STATES))
        self.forced_next = np.zeros((N_STATES, N_ROBOT_ACTIONS, N_STATES))  # of those, the rule fired next
        self.give_choice = np.zeros((N_STATES, 3))
        self.seen = np.zeros((N_STATES, N_ACTIONS), dtype=bool)
        self.pairs: list[tuple[int, int]] = []
        self.refits = 0

    def record(
        self, s: int, a: int, s1: int, early_stop: bool, new_trigger: bool, done: bool, fires_next: bool = False
    ) -> None:
        """Count one real step (``fires_next``: the rule forces the next action) and remember its (s, a) pair."""
        if a < N_ROBOT_ACTIONS:
            self.transitions[s, a, s1] += 1
            if fires_next and not done:
                self.forced_next[s, a, s1] += 1
        else:
            outcome = give_choice_outcome(early_stop, new_trigger, done)
            if outcome >= 0:
                self.give_choice[s, outcome] += 1
        if not self.seen[s, a]:
            self.seen[s, a] = True
            self.pairs.append((s, a))

    def refit(self) -> bool:
        """Refit the model on the counts so far (nothing before the first robot step); whether it refit."""
        if self.transitions.sum() == 0:
            return False
        with warnings.catch_warnings():  # backoff is routine while the counts are thin
            warnings.simplefilter("ignore", UserWarning)
            self.model.fit_counts(self.transitions, self.give_choice)
        self.refits += 1
        return True

    def plan(
        self, q: np.ndarray, k: int, alpha: float, gamma: float, rng: np.random.Generator, forced_bootstrap: bool = True
    ) -> int:
        """``k`` planning updates of the Q-table ``q`` (in place); how many it made (0 before the first refit).

        :param forced_bootstrap: bootstrap with ``Q(s', GiveChoice)`` in the share of steps after
            which the rule fired (QLearning's ``bootstrap="forced"``); ``False``: the max only.
        """
        if self.refits == 0 or not self.pairs or k <= 0:
            return 0
        P, G, R = self.model.transitions_, self.model.give_choice_, self.rewards
        lam_stop, delta = self.reward.lambda_stop, self.reward.delta
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(self.transitions > 0, self.forced_next / self.transitions, 0.0) if forced_bootstrap else None
        for u in rng.random(k).tolist():
            s, a = self.pairs[min(int(u * len(self.pairs)), len(self.pairs) - 1)]
            v = q[:, :N_ROBOT_ACTIONS].max(axis=1)
            if a < N_ROBOT_ACTIONS:
                boot = v if f is None else (1.0 - f[s, a]) * v + f[s, a] * q[:, GIVE_CHOICE]
                target = float(P[s, a] @ (R[:, a] + gamma * boot))
            else:  # stop (no bootstrap), new trigger (then the start state), continue
                target = (
                    G[s, STOP] * (R[s, GIVE_CHOICE] + lam_stop)
                    + G[s, NEW_TRIGGER] * (R[START_STATE, GIVE_CHOICE] + delta + gamma * v[START_STATE])
                    + G[s, CONTINUE] * (R[s, GIVE_CHOICE] + gamma * v[s])
                )
            q[s, a] += alpha * (target - q[s, a])
        return k
