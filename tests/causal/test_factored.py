"""The causal pipeline on factored envs: Gymnasium's Taxi, and the RT env through the same path."""

import json

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium import spaces

from crl_sb3.causal import (
    DatasetError,
    FactorSpec,
    FactorSpecError,
    collect_factored_transitions,
    collect_transitions,
    discover_lingam,
    discover_pc,
    estimate_cate,
    estimate_factored_cate,
    rt_factors,
    validate_factored_dataset,
)
from crl_sb3.causal.dataset import COLUMNS
from crl_sb3.causal.factored import TAXI_ACTIONS, TAXI_FACTORS, factored_state_index
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.safety import SafetyRule
from crl_sb3.envs.spaces import STATE_LABELS
from crl_sb3.priors.causal_prior import CausalPrior, CausalPriorError
from crl_sb3.priors.discover import FactoredDiscovery, discover_prior

TAXI = "Taxi-v4" if "Taxi-v4" in gym.envs.registry else "Taxi-v3"
DECODE = gym.make(TAXI).unwrapped.decode
STEPS = 6000
MIN_COUNT = 3  # Taxi is deterministic: three rows give a cell's exact mean
SOUTH, NORTH, EAST, WEST, PICKUP, DROPOFF = range(6)


@pytest.fixture(scope="module")
def taxi():
    return gym.make(TAXI)


@pytest.fixture(scope="module")
def spec(taxi):
    return FactorSpec.for_env(taxi)


@pytest.fixture(scope="module")
def data(taxi, spec):
    return collect_factored_transitions(taxi, spec, STEPS, seed=0)


@pytest.fixture(scope="module")
def pc_graph(data, spec):
    return discover_pc(data, factors=spec)


@pytest.fixture(scope="module")
def cate(data, spec, pc_graph):
    return estimate_factored_cate(data, spec, pc_graph, min_count=MIN_COUNT)


@pytest.fixture(scope="module")
def prior(cate):
    return CausalPrior.from_cate(cate, {"seed": 0})


def env_masks(taxi):
    """The env's own mask of every state, ``(500, 6)`` booleans."""
    return np.array([taxi.unwrapped.action_mask(s) for s in range(500)], dtype=bool)


def delivery_states(taxi):
    """The states where dropping off delivers: the passenger in the taxi, the taxi at the destination."""
    locs = taxi.unwrapped.locs
    return {taxi.unwrapped.encode(*locs[d], 4, d) for d in range(4)}


# -- the spec ----------------------------------------------------------------------------------


def test_taxi_spec_decodes_as_the_env(taxi, spec):
    assert (spec.names, spec.sizes, spec.action_names) == (TAXI_FACTORS, (5, 5, 5, 4), TAXI_ACTIONS)
    assert spec.n_states == 500 and spec.n_actions == 6
    values = spec.state_values(np.arange(500))
    assert [tuple(v) for v in values] == [taxi.unwrapped.decode(s) for s in range(500)]
    np.testing.assert_array_equal(spec.state_index(values), np.arange(500))
    assert spec.state_labels[499] == "taxi_row=4,taxi_col=4,passenger_location=4,destination=3"
    assert spec.tiers["taxi_row_t"] == 0 and spec.tiers["A_t"] == 1
    assert spec.tiers["destination_t1"] == 2 and spec.tiers["Reward"] == 3


def test_the_rt_spec_labels_its_states_as_the_env():
    assert rt_factors().state_labels == STATE_LABELS
    assert rt_factors("factored").state_labels == STATE_LABELS  # [RP, E + 1, C] decodes to the same labels


# -- collection --------------------------------------------------------------------------------


def test_collection_follows_the_schema(data, spec):
    factor_t = [f"{n}_t" for n in TAXI_FACTORS]
    factor_t1 = [f"{n}_t1" for n in TAXI_FACTORS]
    expected = [*factor_t, "A_t", *factor_t1, "A_t1", "Reward", "episode", "step", "forced", "allowed"]
    assert list(data.columns) == expected and len(data) == STEPS
    assert all(data[c].dtype == np.int64 for c in [*factor_t, "A_t", *factor_t1, "episode", "step", "allowed"])
    assert data["A_t1"].dtype == "Int64" and data["Reward"].dtype == float and data["forced"].dtype == bool
    pd.testing.assert_frame_equal(validate_factored_dataset(data, spec), data)
    # the next state of a row is the state of the next row within an episode
    same = data["episode"].to_numpy()[1:] == data["episode"].to_numpy()[:-1]
    s, s1 = factored_state_index(data, spec), factored_state_index(data, spec, "t1")
    np.testing.assert_array_equal(s1[:-1][same], s[1:][same])


