"""Exact computations on the session's augmented state.

The 18-state observation is not the whole state of a session: the round cap, the trigger
count and the GiveChoice streaks matter too. [`SessionModel`][] works on the augmented
state ``(triggers used, Neg streak, confusion streak, s)`` round by round, from the same
compiled arrays as the Gymnasium env, and gives

* [`SessionModel.evaluate`][]: exact forward propagation of a policy (expected return and
  length, stop and goal probabilities, the state-visitation distribution);
* [`SessionModel.optimal`][]: the optimal policy and its value by dynamic programming.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, PatientModel
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, IS_CONFUSED, IS_NEG, GiveChoiceRule
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, START_STATE, validate_action


@dataclass(frozen=True)
class SessionRules:
    """How a session is run around the patient model.

    :param n_triggers: memory triggers (pictures) available; the first is shown at reset.
    :param max_rounds: the round cap (one round per action, GiveChoice included).
    :param rule: the GiveChoice safety rule, or ``None`` for no rule.
    """

    n_triggers: int = 15
    max_rounds: int = 50
    rule: GiveChoiceRule | None = DEFAULT_RULE

    def __post_init__(self) -> None:
        for name in ("n_triggers", "max_rounds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.rule is not None and not isinstance(self.rule, GiveChoiceRule):
            raise TypeError(f"rule must be a GiveChoiceRule or None, got {self.rule!r}")


@dataclass
class Evaluation:
    """Exact statistics of a policy over one session from the start state.

    :param expected_return: E[sum of rewards] (undiscounted).
    :param expected_length: E[number of rounds].
    :param p_stop: probability that the patient stops the session.
    :param p_goal: probability that the session completes (cap or all triggers).
    :param visits: expected visits per state at decision time, shape ``(18,)``.
    :param unforced_visits: expected visits where the action was not forced by the rule.
    :param forced_rate: expected share of rounds on which the rule forced GiveChoice.
    :param alive: probability that round ``h`` is played, shape ``(max_rounds,)``.
    :param occupancy: with ``record=True``, the probability of each augmented state at the
        start of each round, shape ``(max_rounds, T, N, C, 18)``.
    """

    expected_return: float
    expected_length: float
    p_stop: float
    p_goal: float
    visits: np.ndarray
    unforced_visits: np.ndarray
    forced_rate: float
    alive: np.ndarray
    occupancy: np.ndarray | None = None


@dataclass
class OptimalSolution:
    """Dynamic-programming solution.

    :param value: optimal expected return from the start of a session.
    :param policy: greedy action per ``(round index, triggers used - 1, neg, conf, s)``.
    :param q_start: Q-values of the first decision (start state, full session), shape ``(7,)``.
    """

    value: float
    policy: np.ndarray
    q_start: np.ndarray

    def action(self, round_index: int, triggers_used: int, neg: int, conf: int, state: int) -> int:
        """The optimal action for an env's current situation (``info`` fields)."""
        n = min(neg, self.policy.shape[2] - 1)
        c = min(conf, self.policy.shape[3] - 1)
        return int(self.policy[round_index, triggers_used - 1, n, c, state])


