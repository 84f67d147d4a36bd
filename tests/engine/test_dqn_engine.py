"""The batched DQN engine: SB3's update exactly, the env's dynamics, the schedule, determinism, bad input."""

import inspect

import numpy as np
import pytest
import torch as th
from scipy import stats
from stable_baselines3 import DQN

from crl_sb3.common.methods import DQN_DEFAULTS
from crl_sb3.engine.dqn import DQNHyperparameters, DQNRunSpec, run_dqn
from crl_sb3.engine.dqn.lockstep import LockstepEnvs
from crl_sb3.engine.dqn.networks import ADAM_IMPLEMENTATIONS, StackedQNetworks
from crl_sb3.engine.exact import ExactEvaluator, exact_curves, exact_final, policy_series
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, SafetyTracker
from crl_sb3.envs.spaces import GIVE_CHOICE, START_STATE
from crl_sb3.priors import prior_actions

SMALL = {"epochs": 4, "episodes_per_epoch": 10, "eval_episodes": 3, "final_episodes": 5}


def test_the_defaults_are_the_harness_and_sb3_defaults():
    hp = DQNHyperparameters.from_kwargs()
    sb3 = {k: p.default for k, p in inspect.signature(DQN.__init__).parameters.items()}
    for key, value in DQN_DEFAULTS.items():
        want = tuple(value["net_arch"]) if key == "policy_kwargs" else value
        assert getattr(hp, "net_arch" if key == "policy_kwargs" else key) == want
    for key in ("tau", "gradient_steps", "max_grad_norm"):  # what DQN_DEFAULTS leaves to SB3
        assert getattr(hp, key) == sb3[key]


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        ({"n_steps": 3}, "n_steps"),
        ({"optimize_memory_usage": True}, "optimize_memory_usage"),
        ({"prioritized": True}, "prioritized"),
        ({"learning_rate": lambda progress: 1e-3 * progress}, "learning_rate"),
        ({"train_freq": (1, "episode")}, "train_freq"),
        ({"policy_kwargs": {"net_arch": [64], "activation_fn": th.nn.Tanh}}, "activation_fn"),
        ({"policy_kwargs": {"net_arch": [64, 0]}}, "net_arch"),
        ({"policy_kwargs": {"optimizer_kwargs": {"momentum": 0.9}}}, "momentum"),
        ({"tau": 0.0}, "tau"),
        ({"batch_size": 0}, "batch_size"),
        ({"gradient_steps": -2}, "gradient_steps"),
    ],
)
def test_unsupported_or_invalid_hyperparameters_are_named(overrides, named):
    with pytest.raises(ValueError, match=named):
        DQNHyperparameters.from_kwargs(overrides)


def test_accepted_spellings_of_sb3_arguments():
    hp = DQNHyperparameters.from_kwargs({"train_freq": (2, "step"), "gradient_steps": -1, "exploration_fraction": 0.3})
    assert (hp.train_freq, hp.gradient_steps) == (2, 2)  # -1: as many gradient steps as env steps
    adam = {"betas": [0.9, 0.99], "eps": 1e-5, "weight_decay": 0.0, "amsgrad": True}
    hp = DQNHyperparameters.from_kwargs({"policy_kwargs": {"net_arch": [32], "optimizer_kwargs": adam}})
    net = StackedQNetworks(1, 18, 7, hp.net_arch, [0], 1e-3, 0.95, 10.0, optimizer_kwargs=hp.optimizer_kwargs)
    assert net.adam_kwargs["betas"] == (0.9, 0.99) and net.adam_kwargs["amsgrad"] is True


def test_bad_batches_fail_before_any_work(prior):
    with pytest.raises(ValueError, match="no runs"):
        run_dqn([])
    with pytest.raises(ValueError, match="same number of epochs"):
        run_dqn([DQNRunSpec("rl", epochs=2), DQNRunSpec("rl", epochs=3)])
    with pytest.raises(ValueError, match="prior"):
        run_dqn([DQNRunSpec("crl_dynamic", prior=None)])
    with pytest.raises(TypeError, match="DQNRunSpec"):
        run_dqn([{"method": "rl"}])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="unknown method"):
        run_dqn([DQNRunSpec("ppo")])
    with pytest.raises(ValueError, match="n_threads"):
        run_dqn([DQNRunSpec("rl", **SMALL)], n_threads=0)