def test_collection_respects_the_env_mask(taxi, data, spec):
    masks = env_masks(taxi)
    s = factored_state_index(data, spec)
    a = data["A_t"].to_numpy()
    assert masks[s, a].all()  # no masked action was ever executed
    bits = (masks.astype(np.int64) << np.arange(6)).sum(axis=1)
    free = ~data["forced"].to_numpy()
    np.testing.assert_array_equal(data["allowed"].to_numpy()[free], bits[s[free]])
    # a state whose mask leaves one action forces it (sb3-contrib's semantics)
    assert (masks[s[~free]].sum(axis=1) == 1).all() and (masks[s[free]].sum(axis=1) > 1).all()
    assert set(data["Reward"]) <= {-1.0, 20.0}  # masked pickups and drop-offs would cost -10


def test_without_the_env_mask_every_action_is_drawn(taxi):
    df = collect_factored_transitions(taxi, None, 1500, seed=1, env_mask=False)
    assert (df["allowed"] == 0b111111).all() and not df["forced"].any()
    assert (df["Reward"] == -10).any()  # illegal pickups and drop-offs happen
    graph = discover_pc(df, factors=FactorSpec.for_env(taxi))
    assert graph.info["randomized"] and graph.parents("A_t") == []


def test_collection_is_seeded(taxi):
    a = collect_factored_transitions(TAXI, None, 400, seed=3)  # by id
    b = collect_factored_transitions(taxi, None, 400, seed=3)
    c = collect_factored_transitions(taxi, None, 400, seed=4)
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)


class NoWest(SafetyRule):
    def action_mask(self, obs, info):
        return np.arange(6) != WEST


class SouthFromTheTopRow(SafetyRule):
    def forced_action(self, obs, info):
        return SOUTH if int(obs) // 100 == 0 else None  # Taxi's index: ((row * 5 + col) * 5 + passenger) * 4 + dest


def test_user_rules_mask_and_force(taxi, spec):
    df = collect_factored_transitions(taxi, spec, 3000, seed=2, rule=[NoWest(), SouthFromTheTopRow()])
    assert (df["A_t"] != WEST).all() and not (df["allowed"] & (1 << WEST)).any()
    top = df["taxi_row_t"] == 0
    assert top.any() and df.loc[top, "forced"].all() and (df.loc[top, "A_t"] == SOUTH).all()
    assert (df.loc[top, "allowed"] == 1 << SOUTH).all()


class MaskMethod(gym.Wrapper):
    """An env with sb3-contrib's ``action_masks()``: Taxi's own mask without pickup."""

    def action_masks(self):
        mask = self.env.unwrapped.action_mask(self.env.unwrapped.s).astype(bool)
        mask[PICKUP] = False
        return mask


def test_an_action_masks_method_is_read_through_wrappers():
    env = gym.wrappers.RecordEpisodeStatistics(MaskMethod(gym.make(TAXI)))  # the method sits under a wrapper
    df = collect_factored_transitions(env, None, 1500, seed=0)
    assert (df["A_t"] != PICKUP).all() and not (df["allowed"] & (1 << PICKUP)).any()
    assert (df["passenger_location_t1"] != 4).all()  # so the passenger is never picked up


# -- discovery ---------------------------------------------------------------------------------

#: What Taxi's mechanics make plain in 6,000 rows: each factor persists, the moves move the taxi,
#: and the mask (which depends on where the taxi is) makes its position a cause of the action.
MECHANICS = {
    ("taxi_row_t", "taxi_row_t1"),
    ("taxi_col_t", "taxi_col_t1"),
    ("passenger_location_t", "passenger_location_t1"),
    ("destination_t", "destination_t1"),
    ("A_t", "taxi_row_t1"),
    ("A_t", "taxi_col_t1"),
}


def test_pc_on_taxi_respects_the_tiers_and_finds_the_mechanics(pc_graph, spec):
    assert pc_graph.nodes == spec.variables and not pc_graph.rejected
    assert all(spec.tiers[e.source] <= spec.tiers[e.target] for e in pc_graph.edges)  # no t+1 -> t
    assert set(pc_graph.directed()) >= MECHANICS, sorted(MECHANICS - set(pc_graph.directed()))
    assert not pc_graph.info["randomized"]  # the mask depends on the state
    assert {"taxi_row_t", "taxi_col_t"} <= set(pc_graph.parents("A_t"))


