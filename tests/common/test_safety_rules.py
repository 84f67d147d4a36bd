"""Safety rules of every form and action masks (issue 14 §2): combination, the router within the mask, audits."""

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

from crl_sb3 import CRLDQN, QLearning
from crl_sb3.common.routing import BRANCHES, Router
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE
from crl_sb3.envs.safety import EnvMaskRule, RuleSet, SafetyRule
from crl_sb3.envs.spaces import GIVE_CHOICE, Action

DP = int(Action.DifficultPrompt)


class NoTwoDifficultPrompts(SafetyRule):
    """The docs' ten-line clinician rule: never two DifficultPrompts in a row."""

    def reset(self, obs, info):
        self.last = None

    def update(self, obs, action, next_obs, info):
        self.last = action

    def action_mask(self, obs, info):
        mask = np.ones(7, dtype=bool)
        mask[DP] = self.last != DP
        return mask


class Mask(SafetyRule):
    """A fixed mask (and optionally a fixed forced action)."""

    def __init__(self, mask, forced=None):
        self.mask, self.forced = mask, forced

    def action_mask(self, obs, info):
        return self.mask

    def forced_action(self, obs, info):
        return self.forced


def constraints(rules, n_actions=4, n_free=None, obs=None):
    rs = RuleSet(rules, 1, n_actions, n_free)
    rs.start(np.zeros((1, 1)) if obs is None else obs, [{}])
    forced, allowed = rs.constraints()
    return int(forced[0]), allowed[0]


def test_masks_intersect_and_a_forced_action_wins():
    forced, allowed = constraints([Mask([1, 1, 0, 1]), Mask([True, False, True, True])])
    assert forced == -1 and allowed.tolist() == [True, False, False, True]
    forced, allowed = constraints([Mask([1, 1, 0, 1]), Mask(None, forced=3)])
    assert forced == 3 and allowed.tolist() == [False, False, False, True]
    # a mask that leaves one action forces it (sb3-contrib's semantics)
    assert constraints([Mask([0, 0, 1, 0])])[0] == 2


@pytest.mark.parametrize(
    ("rules", "message"),
    [
        ([Mask(None, forced=1), Mask(None, forced=2)], "Mask forces action 1, Mask forces action 2"),
        ([Mask([1, 0, 1, 1]), Mask(None, forced=1)], "forces action 1, which another rule masks"),
        ([Mask([1, 1, 0, 0]), Mask([0, 0, 1, 1])], r"no action is allowed at observation \[0\.0\]"),
        ([Mask([0, 0, 0, 0])], "no action is allowed"),
        ([Mask([1, 1, 1])], r"mask of shape \(3,\); expected \(4,\)"),
        ([Mask(np.array([0.0, 1.0, 1.0, 1.0]))], "mask of dtype float64"),
        ([Mask(np.array([0, 2, 1, 1]))], "values other than 0/1"),
        ([Mask(None, forced=7)], r"forced action 7, outside the action space \[0, 4\)"),
        ([Mask(None, forced="up")], "a forced action must be an integer"),
    ],
)
def test_conflicts_and_malformed_masks_are_clear_errors(rules, message):
    with pytest.raises(ValueError, match=message):
        constraints(rules)


def test_rule_of_the_wrong_type_is_refused():
    with pytest.raises(TypeError, match=r"rule must be a GiveChoiceRule, a crl_sb3\.SafetyRule"):
        RuleSet([lambda obs: True], 1, 4)
    with pytest.raises(TypeError, match="rule must be"):
        QLearning("TabularPolicy", gym.make("Taxi-v4"), rule="mask")


def test_a_rule_that_masks_the_forced_give_choice_is_a_conflict():
    rs = RuleSet([DEFAULT_RULE, Mask(np.array([1] * 6 + [0]), forced=2)], 1, 7, 6)
    rs.start(np.array([0]), [{}])
    rs.tracker.neg[:] = 2  # the GiveChoice rule fires now
    with pytest.raises(ValueError, match="GiveChoiceRule forces action 6, another rule forces action 2"):
        rs.constraints()