def _sb3_with_buffer(n):
    import gymnasium as gym
    from stable_baselines3.common.logger import configure

    from crl_sb3.dqn import CRLDQN

    model = CRLDQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0"), method="rl", seed=0, device="cpu", **DQN_DEFAULTS)
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(1)
    data = {
        "obs": rng.integers(0, 18, n),
        "act": rng.integers(0, 7, n),
        "rew": rng.normal(0, 20, n).astype(np.float32),
        "nxt": rng.integers(0, 18, n),
        "done": (rng.random(n) < 0.05).astype(np.float32),
    }
    for i in range(n):
        model.replay_buffer.add(
            np.array([[data["obs"][i]]]),
            np.array([[data["nxt"][i]]]),
            np.array([[data["act"][i]]]),
            np.array([data["rew"][i]]),
            np.array([data["done"][i]]),
            [{}],
        )
    return model, data


@pytest.mark.parametrize("adam", ADAM_IMPLEMENTATIONS)
def test_a_run_takes_sb3s_gradient_steps_exactly(adam):
    """Fed SB3's minibatch indices and initial weights, the engine's update is SB3's DQN.train."""
    from stable_baselines3.common.utils import polyak_update

    th.set_num_threads(1)
    n = 3000
    model, d = _sb3_with_buffer(n)
    net = StackedQNetworks(1, 18, 7, [64, 64], [0], 1e-3, DQN_DEFAULTS["gamma"], 10.0, adam=adam)
    net.load_sequential(0, model.q_net.q_net, model.q_net_target.q_net)
    start = [w.copy() for w, _ in net.run_state(0)]
    np.random.seed(5)  # noqa: NPY002  (SB3's ReplayBuffer samples from the legacy global generator)
    for step in range(300):
        state = np.random.get_state()  # noqa: NPY002
        idx = np.random.randint(0, n, size=64)  # noqa: NPY002  (the indices ReplayBuffer.sample draws next)
        np.random.set_state(state)  # noqa: NPY002
        model.train(gradient_steps=1, batch_size=64)
        batch = [th.as_tensor(d[k][idx])[None] for k in ("obs", "act", "rew", "nxt", "done")]
        net.train_step(*batch)
        if (step + 1) % 50 == 0:
            polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), 1.0)
            net.sync_target(1.0)
    layers = [m for m in model.q_net.q_net if isinstance(m, th.nn.Linear)]
    for (w, b), layer, w0 in zip(net.run_state(0), layers, start):
        moved = np.abs(layer.weight.detach().numpy() - w0).max()
        assert moved > 0.05  # both trained: 300 steps moved the weights
        np.testing.assert_allclose(w, layer.weight.detach().numpy(), atol=1e-5 * max(1.0, moved))
        np.testing.assert_allclose(b, layer.bias.detach().numpy(), atol=1e-5 * max(1.0, moved))
    targets = [m for m in model.q_net_target.q_net if isinstance(m, th.nn.Linear)]
    for (w, _), layer in zip(net.run_state(0, target=True), targets):
        np.testing.assert_allclose(w, layer.weight.detach().numpy(), atol=1e-5)