def test_lingam_on_taxi_respects_the_tiers_and_finds_the_mechanics(data, spec):
    graph = discover_lingam(data, random_state=0, factors=spec)
    assert graph.nodes == spec.variables and not graph.rejected
    assert all(spec.tiers[e.source] <= spec.tiers[e.target] for e in graph.edges)
    assert set(graph.directed()) >= MECHANICS, sorted(MECHANICS - set(graph.directed()))
    assert set(graph.info["action_weights"]["taxi_row_t1"]) >= {"A_north"}  # south is the reference level
    # the destination never changes: a copy LiNGAM cannot fit, so its edge is set, not estimated
    assert graph.info["static"] == ["destination"]
    assert [e.weight for e in graph.edges if (e.source, e.target) == ("destination_t", "destination_t1")] == [1.0]


def test_a_factored_graph_exports_and_draws(tmp_path, pc_graph):
    pc_graph.save_json(tmp_path / "g.json")
    back = CausalGraph.load_json(tmp_path / "g.json")
    assert back.to_json_dict() == pc_graph.to_json_dict() and back.tiers == pc_graph.tiers
    assert '{ rank=same; "taxi_row_t1" "taxi_col_t1"' in pc_graph.to_dot()
    pc_graph.draw(tmp_path / "g.png")
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="needs tiers"):
        CausalGraph([], "x", nodes=("a_t", "a_t1"))


# -- effects and the prior ---------------------------------------------------------------------


def test_taxi_effects_are_the_rewards_mechanics(taxi, cate):
    table = cate.table
    assert len(table) == 500 * 6 and cate.actions == TAXI_ACTIONS and len(cate.states) == 500
    shown = table[~table["masked"]]
    # the mask on, every step costs -1 but a delivery (+20): effects are 0, or +21 for the drop-off
    assert set(shown["effect"].round(9)) <= {0.0, 21.0}
    delivering = shown[shown["effect"] > 0]
    assert (delivering["action"] == "dropoff").all()
    assert set(delivering["state_index"]) <= delivery_states(taxi)
    # the reference of a state is an action allowed there, south where south is
    visited = table[table["reference"].notna()]
    masks = env_masks(taxi)
    ref = visited["reference"].map(TAXI_ACTIONS.index).to_numpy()
    assert masks[visited["state_index"].to_numpy(), ref].all()
    south_ok = masks[visited["state_index"].to_numpy(), SOUTH]
    assert (ref[south_ok] == SOUTH).all()


def test_masked_and_thin_cells(taxi, cate, spec):
    table = cate.table
    masks = env_masks(taxi)
    # an action the env never allows in a state is "not allowed" there, and has no number
    never = ~masks[table["state_index"], table["action_index"]]
    assert not table.loc[never, "allowed"].any()
    assert table.loc[~table["allowed"], ["effect", "ci_low", "ci_high"]].isna().all().all()
    thin = table["allowed"] & ((table["count"] < MIN_COUNT) | (table["baseline_count"] < MIN_COUNT))
    assert (table["masked"] == (~table["allowed"] | thin)).all()
    # the passenger never starts at the destination: those 100 states are never seen at t
    values = spec.state_values(np.arange(500))
    unseen = values[:, 2] == values[:, 3]
    assert set(np.flatnonzero(unseen)) <= {spec.state_labels.index(s) for s in cate.unvisited}
    assert "masked (n=" in cate.to_markdown() and "| — |" in cate.to_markdown()


def test_the_taxi_prior(taxi, cate, prior):
    arr = prior.as_array()
    assert arr.shape == (500,) and arr.dtype == np.int64 and set(arr) <= {-1, *range(6)}
    masks = env_masks(taxi)
    suggested = np.flatnonzero(arr >= 0)
    assert len(suggested) >= 100, len(suggested)
    assert masks[suggested, arr[suggested]].all()  # suggestions are allowed actions in their state
    table = cate.table
    has_thin = table[table["allowed"] & table["masked"]]["state_index"].unique()
    assert (arr[has_thin] == -1).all()  # a thin cell withdraws the state's suggestion
    # where the mask leaves one action the step is forced: no experiment, so no estimate there
    single = np.flatnonzero(masks.sum(axis=1) == 1)
    assert len(single) > 0 and (arr[single] == -1).all()
    assert {cate.states[s] for s in single} <= set(cate.unvisited)
    none_allowed = ~table.groupby("state_index")["allowed"].any().to_numpy()
    assert none_allowed.sum() >= 100 and (arr[none_allowed] == -1).all()  # unvisited states get nothing
    for s in suggested:  # the best allowed effect, ties to the lowest action
        cells = table[(table["state_index"] == s) & table["allowed"]]
        best = cells["effect"].max()
        assert arr[s] == cells.loc[cells["effect"] == best, "action_index"].min()
    assert (
        prior.action(int(suggested[0])) == arr[suggested[0]] and prior.action(int(np.flatnonzero(arr < 0)[0])) is None
    )