def test_router_learner_prior_and_random_branches_stay_within_the_mask():
    n = 20_000
    masks = np.zeros((n, 6), dtype=bool)
    masks[:, [1, 4]] = True  # only actions 1 and 4 allowed
    states = np.zeros(n, dtype=np.int64)
    # random branch only: uniform over the allowed actions
    router = Router(WeightSchedule.static(0.0, 0.0), None, seed=0, n_free=6)
    actions, branches = router.route(np.zeros(n, dtype=np.int64), states, np.full(n, -1), 0.0, masks=masks)
    assert set(actions.tolist()) == {1, 4} and (branches == BRANCHES.index("random")).all()
    share = (actions == 1).mean()
    assert abs(share - 0.5) < 4 * np.sqrt(0.25 / n)  # within 4 standard errors of uniform
    # prior branch: a masked suggestion is counted and the learner's (allowed) action taken
    prior = np.full(18, 2)
    prior[0] = 1
    router = Router(WeightSchedule.static(0.0, 1.0), prior, seed=0, n_free=6)
    learner = np.full(4, 4)
    s = np.array([0, 1, 0, 1])
    actions, branches = router.route(learner, s, np.full(4, -1), 0.0, masks=masks[:4])
    assert actions.tolist() == [1, 4, 1, 4]
    assert [BRANCHES[b] for b in branches] == ["dag", "prior_masked", "dag", "prior_masked"]


def test_the_learners_greedy_action_is_the_best_allowed_one():
    model = QLearning("TabularPolicy", gym.make("Taxi-v4"), seed=0)
    model.q_table[0] = [5, 9, 1, 0, 3, 2]
    mask = np.array([[1, 0, 1, 1, 1, 0]], dtype=bool)
    assert model.learner_actions(np.array([0]))[0] == 1
    assert model.learner_actions(np.array([0]), mask)[0] == 0
    # predict takes the env's mask (sb3-contrib's convention); one allowed action is forced
    assert model.predict(0, action_masks=mask[0])[0] == 0
    assert model.predict(0, action_masks=np.eye(6, dtype=bool)[5])[0] == 5
    with pytest.raises(ValueError, match=r"mask of shape \(5,\)"):
        model.predict(0, action_masks=np.ones(5, dtype=bool))
    with pytest.raises(ValueError, match="no action is allowed at observation 0"):
        model.predict(0, action_masks=np.zeros(6, dtype=bool))


def test_taxi_with_its_own_mask_never_executes_a_masked_action():
    env = gym.make("Taxi-v4")
    model = QLearning("TabularPolicy", env, method="crl_dynamic", prior=np.full(500, 1), seed=0)
    assert model.crl_rule == EnvMaskRule()  # "auto" on an env that is not the RT env
    model.learn(3000)
    rb = model.replay_buffer
    obs, acts = rb.observations[: rb.pos].reshape(-1).astype(int), rb.actions[: rb.pos].reshape(-1).astype(int)
    assert not any(not env.unwrapped.action_mask(s)[a] for s, a in zip(obs, acts))
    counts = model._crl_router.counts
    # "south" everywhere: masked at the walls, so some suggestions were refused and counted
    assert counts[BRANCHES.index("prior_masked")] > 0 and counts[BRANCHES.index("dag")] > 0
    # without the rule the same run executes masked actions (the mask is what keeps it safe)
    free = QLearning("TabularPolicy", env, method="crl_dynamic", prior=np.full(500, 1), seed=0, rule=None)
    free.learn(3000)
    rb = free.replay_buffer
    obs, acts = rb.observations[: rb.pos].reshape(-1).astype(int), rb.actions[: rb.pos].reshape(-1).astype(int)
    assert sum(not env.unwrapped.action_mask(s)[a] for s, a in zip(obs, acts)) > 100