@pytest.mark.parametrize(("net_arch", "max_grad_norm"), [([16, 20, 8], 1e3), ([16, 20, 8], 0.05), ([5], 0.05)])
def test_the_written_out_gradient_is_autograds(net_arch, max_grad_norm):
    """The kernels' backward pass, per run, against torch autograd on the same networks: SB3's
    loss (smooth L1 on the TD target), then clip_grad_norm_ -- odd widths, deeper nets, clip on and off."""
    from torch.nn import functional as F  # noqa: N812

    runs, batch = 3, 37
    net = StackedQNetworks(runs, 18, 7, net_arch, [11, 12, 13], 1e-3, 0.9, max_grad_norm)
    g = np.random.default_rng(0)
    obs, act, nxt = (th.from_numpy(g.integers(0, hi, (runs, batch))) for hi in (18, 7, 18))
    rew = th.from_numpy(g.normal(0, 3, (runs, batch)).astype(np.float32))
    done = th.from_numpy((g.random((runs, batch)) < 0.2).astype(np.float32))
    sequentials = []
    for run in range(runs):
        layers: list[th.nn.Module] = []
        for w, b in net.run_state(run):
            linear = th.nn.Linear(w.shape[1], w.shape[0])
            linear.weight.data, linear.bias.data = th.from_numpy(w), th.from_numpy(b)
            layers += [linear, th.nn.ReLU()]
        sequentials.append(th.nn.Sequential(*layers[:-1]))
    target_max = net.q_table(target=True).max(dim=2).values
    losses = net.train_step(obs, act, rew, nxt, done)
    grads = net._views(net._flat_grad)
    for run, q_net in enumerate(sequentials):
        q = q_net(F.one_hot(obs[run], 18).float()).gather(1, act[run][:, None])[:, 0]
        target = rew[run] + (1 - done[run]) * 0.9 * target_max[run, nxt[run]]
        loss = F.smooth_l1_loss(q, target)
        loss.backward()
        norm = th.nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm)
        assert (norm > max_grad_norm) == (max_grad_norm < 1.0)  # the clip is exercised where meant
        assert float(losses[run]) == pytest.approx(float(loss.detach()), rel=1e-5)
        linears = [m for m in q_net if isinstance(m, th.nn.Linear)]
        for layer, gw, gb in zip(linears, grads[0::2], grads[1::2]):
            fan_out, fan_in = layer.weight.shape
            np.testing.assert_allclose(gw[run, :fan_in, :fan_out].numpy(), layer.weight.grad.T.numpy(), atol=2e-6)
            np.testing.assert_allclose(gb[run, :fan_out].numpy(), layer.bias.grad.numpy(), atol=2e-6)
            assert not gw[run, fan_in:].any() and not gw[run, :, fan_out:].any()  # the padding stays zero


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"betas": (0.8, 0.99), "eps": 1e-5, "weight_decay": 0.01, "amsgrad": True}, {"weight_decay": 0.1}],
)
def test_the_numba_adam_is_torchs_adam(kwargs):
    """The engine's Adam kernel against torch.optim.Adam on the same gradients, every option the
    engine accepts: 200 steps with gradients of varying scale (the bias corrections, amsgrad's max)."""
    from crl_sb3.engine.dqn import mlp_kernels

    g = np.random.default_rng(3)
    param = g.normal(0, 1, 5000).astype(np.float32)
    theirs = th.tensor(param.copy(), requires_grad=True)
    optimizer = th.optim.Adam([theirs], lr=1e-2, foreach=True, **kwargs)
    full = {"betas": (0.9, 0.999), "eps": 1e-8, "weight_decay": 0.0, "amsgrad": False, **kwargs}
    state = [np.zeros_like(param) for _ in range(3)]
    for step in range(1, 201):
        grad = (g.normal(0, 1, 5000) * 10.0 ** g.uniform(-3, 1)).astype(np.float32)
        theirs.grad = th.from_numpy(grad.copy())
        optimizer.step()
        mlp_kernels.adam(param, grad, *state, float(step), 1e-2, *full["betas"], full["eps"], full["weight_decay"],
                         full["amsgrad"])  # fmt: skip
    moved = np.abs(param - theirs.detach().numpy())
    assert moved.max() < 2e-6 and np.median(moved) < 1e-7  # measured: 5e-7 and 0 (most elements bit-equal)