def test_tied_effects_can_withhold_the_suggestion(cate, prior):
    undecided = CausalPrior.from_cate(cate, ties="none").as_array()
    arr = prior.as_array()
    assert ((undecided >= 0) <= (arr >= 0)).all() and (undecided[undecided >= 0] == arr[undecided >= 0]).all()
    table = cate.table[cate.table["allowed"]]
    for s in np.flatnonzero(arr >= 0):  # withheld exactly where several allowed actions share the best effect
        effects = table.loc[table["state_index"] == s, "effect"]
        assert (undecided[s] == -1) == ((effects == effects.max()).sum() > 1)
    assert (undecided == -1).sum() > (arr == -1).sum()  # most Taxi moves cost the same -1
    with pytest.raises(ValueError, match="ties must be 'lowest' or 'none'"):
        CausalPrior.from_cate(cate, ties="random")


def test_more_rows_per_cell_fewer_suggestions(data, spec, prior):
    strict = CausalPrior.from_cate(estimate_factored_cate(data, spec, min_count=10))
    assert ((strict.as_array() >= 0) <= (prior.as_array() >= 0)).all()
    assert (strict.as_array() >= 0).sum() < (prior.as_array() >= 0).sum()
    nothing = CausalPrior.from_cate(estimate_factored_cate(data, spec, min_count=10**6))
    assert (nothing.as_array() == -1).all()


def test_a_factored_prior_file_roundtrips_and_takes_overrides(tmp_path, prior, spec):
    path = tmp_path / "prior.json"
    prior.save(path)
    doc = json.loads(path.read_text())
    assert doc["space"] == {"states": list(spec.state_labels), "actions": list(TAXI_ACTIONS)}
    back = CausalPrior.load(path)
    assert back.to_json_dict() == prior.to_json_dict()
    np.testing.assert_array_equal(back.as_array(), prior.as_array())
    label = spec.state_labels[123]
    (tmp_path / "o.json").write_text(json.dumps({label: "west"}))
    changed = back.with_overrides(tmp_path / "o.json")
    assert changed.as_array()[123] == WEST and changed.estimated == back.estimated
    with pytest.raises(CausalPriorError, match=r"'Comfort' is not an action of this prior; expected one of \['south'"):
        back.with_overrides({label: "Comfort"})
    with pytest.raises(CausalPriorError, match="unknown state 'NR_Neu_No'; expected labels such as 'taxi_row=0"):
        back.with_overrides({"NR_Neu_No": "west"})
    with pytest.raises(ValueError, match=r"state index must be in \[0, 500\)"):
        back.action(500)
    doc["space"] = {"states": doc["space"]["states"]}
    path.write_text(json.dumps(doc))
    with pytest.raises(CausalPriorError, match="'space' must be an object with 'states' and 'actions'"):
        CausalPrior.load(path)


def test_a_prior_over_other_states_is_validated():
    with pytest.raises(CausalPriorError, match=r"must cover the 3 states: missing \['c'\]"):
        CausalPrior({"a": None, "b": "x"}, states=("a", "b", "c"), actions=("x", "y"))
    with pytest.raises(CausalPriorError, match="'z' is not an action of this prior"):
        CausalPrior({"a": "z"}, states=("a",), actions=("x", "y"))
    with pytest.raises(CausalPriorError, match="states must be distinct"):
        CausalPrior({"a": None}, states=("a", "a"), actions=("x",))
    small = CausalPrior({"a": "y", "b": None}, states=("a", "b"), actions=("x", "y"))
    np.testing.assert_array_equal(small.as_array(), [1, -1])


# -- the RT env through the factored path ------------------------------------------------------


