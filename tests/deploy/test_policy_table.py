"""PolicyTable: constructors, reachability, the JSON file and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import crl_sb3  # noqa: F401  (registers the env)
from crl_sb3.deploy.policy_table import POLICY_TABLE_SCHEMA, ROBOT_ACTIONS, PolicyTable, reachable_states
from crl_sb3.envs.patient import PatientModel, make_patient
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.spaces import N_STATES, START_STATE, STATE_C, STATE_E, STATE_LABELS, state_index

ENV_ID = "crl_sb3:ReminiscenceTherapy-v0"
POLICY = [5, 5, 0, 4, 0, 1, 5, 0, 1, 1, 0, 0, 5, 5, 4, 4, 2, 3]


def _matrix_power_reach(
    model: PatientModel, policy: np.ndarray, rule_states: np.ndarray, tol: float = 1e-12
) -> np.ndarray:
    """Independent check: states with positive mass in sum_k M^k e_start, where M is the policy's
    transition matrix plus GiveChoice's outcomes (stay / back to start) where the rule can fire."""
    m = model.transitions[np.arange(N_STATES), policy] > tol
    m = m.astype(float)
    for s in np.flatnonzero(rule_states):
        m[s, s] = 1.0
        m[s, START_STATE] = 1.0
    reach = np.zeros(N_STATES)
    reach[START_STATE] = 1.0
    power = reach.copy()
    for _ in range(N_STATES):
        power = (power @ m > 0).astype(float)
        reach = np.maximum(reach, power)
    return reach > 0


def _sparse_patient() -> PatientModel:
    """Every action keeps the state except where given: a chain START -> RR_Neu_No / IR_Neu_No -> ..."""
    p = np.zeros((N_STATES, 6, N_STATES))
    p[np.arange(N_STATES), :, np.arange(N_STATES)] = 1.0
    start, rr_neu, ir_neu, rr_pos, nr_neg = (
        state_index(x) for x in ("NR_Neu_No", "RR_Neu_No", "IR_Neu_No", "RR_Pos_No", "NR_Neg_No")
    )
    # EasyPrompt at the start: RR_Neu_No or IR_Neu_No; DifficultPrompt would lead elsewhere
    p[start, 0] = 0.0
    p[start, 0, rr_neu] = p[start, 0, ir_neu] = 0.5
    p[start, 2] = 0.0
    p[start, 2, state_index("IR_Pos_Yes")] = 1.0
    p[rr_neu, 1] = 0.0
    p[rr_neu, 1, rr_pos] = 1.0
    p[ir_neu, 5] = 0.0
    p[ir_neu, 5, nr_neg] = 1.0
    choice = np.tile([0.2, 0.3, 0.5], (N_STATES, 1))
    return PatientModel(p, choice, name="sparse")


def _sparse_policy() -> np.ndarray:
    policy = np.zeros(N_STATES, dtype=np.int64)
    policy[state_index("RR_Neu_No")] = 1
    policy[state_index("IR_Neu_No")] = 5
    return policy


# -- constructors --------------------------------------------------------------------------------


def test_from_actions_names_indices_and_mapping_agree() -> None:
    by_index = PolicyTable.from_actions(POLICY)
    by_name = PolicyTable.from_actions([ROBOT_ACTIONS[a] for a in POLICY])
    by_map = PolicyTable.from_actions({label: ROBOT_ACTIONS[a] for label, a in zip(STATE_LABELS, POLICY)})
    assert by_index == by_name == by_map
    assert list(by_index.actions) == list(STATE_LABELS)
    assert by_index.action("NR_Neg_No") == "Comfort" == by_index.action(0)
    assert by_index.action_index("RR_Pos_No") == 2
    np.testing.assert_array_equal(by_index.as_array(), POLICY)
    # the default persona gives every transition a positive probability: everything is reachable
    assert by_index.unreachable_states == ()


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (POLICY[:17], "one action per state"),
        ([*POLICY[:17], 6], "not a robot action"),
        ([*POLICY[:17], "GiveChoice"], "safety rule"),
        ([*POLICY[:17], "Smile"], "unknown robot action"),
        ([*POLICY[:17], 1.5], "name or an index"),
        ([*POLICY[:17], True], "name or an index"),
    ],
)
def test_from_actions_rejects_bad_actions(actions: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PolicyTable.from_actions(actions)


def test_from_q_table_is_greedy_over_robot_actions() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(N_STATES, 7))
    q[:, 6] = 100.0  # GiveChoice's column is the rule's: never chosen
    table = PolicyTable.from_q_table(q, method="rl")
    np.testing.assert_array_equal(table.as_array(), q[:, :6].argmax(axis=1))
    assert (table.source, table.method) == ("q_table", "rl")
    assert PolicyTable.from_q_table(q[:, :6]) == PolicyTable.from_q_table(q)
    with pytest.raises(ValueError, match="shape"):
        PolicyTable.from_q_table(q[:5])
    q[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        PolicyTable.from_q_table(q)


def test_table_is_a_copy_and_validates_directly() -> None:
    actions = {label: "EasyPrompt" for label in STATE_LABELS}
    reachable = {label: True for label in STATE_LABELS}
    table = PolicyTable(actions, reachable)
    actions["NR_Neg_No"] = "Comfort"
    assert table.action("NR_Neg_No") == "EasyPrompt"
    with pytest.raises(ValueError, match="unknown state label"):
        table.action("NR_Happy_No")
    with pytest.raises(ValueError, match="true or false"):
        PolicyTable(actions, {**reachable, "NR_Neg_No": 1})  # type: ignore[dict-item]


def test_from_trained_qlearning_and_its_zip(tmp_path: Path) -> None:
    from crl_sb3.qlearning import QLearning

    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="crl_static", prior=POLICY, seed=3)
    model.learn(600)
    table = PolicyTable.from_model(model)
    np.testing.assert_array_equal(table.as_array(), model.learner_actions(np.arange(N_STATES)))
    np.testing.assert_array_equal(table.as_array(), model.q_table[:, :6].argmax(axis=1))
    assert (table.source, table.method) == ("QLearning", "crl_static")
    model.save(tmp_path / "ql.zip")
    loaded = PolicyTable.load(tmp_path / "ql.zip")
    assert loaded.actions == table.actions and loaded.method == "crl_static"
    assert loaded.source == "QLearning:ql.zip"