def test_initial_networks_are_pytorchs_linear_initialisation():
    net = StackedQNetworks(3, 18, 7, [64, 64], [0, 1, 2], 1e-3, 0.95, 10.0)
    for run in range(3):
        for (w, b), fan_in in zip(net.run_state(run), (18, 64, 64)):
            bound = 1 / np.sqrt(fan_in)
            both = np.concatenate([w.ravel(), b])
            assert np.abs(both).max() <= bound
            assert stats.kstest(both, stats.uniform(-bound, 2 * bound).cdf).pvalue > 1e-3
        for (w, _), (tw, _) in zip(net.run_state(run), net.run_state(run, target=True)):
            np.testing.assert_array_equal(w, tw)  # the target starts as a copy
    assert not np.array_equal(net.run_state(0)[0][0], net.run_state(1)[0][0])  # each run its own seed
    with pytest.raises(ValueError, match="do not match"):
        net.load_sequential(0, th.nn.Sequential(th.nn.Linear(18, 32), th.nn.ReLU(), th.nn.Linear(32, 7)))
    with pytest.raises(ValueError, match="one seed per run"):
        StackedQNetworks(2, 18, 7, [64], [0], 1e-3, 0.95, 10.0)


def test_minibatches_of_the_wrong_shape_are_refused():
    net = StackedQNetworks(2, 18, 7, [8], [0, 1], 1e-3, 0.95, 10.0)
    ok = th.zeros((2, 4), dtype=th.int64)
    with pytest.raises(ValueError, match="shape"):
        net.train_step(th.zeros((3, 4), dtype=th.int64), ok, ok.float(), ok, ok.float())
    with pytest.raises(ValueError, match="shape"):
        net.train_step(ok, ok, ok.float(), ok, th.zeros((2, 5)))


def _collected(specs, greedy, rollouts):
    envs = LockstepEnvs.build(specs, DQNHyperparameters.from_kwargs({"buffer_size": 100_000}))
    for _ in range(rollouts):
        envs.collect(greedy, 4)
    return envs


def test_stored_transitions_follow_the_patient_the_rewards_and_the_rule(prior):
    """The compiled env against the model it compiles: next-state frequencies (a G-test), the
    reward table, the GiveChoice rule replayed through SafetyTracker, and the episode ends."""
    specs = [DQNRunSpec("crl_dynamic", seed=s, prior=prior, epochs=200, episodes_per_epoch=30) for s in range(2)]
    greedy = np.random.default_rng(0).integers(0, 6, (2, 18))
    envs = _collected(specs, greedy, 5000)
    patient = make_patient("default")
    cum, _ = patient.cumulative_tables()
    p_next = np.diff(cum, axis=-1, prepend=0.0)
    table = RewardConfig().state_table()
    counts = np.zeros((18, 6, 18))
    for run in range(2):
        t = envs.filled(run)
        s, a, r, s1, done = (t[k] for k in ("observations", "actions", "rewards", "next_observations", "dones"))
        robot = (a != GIVE_CHOICE) & (done == 0)
        np.add.at(counts, (s[robot], a[robot], s1[robot]), 1)
        np.testing.assert_allclose(r[robot], table[s1[robot], a[robot]], atol=1e-5)  # float32 storage
        tracker = SafetyTracker(DEFAULT_RULE, 1)
        forced = np.zeros(len(a), dtype=bool)
        for i in range(1, len(a)):
            tracker.update(a[i - 1 : i], s1[i - 1 : i], done[i - 1 : i].astype(bool))
            forced[i] = tracker.forced()[0]  # after the reset of a finished episode
        assert (a[forced] == GIVE_CHOICE).all() and forced.sum() > 100  # the rule fired and was obeyed
        assert (a[~forced] != GIVE_CHOICE).all()  # and GiveChoice is the rule's alone
        starts = np.r_[0, np.flatnonzero(done[:-1]) + 1]
        assert (s[starts] == START_STATE).all()  # every episode starts in NR_Neu_No
        assert done.sum() == envs.episodes[run]
    rows = counts.sum(axis=-1)
    ok = rows >= 50
    expected = rows[..., None] * p_next
    keep = (expected > 0) & ok[..., None]
    g = 2 * np.sum(
        np.where(counts > 0, counts * np.log(np.where(counts > 0, counts, 1) / np.where(keep, expected, 1)), 0)[keep]
    )
    dof = int(keep.sum() - ok.sum())
    assert stats.chi2.sf(g, dof) > 1e-3, (g, dof)
    assert ok.sum() > 40  # enough (s, a) pairs were visited for the test to mean something


