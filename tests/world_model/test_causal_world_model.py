"""The causal world model: convergence to the simulator, exact planning, personas, files, bad input."""

import itertools
import json
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy import special

from crl_sb3.causal.dataset import DatasetError, collect_transitions, state_index
from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.envs.patient import default_params, factor_tables, make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS, STATE_C
from crl_sb3.world_model import CausalWorldModel, WorldModelError, graph_parents
from crl_sb3.world_model.rt_record import CHILDREN, VALUES
from crl_sb3.world_model.tables import topological


def _fit(graph, df, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the backoff summary; backoffs_ holds it
        return CausalWorldModel(graph, **kwargs).fit(df)


def _true_conditional(child, config):
    """The simulator's P(child = . | parents = config) from the factored model's own tables."""
    f = factor_tables(default_params())
    v = {k: val - VALUES[k][0] for k, val in config.items()}  # 0-based codes
    if child == "C_t1":
        return f.confusion[v["C_t"], v["A_t"]]
    if child == "RP_t1":
        return f.relevance[v["RP_t"], v["E_t"], v["C_t1"], v["A_t"]]
    return f.emotion[v["E_t"], v["C_t1"], v["RP_t1"], v["A_t"]]


@pytest.fixture(scope="module")
def large():
    return collect_transitions(200_000, seed=11)


def test_the_true_graphs_model_converges_to_the_simulator_within_sampling_error(truth, large):
    """Every well-populated cell of every conditional, against the simulator's: z-scores within a
    Bonferroni bound at 1% over all the cells tested (and a model of the right graph: no backoff)."""
    model = _fit(truth, large, alpha=1.0, min_count=5)
    assert model.parents_ == graph_parents(truth)
    tests, worst = 0, 0.0
    for child in CHILDREN:
        parents = model.parents_[child]
        sizes = [len(VALUES[p]) for p in parents]
        for u, codes in enumerate(itertools.product(*(range(k) for k in sizes))):
            n = model.counts_[child][u].sum()
            if n < 200:
                continue
            config = {p: VALUES[p][0] + c for p, c in zip(parents, codes)}
            p_true = _true_conditional(child, config)
            se = np.sqrt(np.maximum(p_true * (1 - p_true), 1e-12) / n)
            z = (model.tables_[child][u] - p_true) / se
            worst, tests = max(worst, float(np.abs(z).max())), tests + len(p_true)
    assert tests > 300
    bound = float(np.sqrt(2) * special.erfinv(1 - 0.01 / tests))  # two-sided, Bonferroni
    assert worst < bound, f"largest |z| {worst:.2f} over {tests} cells (bound {bound:.2f})"
    # the compiled arrays: each (s, a) row within the sampling error of its own visits' frequencies
    # (a conservative bound: the factored estimate pools more rows than one (s, a) has)
    true = make_patient("default")
    visits = np.bincount(
        (state_index(large, "t") * N_ROBOT_ACTIONS + large["A_t"].to_numpy())[large["A_t"].to_numpy() < 6],
        minlength=18 * N_ROBOT_ACTIONS,
    ).reshape(18, N_ROBOT_ACTIONS, 1)
    se = np.sqrt(np.maximum(true.transitions * (1 - true.transitions), 1e-6) / np.maximum(visits, 1))
    assert (visits > 300).mean() > 0.75  # most (s, a) pairs: some states are rare under the random policy
    assert np.abs((model.transitions_ - true.transitions) / se)[visits[..., 0] > 300].max() < 5.0
    gc_n = model.give_choice_counts_.sum(axis=1, keepdims=True)
    gc_se = np.sqrt(true.give_choice * (1 - true.give_choice) / np.maximum(gc_n, 1))
    assert np.abs((model.give_choice_ - true.give_choice) / gc_se)[gc_n[:, 0] > 100].max() < 5.0


def test_compiling_the_true_conditionals_gives_the_simulators_arrays_and_planning_recovers_j_star(truth, data):
    model = _fit(truth, data)
    for child in CHILDREN:
        parents = model.parents_[child]
        sizes = [len(VALUES[p]) for p in parents]
        for u, codes in enumerate(itertools.product(*(range(k) for k in sizes))):
            model.tables_[child][u] = _true_conditional(child, {p: VALUES[p][0] + c for p, c in zip(parents, codes)})
    true = make_patient("default")
    model.give_choice_ = true.give_choice.copy()
    model.recompile()
    np.testing.assert_allclose(model.transitions_, true.transitions, atol=1e-12)
    planned = SessionModel(model.to_patient_model())
    solution = planned.optimal()
    j_star = SessionModel(true).optimal().value
    assert solution.value == pytest.approx(j_star, abs=1e-9)
    assert SessionModel(true).evaluate(planned.policy_array(solution)).expected_return == pytest.approx(
        j_star, abs=1e-9
    )


def test_the_factored_model_needs_less_data_than_the_unfactored_one(truth, data):
    """The point of the graph, on one fixed dataset prefix: at 1,000 rows the plan of the true
    graph's model is near-optimal in the true simulator, the unfactored model's far from it."""
    true = SessionModel(make_patient("default"))
    j_star = true.optimal().value

    def value(graph):
        planned = SessionModel(_fit(graph, data.iloc[:1000]).to_patient_model())
        return true.evaluate(planned.policy_array(planned.optimal())).expected_return / j_star

    assert value(truth) > 0.95
    assert value("unfactored") < 0.8


def test_a_fitted_model_is_a_persona(truth, data):
    model = _fit(truth, data)
    env = gym.make("ReminiscenceTherapy-v0", persona=model.to_patient_model())
    # the env steps on the fitted arrays, not on a persona's
    np.testing.assert_allclose(env.unwrapped.patient.transitions, model.transitions_, atol=1e-15)  # rows renormalized
    np.testing.assert_allclose(env.unwrapped.patient.give_choice, model.give_choice_, atol=1e-15)
    env.reset(seed=0)
    for _ in range(20):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        if terminated or truncated:
            break


def test_the_unfactored_model_is_the_smoothed_counts_per_state_and_action(data):
    model = _fit("unfactored", data, alpha=0.5, min_count=0)
    counts = model.counts_["s_t1"].reshape(N_ROBOT_ACTIONS, 18, 18).transpose(1, 0, 2)
    expected = (counts + 0.5) / (counts.sum(axis=2, keepdims=True) + 0.5 * 18)
    np.testing.assert_allclose(model.transitions_, expected)
    assert not model.backoffs_


def test_thin_cells_back_off_to_fewer_parents_and_say_so(truth, data):
    thin = data.iloc[:300]
    with pytest.warns(UserWarning, match="backed off"):
        model = CausalWorldModel(truth, min_count=20).fit(thin)
    assert model.backoffs_
    for b in model.backoffs_:
        assert b.count < 20 and len(b.used) < len(model.parents_.get(b.child, ("s_t",) * 9))
        assert b.used_count >= 20 or b.used == ()  # backed off to the first prefix with enough rows
    first = model.backoffs_[0]
    if first.child in CHILDREN:  # the action is the last parent to go
        assert first.used[:1] in (("A_t",), ())


def test_the_give_choice_outcomes_come_from_the_forced_steps(truth, large):
    model = _fit(truth, large)
    forced = large[large["A_t"] == 6]
    assert model.give_choice_counts_.sum() + model.ambiguous_give_choice_ == len(forced)
    assert model.give_choice_counts_[:, 0].sum() == (forced["Reward"] < -150).sum()  # the stops: -200 penalty


def test_save_and_load_round_trip(truth, data, tmp_path):
    model = _fit(truth, data)
    path = model.save(tmp_path / "model.json")
    back = CausalWorldModel.load(path)
    np.testing.assert_allclose(back.transitions_, model.transitions_, atol=1e-15)  # rows renormalized on load
    np.testing.assert_allclose(back.give_choice_, model.give_choice_, atol=1e-15)
    for child, table in model.tables_.items():
        np.testing.assert_array_equal(back.tables_[child], table)
    assert back.parents_ == model.parents_ and back.backoffs_ == model.backoffs_
    unfactored = CausalWorldModel.load(_fit("unfactored", data).save(tmp_path / "u.json"))
    assert unfactored.order_ == ("s_t1",)
    doc = json.loads(path.read_text())
    doc["transitions"][0][0][0] = 5.0  # no longer a distribution
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="damaged"):
        CausalWorldModel.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="not a"):
        CausalWorldModel.load(tmp_path / "other.json")