class SessionModel:
    """The augmented-state model of a session.

    :param patient: the compiled patient.
    :param reward: the reward terms.
    :param rules: the session rules.
    """

    def __init__(
        self,
        patient: PatientModel,
        reward: RewardConfig | Mapping[str, float] | None = None,
        rules: SessionRules | None = None,
    ) -> None:
        self.patient = patient
        self.reward = RewardConfig.from_any(reward)
        self.rules = rules or SessionRules()
        self.kernel = patient.kernel()  # (s, a, s')
        self.table = self.reward.state_table()  # (s', a)
        rule = self.rules.rule
        # Streak dimensions: 0..k when the rule is on (k = forced); a single 0 when it is off.
        self.kn = rule.k_neg if rule is not None and rule.k_neg is not None else 0
        self.kc = rule.k_conf if rule is not None and rule.k_conf is not None else 0
        n_dim, c_dim = self.kn + 1, self.kc + 1
        neg, conf = IS_NEG, IS_CONFUSED  # the rule's conditions
        # next streak index after a robot action landing in s'
        self.next_n = np.where(neg[None, :], np.minimum(np.arange(n_dim)[:, None] + 1, self.kn), 0)
        self.next_c = np.where(conf[None, :], np.minimum(np.arange(c_dim)[:, None] + 1, self.kc), 0)
        forced = np.zeros((n_dim, c_dim), dtype=bool)
        if self.kn:
            forced[self.kn, :] = True
        if self.kc:
            forced[:, self.kc] = True
        self.forced = forced
        self.shape = (self.rules.n_triggers, n_dim, c_dim, N_STATES)
        # (n, c, s') -> (next_n, next_c, s') as a 0/1 matrix, for a fast scatter in evaluate()
        size = n_dim * c_dim * N_STATES
        self._streak_map = np.zeros((size, size))
        for n in range(n_dim):
            for c in range(c_dim):
                for sp in range(N_STATES):
                    src = (n * c_dim + c) * N_STATES + sp
                    dst = (self.next_n[n, sp] * c_dim + self.next_c[c, sp]) * N_STATES + sp
                    self._streak_map[src, dst] = 1.0
        # expected immediate reward of a robot action (no events): R[s, a]
        self.robot_reward = np.einsum("sap,pa->sa", self.kernel[:, :N_ROBOT_ACTIONS], self.table[:, :N_ROBOT_ACTIONS])
        self._robot_reward_flat = self.robot_reward.reshape(-1)
        self._robot_kernel_flat = self.kernel[:, :N_ROBOT_ACTIONS].reshape(N_STATES * N_ROBOT_ACTIONS, N_STATES)
        self._robot_kernel_t = np.ascontiguousarray(self._robot_kernel_flat.T)  # (p, s*a)

    # -- helpers -------------------------------------------------------------------------
    def _policy_rounds(self, policy: np.ndarray) -> np.ndarray:
        """Validate a policy and apply the rule: ``(H or 1, T or 1, N, C, 18, 7)``."""
        policy = np.asarray(policy, dtype=float)
        if policy.ndim not in (2, 6) or policy.shape[-2:] != (N_STATES, N_ACTIONS):
            raise ValueError(f"policy must have shape (18, 7) or (H, T, N, C, 18, 7), got {policy.shape}")
        if not np.all(np.isfinite(policy)) or np.any(policy < 0) or np.any(np.abs(policy.sum(axis=-1) - 1) > 1e-9):
            raise ValueError("policy rows must be probability distributions over the 7 actions")
        if policy.ndim == 2:
            full = np.broadcast_to(policy, (1, 1, *self.shape[1:], N_ACTIONS)).copy()
        else:
            expected = (self.rules.max_rounds, *self.shape, N_ACTIONS)
            if policy.shape != expected:
                raise ValueError(f"a full policy must have shape {expected}, got {policy.shape}")
            full = policy.copy()
        full[:, :, self.forced] = np.eye(N_ACTIONS)[GIVE_CHOICE]
        return full

    def _advance(self, mass: np.ndarray) -> np.ndarray:
        """Move mass ``(T, N, C, s')`` that just landed in s' to its new streak indices."""
        T = mass.shape[0]
        return (mass.reshape(T, -1) @ self._streak_map).reshape(mass.shape)

    # -- exact evaluation ----------------------------------------------------------------
    def evaluate(self, policy: np.ndarray, record: bool = False) -> Evaluation:
        """Forward-propagate a policy through a whole session.

        :param policy: action probabilities of shape ``(18, 7)`` (stationary in the
            observation) or ``(H, T, N, C, 18, 7)`` (indexed by round from the start,
            triggers used - 1, streaks, state). The safety rule, if on, overrides it.
        :param record: keep the per-round occupancy of the augmented states.
        """
        pi = self._policy_rounds(policy)
        r = self.reward
        mu = np.zeros(self.shape)
        mu[0, 0, 0, START_STATE] = 1.0
        ret = p_stop = p_goal = 0.0
        visits = np.zeros(N_STATES)
        unforced = np.zeros(N_STATES)
        forced_total = 0.0
        alive = np.zeros(self.rules.max_rounds)
        occupancy = np.zeros((self.rules.max_rounds, *self.shape)) if record else None
        gc = self.patient.give_choice
        for h in range(self.rules.max_rounds):
            last = h == self.rules.max_rounds - 1
            alive[h] = mu.sum()
            if occupancy is not None:
                occupancy[h] = mu
            visits += mu.sum(axis=(0, 1, 2))
            free = mu * (~self.forced)[None, :, :, None]
            unforced += free.sum(axis=(0, 1, 2))
            forced_total += (mu - free).sum()
            m = mu[..., None] * pi[min(h, len(pi) - 1)]  # (T, N, C, s, a)
            new_mu = np.zeros(self.shape)
            # robot actions 0-5
            robot = m[..., :N_ROBOT_ACTIONS]
            flat = robot.reshape(-1, N_STATES * N_ROBOT_ACTIONS)
            ret += float(flat.sum(axis=0) @ self._robot_reward_flat)
            landed = (flat @ self._robot_kernel_flat).reshape(self.shape)
            new_mu += self._advance(landed)
            # GiveChoice: streaks reset
            m6 = m[..., GIVE_CHOICE].sum(axis=(1, 2))  # (T, s)
            stay_r = self.table[:, GIVE_CHOICE]
            p_stop += float((m6 * gc[:, STOP]).sum())
            ret += float((m6 * gc[:, STOP] * (stay_r + r.lambda_stop)).sum())
            ret += float((m6 * gc[:, CONTINUE] * stay_r).sum())
            new_mu[:, 0, 0, :] += m6 * gc[:, CONTINUE]
            new_req = m6 * gc[:, NEW_TRIGGER]
            ret += float(new_req[:-1].sum() * (self.table[START_STATE, GIVE_CHOICE] + r.delta))
            new_mu[1:, 0, 0, START_STATE] += new_req[:-1].sum(axis=1)
            # asking for a new trigger after the last one completes the session
            ret += float((new_req[-1] * (stay_r + r.lambda_goal)).sum())
            p_goal += float(new_req[-1].sum())
            if last:
                done = new_mu.sum()
                ret += done * r.lambda_goal
                p_goal += done
                new_mu[:] = 0.0
            mu = new_mu
        return Evaluation(
            expected_return=ret,
            expected_length=float(alive.sum()),
            p_stop=p_stop,
            p_goal=p_goal,
            visits=visits,
            unforced_visits=unforced,
            forced_rate=forced_total / float(alive.sum()),
            alive=alive,
            occupancy=occupancy,
        )

    # -- dynamic programming -------------------------------------------------------------
    def optimal(self, actions: tuple[int, ...] = tuple(range(N_ACTIONS))) -> OptimalSolution:
        """Optimal policy (maximal expected undiscounted return) by backward induction.

        :param actions: the actions the policy may choose where the rule does not force
            GiveChoice (all seven by default).
        """
        chosen = [validate_action(a) for a in actions]
        if not chosen:
            raise ValueError("optimal() needs at least one allowed action")
        r = self.reward
        H, T = self.rules.max_rounds, self.rules.n_triggers
        gc = self.patient.give_choice
        allowed = np.full(N_ACTIONS, -np.inf)
        allowed[chosen] = 0.0
        policy: np.ndarray = np.zeros((H, *self.shape), dtype=np.int8)
        s_idx = np.arange(N_STATES)
        stay_r = self.table[:, GIVE_CHOICE]
        v_next: np.ndarray = np.full(self.shape, r.lambda_goal)  # after the last round: the goal bonus
        q = np.zeros((*self.shape, N_ACTIONS))
        for h in range(H):  # h + 1 rounds left
            # robot actions: continuation indexed by the streaks reached in s'
            w = v_next[:, self.next_n[:, None, :], self.next_c[None, :, :], s_idx]  # (T, N, C, s')
            # q[..., s, a] = sum_p K[s, a, p] * (table[p, a] + w[..., p])
            cont_robot = w.reshape(-1, N_STATES) @ self._robot_kernel_t  # (TNC, s*a)
            q[..., :N_ROBOT_ACTIONS] = (cont_robot + self._robot_reward_flat).reshape(*self.shape, N_ROBOT_ACTIONS)
            # GiveChoice
            cont = v_next[:, 0, 0, :]  # (T, s)
            new = np.empty((T, N_STATES))
            new[:-1] = (self.table[START_STATE, GIVE_CHOICE] + r.delta + v_next[1:, 0, 0, START_STATE])[:, None]
            new[-1] = stay_r + r.lambda_goal
            q6 = gc[:, STOP] * (stay_r + r.lambda_stop) + gc[:, NEW_TRIGGER] * new + gc[:, CONTINUE] * (stay_r + cont)
            q[..., GIVE_CHOICE] = q6[:, None, None, :]
            scored = q + allowed
            best = np.argmax(scored, axis=-1)
            best[:, self.forced] = GIVE_CHOICE
            policy[H - 1 - h] = best  # stored by round index from the start
            v_next = np.take_along_axis(q, best[..., None], axis=-1)[..., 0]
        return OptimalSolution(
            value=float(v_next[0, 0, 0, START_STATE]),
            policy=policy,
            q_start=q[0, 0, 0, START_STATE].copy(),
        )

    def policy_array(self, solution: OptimalSolution) -> np.ndarray:
        """A DP policy as one-hot probabilities ``(H, T, N, C, 18, 7)`` indexed from round 0."""
        return np.eye(N_ACTIONS)[solution.policy]