def test_the_router_splits_steps_by_the_schedule(prior):
    """Static weights (0.5, 0.3) with a prior that never agrees with the greedy table: among
    unforced steps, greedy = 0.5 + 0.2/6, prior = 0.3 + 0.2/6, within 4 standard errors."""
    from crl_sb3.common.schedules import WeightSchedule

    greedy = np.zeros((1, 18), dtype=np.int64)
    table = np.ones(18, dtype=np.int64)  # always 1; the greedy table always 0
    spec = DQNRunSpec(schedule=WeightSchedule.static(0.5, 0.3), prior=table, epochs=500, episodes_per_epoch=30)
    envs = _collected([spec], greedy, 5000)
    t = envs.filled(0)
    free = t["actions"] != GIVE_CHOICE
    n = free.sum()
    for action, share in ((0, 0.5 + 0.2 / 6), (1, 0.3 + 0.2 / 6)):
        got = (t["actions"][free] == action).mean()
        assert abs(got - share) < 4 * np.sqrt(share * (1 - share) / n), (action, got, share)


def test_updates_follow_sb3s_schedule(prior):
    hp = {"learning_starts": 100}
    result = run_dqn([DQNRunSpec(m, seed=3, prior=prior, **SMALL) for m in ("rl", "crl_static")], hp)
    for steps, updates in zip(result.steps, result.updates):
        # rollouts of 4 steps; a rollout trains once the step count passed learning_starts, and
        # the last one only if complete (SB3 stops at the step after the episode budget)
        assert updates == steps // 4 - 100 // 4
    assert result.steps.min() > 40 * 5  # 40 episodes of at least a few rounds
    assert np.isnan(result.losses[:, 0]).sum() <= 2 and np.isfinite(result.losses[:, -1]).all()
    assert result.greedy.shape == (2, 4, 18) and result.final_greedy.shape == (2, 18)
    assert result.evaluation.shape == (2, 4, 2, 7) and result.final.shape == (2, 2, 7)
    assert ((result.greedy >= 0) & (result.greedy < GIVE_CHOICE)).all()


def test_same_seed_same_run_whatever_the_batch_and_the_threads(prior):
    specs = [DQNRunSpec(m, seed=s, prior=prior, **SMALL) for m in ("rl", "crl_dynamic") for s in (0, 1)]
    hp = {"learning_starts": 64, "target_update_interval": 100}
    together = run_dqn(specs, hp, n_threads=1)
    threads = run_dqn(specs, hp, n_threads=2)
    for field in ("greedy", "final_greedy", "evaluation", "final", "steps", "updates", "losses"):
        np.testing.assert_array_equal(getattr(together, field), getattr(threads, field), err_msg=field)
    alone = run_dqn([specs[3]], hp)
    for field in ("greedy", "final_greedy", "evaluation", "final", "steps", "losses"):
        np.testing.assert_array_equal(getattr(alone, field)[0], getattr(together, field)[3], err_msg=field)
    other = run_dqn([DQNRunSpec("crl_dynamic", seed=7, prior=prior, **SMALL)], hp)
    assert not np.array_equal(other.losses, alone.losses)


def test_the_exact_evaluation_values_each_epochs_table(prior):
    specs = [DQNRunSpec("crl_dynamic", seed=0, prior=prior, **SMALL)]
    result = run_dqn(specs, {"learning_starts": 64})
    curves = exact_curves(result)
    evaluator = ExactEvaluator("default")
    policies = policy_series(result.greedy[0], prior_actions(prior), result.weights[0])
    want = evaluator.values(policies.reshape(-1, 18, 7)).metrics.reshape(4, 2, 7)
    np.testing.assert_allclose(curves.metrics[0], want)
    final = exact_final(result, shares=False)
    last = policy_series(result.final_greedy[0][None], prior_actions(prior), np.array([[0.7, 0.2]]))[0]
    np.testing.assert_allclose(final.metrics[0], evaluator.values(last).metrics)