@pytest.fixture(scope="module")
def rt_pair():
    env = ReminiscenceTherapyEnv()
    factors = rt_factors().check_env(env)
    return factors, collect_factored_transitions(env, factors, 5000, seed=5), collect_transitions(5000, seed=5)


def test_the_rt_env_through_the_factored_path_collects_and_discovers_as_the_rt_pipeline(rt_pair):
    factors, df, base = rt_pair
    pd.testing.assert_frame_equal(df[list(COLUMNS)], base)  # the same rows, bit for bit
    assert set(df.loc[~df["forced"], "allowed"]) == {0b111111}  # GiveChoice is never free
    for discover in (discover_pc, discover_lingam):
        factored, plain = discover(df, factors=factors), discover(base)
        assert factored.edges == plain.edges and factored.nodes == plain.nodes


def test_the_rt_env_through_the_factored_path_estimates_as_the_rt_pipeline(rt_pair):
    factors, df, base = rt_pair
    graph = discover_pc(base)
    ours = estimate_factored_cate(df, factors, graph)
    theirs = estimate_cate(base, graph, refute=False)
    cells = ours.table.merge(theirs.table, on=["state", "action"], suffixes=("", "_rt"))
    assert len(cells) == 18 * 5  # every RT cell, EasyPrompt being the reference everywhere
    assert (ours.table["reference"].dropna() == "EasyPrompt").all()
    assert (cells["masked"] == cells["masked_rt"]).all()
    assert (cells["count"] == cells["count_rt"]).all() and (cells["baseline_count"] == cells["baseline_count_rt"]).all()
    shown = cells[~cells["masked"]]
    np.testing.assert_allclose(shown["effect"], shown["dim_effect_rt"], rtol=0, atol=1e-9)
    # the prior from the same per-state means: the RT prior, in the RT file format
    theirs.table["effect"] = theirs.table["dim_effect"].where(~theirs.table["masked"])
    prior, rt_prior = CausalPrior.from_cate(ours), CausalPrior.from_cate(theirs)
    assert prior.states is None and "space" not in prior.to_json_dict()
    assert prior.estimated == rt_prior.estimated
    np.testing.assert_array_equal(prior.as_array(), rt_prior.as_array())


def test_the_rt_factored_observation_gives_the_same_prior(rt_pair):
    factors, df, _ = rt_pair
    env = ReminiscenceTherapyEnv(observation_mode="factored")
    spec = FactorSpec.for_env(env)
    multi = collect_factored_transitions(env, spec, 5000, seed=5)
    np.testing.assert_array_equal(multi["E_t"], df["E_t"] + 1)  # the observation codes E + 1
    assert discover_pc(multi, factors=spec).edges == discover_pc(df, factors=factors).edges
    a = CausalPrior.from_cate(estimate_factored_cate(multi, spec))
    b = CausalPrior.from_cate(estimate_factored_cate(df, factors))
    np.testing.assert_array_equal(a.as_array(), b.as_array())


# -- the whole path in one call ----------------------------------------------------------------


def test_discover_prior_on_taxi():
    result = discover_prior(TAXI, steps=2500, seed=0, method="lingam", min_count=MIN_COUNT)
    assert isinstance(result, FactoredDiscovery) and result.graph.method == "lingam"
    assert result.prior.as_array().shape == (500,) and result.prior.provenance["ties"] == "none"
    assert set(result.timings) == {"collect", "discover", "effects"}
    assert result.prior.provenance["env"] == TAXI and result.prior.provenance["factors"]["destination"] == 4
    assert len(result.prior.provenance["dataset_sha256"]) == 64
    with pytest.raises(ValueError, match="method must be 'pc' or 'lingam'"):
        discover_prior(TAXI, method="ges")
    with pytest.raises(ValueError, match="estimator must be 'difference_in_means'"):
        discover_prior(TAXI, estimator="econml")


# -- bad input ---------------------------------------------------------------------------------


def test_sizes_that_do_not_match_the_observation_space(taxi):
    bad = FactorSpec(TAXI_FACTORS, (5, 5, 5, 5), taxi.unwrapped.decode)
    with pytest.raises(
        FactorSpecError, match=r"factor sizes 5x5x5x5 = 625 do not match the observation space Discrete\(500\)"
    ):
        bad.check(taxi.observation_space)
    with pytest.raises(FactorSpecError, match=r"factor sizes 5x5x5x4 = 500 .* Discrete\(499\)"):
        FactorSpec.for_env(taxi).check(spaces.Discrete(499))
    with pytest.raises(
        FactorSpecError, match=r"sizes 3x3x3 do not match the observation space MultiDiscrete\(\[3 3 2\]\)"
    ):
        FactorSpec(("RP", "E", "C"), (3, 3, 3)).check(spaces.MultiDiscrete([3, 3, 2]))
    with pytest.raises(FactorSpecError, match="needs a Discrete or MultiDiscrete observation space"):
        FactorSpec(("x",), (2,)).check(spaces.Box(0, 1, (2,)))