@pytest.mark.parametrize(
    ("graph", "match"),
    [
        ({"C_t1": ["E_t1"], "E_t1": ["RP_t1"], "RP_t1": ["C_t1"]}, "cycle"),
        ({"C_t": ["C_t1"]}, "back in time"),
        ({"C_t1": ["Reward"]}, "not a variable"),
        ({"C_t1": ["C_t1"]}, "own parent"),
        ({"Mood_t1": ["C_t"]}, "not t\\+1 variables"),
        ("tabular", "unfactored"),
    ],
)
def test_bad_graphs_are_refused_by_name(graph, match, data):
    with pytest.raises(WorldModelError, match=match):
        CausalWorldModel(graph).fit(data)


def test_a_graph_over_other_variables_is_refused(data):
    taxi = CausalGraph([Edge("row_t", "row_t1")], "user", nodes=("row_t", "row_t1"), tiers={"row_t": 0, "row_t1": 2})
    with pytest.raises(WorldModelError, match="not the RT record"):
        CausalWorldModel(taxi).fit(data)


def test_undirected_edges_among_the_t1_variables_follow_the_simulators_order():
    graph = CausalGraph([Edge("E_t1", "C_t1", "undirected"), Edge("A_t", "E_t1")], "pc")
    parents = graph_parents(graph)
    assert parents["E_t1"] == ("A_t", "C_t1") and parents["C_t1"] == ()