def test_from_tiny_crldqn_factored_and_its_zip(tmp_path: Path) -> None:
    from crl_sb3.dqn import CRLDQN

    env = gym.make(ENV_ID, observation_mode="factored")
    model = CRLDQN(
        "MlpPolicy", env, learning_starts=16, batch_size=8, buffer_size=200, seed=1, policy_kwargs={"net_arch": [8]}
    )
    model.learn(40)
    obs = np.stack([[s // 6, (s % 6) // 2, s % 2] for s in range(N_STATES)])
    table = PolicyTable.from_model(model)
    np.testing.assert_array_equal(table.as_array(), model.learner_actions(obs))
    assert table.source == "CRLDQN"
    model.save(tmp_path / "dqn.zip")
    assert PolicyTable.load(tmp_path / "dqn.zip").actions == table.actions


def test_from_model_needs_learner_actions() -> None:
    with pytest.raises(TypeError, match="learner_actions"):
        PolicyTable.from_model(object())


# -- reachability ------------------------------------------------------------------------------


def test_unreachable_states_on_a_sparse_patient() -> None:
    patient, policy = _sparse_patient(), _sparse_policy()
    table = PolicyTable.from_actions(policy, patient=patient)
    expected = {"NR_Neu_No", "RR_Neu_No", "IR_Neu_No", "RR_Pos_No", "NR_Neg_No"}
    assert {label for label, r in table.reachable.items() if r} == expected
    assert "IR_Pos_Yes" not in expected  # DifficultPrompt's target: the policy never takes it
    rule_states = (STATE_E == -1) | (STATE_C == 1)
    np.testing.assert_array_equal(reachable_states(policy, patient), _matrix_power_reach(patient, policy, rule_states))
    # a different action at the start opens another branch
    policy2 = policy.copy()
    policy2[START_STATE] = 2
    assert PolicyTable.from_actions(policy2, patient=patient).reachable["IR_Pos_Yes"]


@pytest.mark.parametrize("seed", range(6))
def test_bfs_matches_matrix_powers_on_random_sparse_patients(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = np.zeros((N_STATES, 6, N_STATES))
    for s in range(N_STATES):
        for a in range(6):
            support = rng.choice(N_STATES, size=rng.integers(1, 3), replace=False)
            p[s, a, support] = rng.dirichlet(np.ones(len(support)))
    patient = PatientModel(p, np.tile([0.1, 0.2, 0.7], (N_STATES, 1)), name="random")
    policy = rng.integers(0, 6, size=N_STATES)
    rule_states = (STATE_E == -1) | (STATE_C == 1)
    # with "continue" possible, GiveChoice only returns to known states: plain graph reachability
    np.testing.assert_array_equal(reachable_states(policy, patient), _matrix_power_reach(patient, policy, rule_states))
    no_rule = np.zeros(N_STATES, dtype=bool)
    np.testing.assert_array_equal(
        reachable_states(policy, patient, rule=None), _matrix_power_reach(patient, policy, no_rule)
    )


def test_reachability_knows_when_the_rule_replaces_the_action() -> None:
    # START -> NR_Neg_No -> IR_Neg_No -> RR_Pos_No; arriving in IR_Neg_No after two Neg turns
    # forces GiveChoice, and with "continue" impossible the table's action there never runs
    p = np.zeros((N_STATES, 6, N_STATES))
    p[np.arange(N_STATES), :, np.arange(N_STATES)] = 1.0
    a, b, c = (state_index(x) for x in ("NR_Neg_No", "IR_Neg_No", "RR_Pos_No"))
    p[START_STATE, 0] = 0.0
    p[START_STATE, 0, a] = 1.0
    p[a, 0] = 0.0
    p[a, 0, b] = 1.0
    p[b, 0] = 0.0
    p[b, 0, c] = 1.0
    policy = np.zeros(N_STATES, dtype=np.int64)
    no_continue = PatientModel(p, np.tile([0.5, 0.5, 0.0], (N_STATES, 1)), name="no-continue")
    assert not reachable_states(policy, no_continue)[c]
    assert reachable_states(policy, no_continue, rule=None)[c]
    assert reachable_states(policy, no_continue, rule=GiveChoiceRule(k_neg=3))[c]
    with_continue = PatientModel(p, np.tile([0.2, 0.3, 0.5], (N_STATES, 1)), name="continue")
    assert reachable_states(policy, with_continue)[c]


def test_tolerance_treats_tiny_probabilities_as_impossible() -> None:
    model = make_patient("default")
    policy = np.zeros(N_STATES, dtype=np.int64)
    assert reachable_states(policy, model).all()
    # the default persona's smallest probability is ~1e-5: a coarse tolerance cuts branches
    assert not reachable_states(policy, model, tol=0.05).all()


# -- the file ------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path: Path) -> None:
    table = PolicyTable.from_actions(_sparse_policy(), patient=_sparse_patient(), source="unit", method="dag")
    path = table.save(tmp_path / "sub" / "table.json")
    doc = json.loads(path.read_text())
    assert doc["schema"] == POLICY_TABLE_SCHEMA == 1
    assert doc["reachable"]["IR_Pos_Yes"] is False
    loaded = PolicyTable.load(path)
    assert loaded == table
    assert loaded.unreachable_states == table.unreachable_states
    assert not list(tmp_path.glob("sub/.table*"))  # no temporary file left behind


def test_hand_written_file_without_reachable(tmp_path: Path) -> None:
    path = tmp_path / "hand.json"
    path.write_text(json.dumps({"schema": 1, "actions": {label: "Comfort" for label in STATE_LABELS}}))
    table = PolicyTable.load(path)
    assert set(table.actions.values()) == {"Comfort"}
    assert all(table.reachable.values())
    assert table.source == "file" and table.method is None


def _doc(**changes: object) -> dict:
    doc = PolicyTable.from_actions(POLICY).to_json_dict()
    doc.update(changes)
    return doc


def _actions(**changes: object) -> dict:
    return {**{label: "EasyPrompt" for label in STATE_LABELS}, **changes}


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{not json", "invalid JSON"),
        (json.dumps([1, 2]), "JSON object"),
        (json.dumps(_doc(schema=2)), "unsupported schema 2"),
        (json.dumps({k: v for k, v in _doc().items() if k != "schema"}), "unsupported schema None"),
        (json.dumps(_doc(schema=True)), "unsupported schema"),
        (json.dumps(_doc(kind="crl_sb3.causal_prior")), "kind"),
        (json.dumps({"schema": 1}), "missing 'actions'"),
        (json.dumps(_doc(actions=["EasyPrompt"] * 18)), "map each state label"),
        (json.dumps(_doc(actions=_actions(NR_Happy_No="Comfort"))), "unknown state label"),
        (json.dumps(_doc(actions={label: "Comfort" for label in STATE_LABELS[:-1]})), "missing state"),
        (json.dumps(_doc(actions=_actions(NR_Neg_No="Hug"))), "unknown robot action 'Hug'"),
        (json.dumps(_doc(actions=_actions(NR_Neg_No="GiveChoice"))), "safety rule"),
        (json.dumps(_doc(actions=_actions(NR_Neg_No=None))), "name or an index"),
        (json.dumps(_doc(reachable={**_doc()["reachable"], "NR_Neg_No": "yes"})), "true or false"),
        (json.dumps(_doc(reachable={"NR_Neg_No": True})), "missing state"),
        (json.dumps(_doc(source=3)), "source must be a string"),
        (json.dumps(_doc(method=["rl"])), "method"),
    ],
)
def test_malformed_files_raise_value_error(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=match) as err:
        PolicyTable.load(path)
    assert str(path) in str(err.value)


def test_zip_that_is_not_a_model(tmp_path: Path) -> None:
    import zipfile

    path = tmp_path / "other.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="not a saved Stable-Baselines3 model"):
        PolicyTable.load(path)