def test_a_continuous_action_space_is_refused():
    with pytest.raises(
        FactorSpecError, match=r"needs a Discrete action space .* Pendulum-v1 has a continuous action space Box"
    ):
        collect_factored_transitions("Pendulum-v1", FactorSpec(("x",), (2,)), 10, seed=0)


@pytest.mark.parametrize(
    ("decode", "message"),
    [
        (
            lambda s: (5, 0, 0, 0) if s == 7 else DECODE(s),
            r"decode\(7\) gave taxi_row = 5, outside its range \[0, 5\)",
        ),
        (lambda s: (0, 0, 0), r"decode\(0\) gave 3 values \[0, 0, 0\]; the spec has 4 factors"),
        (lambda s: (0, 0, 0, 0.5), r"decode\(0\) gave 0.5 for destination: factor values are integers"),
        (
            lambda s: (0, 0, 0, s % 4),
            r"decode\(0\) and decode\(4\) both give \[0, 0, 0, 0\]: decode must be one-to-one",
        ),
    ],
)
def test_a_bad_decode_is_named_by_its_state(taxi, decode, message):
    with pytest.raises(FactorSpecError, match=message):
        FactorSpec(TAXI_FACTORS, (5, 5, 5, 4), decode).check(taxi.observation_space)


def test_other_bad_specs_and_arguments(taxi):
    with pytest.raises(FactorSpecError, match="encode is not decode's inverse"):
        FactorSpec(TAXI_FACTORS, (5, 5, 5, 4), taxi.unwrapped.decode, lambda *v: 0).check(taxi.observation_space)
    with pytest.raises(FactorSpecError, match="give decode="):
        FactorSpec(TAXI_FACTORS, (5, 5, 5, 4)).check(taxi.observation_space)
    with pytest.raises(FactorSpecError, match="its own factors: leave decode=None"):
        FactorSpec(("RP", "E", "C"), (3, 3, 2), lambda s: s).check(spaces.MultiDiscrete([3, 3, 2]))
    with pytest.raises(FactorSpecError, match="names must be distinct and not"):
        FactorSpec(("A", "b"), (2, 2))
    with pytest.raises(FactorSpecError, match="2 factor names"):
        FactorSpec(("a", "b"), (2,))
    with pytest.raises(FactorSpecError, match=r"7 action names .* Discrete\(6\)"):
        FactorSpec(TAXI_FACTORS, (5, 5, 5, 4), taxi.unwrapped.decode, action_names=tuple("abcdefg")).check_env(taxi)
    with pytest.raises(FactorSpecError, match="no factor spec is known for CartPole-v1"):
        FactorSpec.for_env(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="a GiveChoiceRule counts ReminiscenceTherapy-v0's emotion"):
        collect_factored_transitions(taxi, None, 10, seed=0, rule=GiveChoiceRule())
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        collect_factored_transitions(taxi, None, 0, seed=0)


def test_a_dataset_that_breaks_its_own_mask_is_refused(data, spec):
    broken = data.copy()
    broken.loc[3, "allowed"] = 1 << ((broken.loc[3, "A_t"] + 1) % 6)
    with pytest.raises(DatasetError, match=r"the executed action A_t is not among the 'allowed' ones: row 3"):
        validate_factored_dataset(broken, spec)
    with pytest.raises(DatasetError, match=r"'taxi_row_t' has value 5 at row 0"):
        validate_factored_dataset(data.assign(taxi_row_t=data["taxi_row_t"].where(data.index != 0, 5)), spec)
    with pytest.raises(DatasetError, match=r"missing \['allowed'\]"):
        validate_factored_dataset(data.drop(columns=["allowed"]), spec)
    with pytest.raises(ValueError, match="min_count must be an integer >= 2"):
        estimate_factored_cate(data, spec, min_count=1)
    with pytest.raises(ValueError, match="reference must be a free action"):
        estimate_factored_cate(data, spec, reference=6)