def test_data_without_forced_steps_needs_a_fallback(truth):
    unforced = collect_transitions(2000, seed=3, rule=None)
    with pytest.raises(WorldModelError, match="no GiveChoice steps"):
        _fit(truth, unforced)
    fallback = make_patient("default").give_choice
    model = _fit(truth, unforced, give_choice_fallback=fallback)
    np.testing.assert_array_equal(model.give_choice_, fallback)


def test_bad_data_and_settings_are_refused(truth, data):
    with pytest.raises(DatasetError):
        CausalWorldModel(truth).fit(data.drop(columns=["Reward"]))
    with pytest.raises(WorldModelError, match="no robot steps"):
        CausalWorldModel(truth).fit(data[data["A_t"] == 6])
    wrong_reward = data.copy()
    wrong_reward.loc[wrong_reward["A_t"] == 6, "Reward"] += 7.0
    with pytest.raises(WorldModelError, match="reward"):
        CausalWorldModel(truth).fit(wrong_reward)
    for bad in ({"alpha": 0.0}, {"alpha": -1}, {"min_count": -1}, {"min_count": 2.5}):
        with pytest.raises(ValueError):
            CausalWorldModel(truth, **bad).fit(data)
    with pytest.raises(RuntimeError, match="not fitted"):
        CausalWorldModel(truth).to_patient_model()
    model = _fit(truth, data)
    model.tables_["C_t1"][0] = [0.9, 0.9]
    with pytest.raises(ValueError, match="sum to 1"):
        model.recompile()


def test_the_empty_graph_is_every_variables_marginal(data):
    model = _fit(CausalGraph([], "empty"), data, alpha=1.0, min_count=0)
    robot = data[data["A_t"] < 6]
    for child in CHILDREN:
        counts = robot[child].value_counts().reindex(VALUES[child], fill_value=0).to_numpy()
        np.testing.assert_allclose(model.tables_[child][0], (counts + 1.0) / (counts.sum() + len(counts)))
    # no action matters: every (s, a) row of the compiled model is the same distribution
    np.testing.assert_allclose(model.transitions_, np.broadcast_to(model.transitions_[0, 0], model.transitions_.shape))