@pytest.mark.parametrize("algo", ["qlearning", "dqn"])
def test_a_clinicians_rule_combined_with_give_choice_is_never_violated(algo):
    env = gym.make("ReminiscenceTherapy-v0")
    rule = [DEFAULT_RULE, NoTwoDifficultPrompts()]
    schedule = WeightSchedule.static(0.0, 0.0)  # all random: DifficultPrompt is drawn often
    if algo == "qlearning":
        model = QLearning("TabularPolicy", env, schedule=schedule, rule=rule, seed=0)
    else:
        model = CRLDQN("MlpPolicy", env, schedule=schedule, rule=rule, seed=0, learning_starts=50)
    model.learn(3000)
    rb = model.replay_buffer
    acts = rb.actions[: rb.pos, 0, 0].astype(int).tolist()
    dones = rb.dones[: rb.pos, 0].astype(bool).tolist()
    repeats = sum(a == b == DP and not d for a, b, d in zip(acts, acts[1:], dones))
    assert repeats == 0
    assert acts.count(DP) > 300 and acts.count(GIVE_CHOICE) > 0  # both rules were exercised
    # the GiveChoice rule still fires exactly as before: forced GiveChoice was executed
    assert model._crl_router.counts[BRANCHES.index("safety")] == acts.count(GIVE_CHOICE)


def test_predict_carries_a_users_rule_in_its_state():
    env = gym.make("ReminiscenceTherapy-v0")
    model = QLearning("TabularPolicy", env, rule=[DEFAULT_RULE, NoTwoDifficultPrompts()], seed=0)
    model.q_table[:, DP] = 10.0  # the learner would always pick DifficultPrompt
    obs, _ = env.reset(seed=0)
    state, done, actions, ends = None, False, [], []
    for _ in range(200):
        action, state = model.predict(obs, state=state, episode_start=np.array([done]))
        actions.append(int(action))
        obs, _, term, trunc, _ = env.step(int(action))
        done = term or trunc
        ends.append(done)
        if done:
            obs, _ = env.reset()
    # within a session (a new one starts the rule afresh)
    assert not any(a == b == DP and not end for a, b, end in zip(actions, actions[1:], ends))
    assert actions.count(DP) > 40


def test_masked_routing_is_reproducible():
    def run():
        m = QLearning("TabularPolicy", gym.make("Taxi-v4"), method="crl_static", prior=np.full(500, 0), seed=3)
        m.learn(1500)
        return m.replay_buffer.actions[:1500, 0, 0].copy(), m.q_table.copy()

    (a1, q1), (a2, q2) = run(), run()
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(q1, q2)


def test_a_give_choice_rule_on_another_env_is_refused():
    with pytest.raises(ValueError, match="GiveChoiceRule is defined on ReminiscenceTherapy-v0's 18 states"):
        QLearning("TabularPolicy", gym.make("Taxi-v4"), rule=DEFAULT_RULE)


def test_uniform_random_branch_over_taxi_masks():
    # the random branch within Taxi's masks: chi-square against uniform over each mask's allowed actions
    env = gym.make("Taxi-v4")
    model = QLearning("TabularPolicy", env, schedule=WeightSchedule.static(0.0, 0.0), seed=0)
    model.learn(4000)
    rb = model.replay_buffer
    obs, acts = rb.observations[: rb.pos].reshape(-1).astype(int), rb.actions[: rb.pos].reshape(-1).astype(int)
    rank = []  # each action's rank among its state's allowed actions, and how many were allowed
    for s, a in zip(obs, acts):
        allowed = np.flatnonzero(env.unwrapped.action_mask(s)).tolist()
        rank.append((len(allowed), allowed.index(a)))
    for k in {k for k, _ in rank}:
        ranks = [r for kk, r in rank if kk == k]
        if len(ranks) < 200:
            continue
        observed = np.bincount(ranks, minlength=k)
        assert stats.chisquare(observed).pvalue > 1e-3