def test_the_conditional_table_for_a_clinician(truth, large):
    model = _fit(truth, large)
    table = model.conditional_table("C_t1", simulator=default_params())
    assert list(table.columns[:2]) == ["A_t", "C_t"] and len(table) == 12 and (table["rows"] > 0).all()
    for v in (0, 1):
        assert (table[f"lo={v}"] <= table[f"P={v}"]).all() and (table[f"P={v}"] <= table[f"hi={v}"]).all()
    # 95% intervals from 200,000 rows: the simulator's probabilities inside nearly all of them
    inside = np.mean([(table[f"lo={v}"] <= table[f"simulator P={v}"]) & (table[f"simulator P={v}"] <= table[f"hi={v}"])
                      for v in (0, 1)])  # fmt: skip
    assert inside >= 0.75
    no_sim = _fit(CausalGraph([], "empty"), large).conditional_table("C_t1", simulator=default_params())
    assert not any(c.startswith("simulator") for c in no_sim.columns)  # other parents than the simulator's
    with pytest.raises(KeyError):
        model.conditional_table("Reward")


def test_a_clinicians_override_replaces_one_distribution_and_recompiles(truth, data, tmp_path):
    model = _fit(truth, data)
    before = model.transitions_.copy()
    path = tmp_path / "overrides.json"
    path.write_text(json.dumps({"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.9, 0.1]}]}))
    model.apply_overrides(path)
    row = model.conditional_table("C_t1").query("C_t == 1 and A_t == 4").iloc[0]
    assert (row["P=0"], row["P=1"]) == (0.9, 0.1)
    confused = np.flatnonzero(STATE_C == 1)
    changed = np.argwhere(np.abs(model.transitions_ - before).max(axis=2) > 0)
    assert {(int(s), int(a)) for s, a in changed} == {(int(s), 4) for s in confused}  # Explain in confused states
    assert model.overrides_ and CausalWorldModel.load(model.save(tmp_path / "m.json")).overrides_ == model.overrides_
    for bad, match in (
        ({"Mood": []}, "override for"),
        ({"C_t1": [{"when": {"C_t": 1}, "p": [0.5, 0.5]}]}, "must name the parents"),
        ({"C_t1": [{"when": {"C_t": 3, "A_t": 0}, "p": [0.5, 0.5]}]}, "is not one of"),
        ({"C_t1": [{"when": {"C_t": 1, "A_t": "Dance"}, "p": [0.5, 0.5]}]}, "unknown action"),
        ({"C_t1": [{"when": {"C_t": 1, "A_t": 0}, "p": [0.5, 0.6]}]}, "sums to"),
        ({"C_t1": [{"when": {"C_t": 1, "A_t": 0}, "p": [1.0]}]}, "probabilities"),
    ):
        with pytest.raises(ValueError, match=match):
            model.apply_overrides(bad)


def test_the_review_section_lists_every_conditional(truth, data):
    lines = "\n".join(_fit(truth, data).review_markdown(simulator=default_params()))
    for child in CHILDREN:
        assert f"### {child}: given" in lines
    assert "simulator P(C_t1=0)" in lines and "world_model_overrides.json" in lines


# ------------------------------------------------------------------------ counts, priors, files
def _counts(df):
    """The record's sufficient statistics, counted here independently of the model."""
    from crl_sb3.envs.reward import RewardConfig
    from crl_sb3.world_model.session_head import _give_choice_outcomes

    robot = df[df["A_t"] < N_ROBOT_ACTIONS]
    t = np.zeros((18, N_ROBOT_ACTIONS, 18))
    np.add.at(t, (state_index(robot, "t"), robot["A_t"].to_numpy(), state_index(robot, "t1")), 1)
    states, outcomes, _ = _give_choice_outcomes(df[df["A_t"] == N_ROBOT_ACTIONS], RewardConfig())
    g = np.zeros((18, 3))
    np.add.at(g, (states, outcomes), 1)
    return t, g


@pytest.mark.parametrize("graph", ["truth", "unfactored", "empty"])
def test_fitting_the_counts_is_fitting_the_record(graph, truth, data):
    g = {"truth": truth, "unfactored": "unfactored", "empty": CausalGraph([], "empty")}[graph]
    small = data.iloc[:1500]  # thin: backoffs happen
    a = _fit(g, small)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        b = CausalWorldModel(g).fit_counts(*_counts(small))
    assert np.array_equal(a.transitions_, b.transitions_)
    assert np.array_equal(a.give_choice_, b.give_choice_)
    assert [x.__dict__ for x in a.backoffs_] == [x.__dict__ for x in b.backoffs_]
    assert a.parents_ == b.parents_ == b.parents_of()


def test_fit_counts_refuses_counts_of_the_wrong_shape_or_sign(truth):
    with pytest.raises(ValueError, match=r"transitions must be non-negative counts of shape \(18, 6, 18\)"):
        CausalWorldModel(truth).fit_counts(np.zeros((18, 7, 18)), np.zeros((18, 3)))
    with pytest.raises(ValueError, match="give_choice must be non-negative"):
        CausalWorldModel(truth).fit_counts(np.ones((18, 6, 18)), -np.ones((18, 3)))
    with pytest.raises(WorldModelError, match="no robot steps"):
        CausalWorldModel(truth).fit_counts(np.zeros((18, 6, 18)), np.ones((18, 3)))


def test_a_fitted_model_is_a_prior_its_planned_policy(truth, data):
    from crl_sb3.priors import PriorLike, prior_actions

    model = _fit(truth, data)
    assert isinstance(model, PriorLike)
    assert np.array_equal(prior_actions(model), model.planned_prior())


def test_world_model_files_are_told_apart_from_priors(truth, data, tmp_path, cate):
    from crl_sb3.priors import resolve_prior
    from crl_sb3.priors.causal_prior import CausalPrior
    from crl_sb3.world_model import is_world_model_file

    model = _fit(truth, data)
    path = model.save(tmp_path / "world_model.json")
    CausalPrior.from_cate(cate).save(tmp_path / "prior.json")
    (tmp_path / "bad.json").write_text("{not json")
    assert is_world_model_file(path)
    assert not is_world_model_file(tmp_path / "prior.json")
    assert not is_world_model_file(tmp_path / "bad.json")
    assert not is_world_model_file(tmp_path / "missing.json")
    loaded = resolve_prior(path)
    assert isinstance(loaded, CausalWorldModel)
    assert np.array_equal(loaded.as_array(), model.as_array())
    assert type(resolve_prior(tmp_path / "prior.json")).__name__ == "CausalPrior"


# -- issue 25: bad world-model files are refused at load; an override's situation given twice --------


@pytest.fixture(scope="module")
def saved_doc(truth, data, tmp_path_factory):
    """A fitted model's file content (the true graph), to damage one key at a time."""
    path = _fit(truth, data).save(tmp_path_factory.mktemp("wm") / "world_model.json")
    return json.loads(path.read_text())


def _write(tmp_path: Path, doc: dict[str, Any], name: str = "world_model.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _within(seconds: float, fn: Callable[[], int]) -> int | None:
    """``fn()`` in a forked copy of this process (everything already imported, so it starts at once):
    its return value as the exit status, or None when it was still running after ``seconds`` (then
    killed) -- a test of a hang fails instead of hanging."""
    import multiprocessing

    def run() -> None:
        code = 1
        try:
            code = fn()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)

    process = multiprocessing.get_context("fork").Process(target=run)
    process.start()
    process.join(seconds)
    if process.is_alive():
        process.kill()
        process.join()
        return None
    return process.exitcode


def _cli_within(args: list[str], seconds: float) -> int | None:
    """``crl-sb3 args`` run by [`_within`][]: its exit status, or None when it hung."""
    import crl_sb3.common.callbacks  # noqa: F401 -- what ``train`` imports first (torch): once, not per fork
    from crl_sb3.cli import main

    return _within(seconds, lambda: main(args))


@pytest.mark.parametrize(
    "command",
    [
        ["override", "--world-model", "{model}", "--overrides", "{overrides}", "--out", "{out}"],
        ["train", "--method", "dyna", "--world-model", "{model}", "--epochs", "1"],
        ["train", "--method", "crl_model", "--prior", "{model}", "--epochs", "1"],
    ],
    ids=["override", "train-dyna", "train-crl_model"],
)
def test_a_world_model_with_a_cycle_is_refused_at_load_naming_the_cycle(
    saved_doc, tmp_path, capfd, command: list[str]
) -> None:
    """A ``graph`` and ``parents`` edited into a cycle (C_t1 <- E_t1 <- C_t1) hung every command in
    ``topological``; now the load refuses the file, naming the cycle, before any work."""
    doc = json.loads(json.dumps(saved_doc))
    for key in ("graph", "parents"):
        doc[key]["C_t1"] = [*doc[key]["C_t1"], "E_t1"]
    model = _write(tmp_path, doc)
    overrides = tmp_path / "overrides.json"
    overrides.write_text(json.dumps({"C_t1": []}))
    paths = {"model": str(model), "overrides": str(overrides), "out": str(tmp_path / "out.json")}
    code = _cli_within([arg.format(**paths) for arg in command], seconds=60)
    err = capfd.readouterr().err
    assert code is not None, "the command hung on a world model with a cycle"
    assert code == 2, err
    assert f"{model}: 'graph': the graph has a cycle among the t+1 variables: C_t1 -> RP_t1 -> E_t1 -> C_t1" in err
    assert "Traceback" not in err and not (tmp_path / "out.json").exists()


def test_topological_names_a_cycle_instead_of_looping(capfd) -> None:
    parents = {"C_t1": ("E_t1",), "RP_t1": (), "E_t1": ("C_t1",)}

    def order() -> int:
        try:
            topological(parents)
        except WorldModelError as exc:
            print(exc, file=sys.stderr)
            return 3
        return 0

    assert _within(30, order) == 3, "topological loops on a cycle"
    assert capfd.readouterr().err == "the graph has a cycle among the t+1 variables: C_t1 -> E_t1 -> C_t1\n"


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda d: d.update(alpha=-1), "'alpha' must be a positive number of pseudo-counts, got -1"),
        (
            lambda d: d["tables"]["C_t1"].__setitem__(0, [0.7, 0.7]),
            "tables['C_t1'] row 0 (A_t=EasyPrompt, C_t=0) [0.7, 0.7] sums to 1.4, not 1: "
            "each row is one probability distribution over C_t1's values",
        ),
        (lambda d: d.pop("tables"), "a damaged world-model file: the key 'tables' is missing"),
        (lambda d: d.update(min_count=-3), "'min_count' must be a whole number >= 0, got -3"),
        (lambda d: d["tables"]["E_t1"].pop(), "tables['E_t1'] must be 108 rows"),
        (
            lambda d: d["tables"]["C_t1"].__setitem__(0, d["tables"]["C_t1"][0][::-1]),
            "'tables' and 'transitions' disagree",
        ),
    ],
    ids=["alpha-negative", "row-sums-to-1.4", "tables-missing", "min_count-negative", "table-short", "hand-edited"],
)
def test_a_damaged_world_model_file_is_refused_naming_the_file_the_key_and_the_row(
    saved_doc, tmp_path, damage, message: str
) -> None:
    doc = json.loads(json.dumps(saved_doc))
    damage(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(WorldModelError) as info:
        CausalWorldModel.load(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value), str(info.value)


def test_the_same_override_situation_twice_is_refused_and_nothing_is_applied(truth, data, tmp_path) -> None:
    """The same ``when`` twice (by action name and by index alike) was applied twice (two overrides
    counted, the second silently winning); now the file is refused, the model untouched."""
    model = _fit(truth, data)
    before = {k: v.copy() for k, v in model.tables_.items()}
    path = tmp_path / "overrides.json"
    path.write_text(json.dumps({"C_t1": [
        {"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.9, 0.1]},
        {"when": {"C_t": 0, "A_t": "Explain"}, "p": [0.5, 0.5]},
        {"when": {"A_t": 4, "C_t": 1}, "p": [0.8, 0.2]},
    ]}))  # fmt: skip
    with pytest.raises(ValueError) as info:
        model.apply_overrides(path)
    assert str(info.value) == (
        f"{path}: override C_t1[2]: the same 'when' as override C_t1[0] ({{'A_t': 4, 'C_t': 1}}); give each "
        "situation once (which of the two should win is for the clinician to say)"
    )
    assert all(np.array_equal(model.tables_[k], before[k]) for k in before)
    assert not getattr(model, "overrides_", [])
