"""The batch engine vs the reference path vs a plain Python Q-learning loop, in one run.

* plain loop: tabular Q-learning written directly against ``gym.make("ReminiscenceTherapy-v0")``
  (epsilon-greedy, the safety rule from the env's info) -- the baseline of the 200x target;
* reference: ``QLearning`` (the SB3 algorithm) on the same env;
* minimal loop: the engine's ``rl`` run written out as one numba function on the same arrays
  (the session step, the rule, the coin, the TD update; no bundles, no Dyna, no evaluation) --
  checked to give the engine's Q-table bit for bit, the ceiling of the 0.8 target;
* engine: ``crl_sb3.engine.run`` (numba), one run and the full protocol.

Prints training steps per second and the ratios (the engine to the minimal loop in CPU time per
round, interleaved, and their median: the machine may be shared), the wall time of the paper's
protocol (4 methods x 10 seeds x 1500 epochs x 30 episodes, evaluation of both modes every
epoch), and its scaling with seeds and threads.

    python benchmarks/engine_speed.py [--steps 40000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np
from numba import njit

import crl_sb3  # noqa: F401  (registers the env)
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.kernel_inputs import session_models
from crl_sb3.priors import oracle_prior
from crl_sb3.qlearning import QLearning

#: the single run the engine and the minimal loop both train: rl, no evaluation
SINGLE = RunSpec("rl", seed=0, epochs=1000, episodes_per_epoch=30, eval_episodes=0)


def plain_loop(steps: int, seed: int = 0) -> float:
    # the bare env: this loop applies the rule itself (the shield's wrapper layer would only slow the baseline)
    env = gym.make("ReminiscenceTherapy-v0", shield=False)
    rng = np.random.default_rng([seed, 1])
    q = np.zeros((18, 7))
    obs, info = env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        if info["neg_streak"] >= 2 or info["conf_streak"] >= 2:
            a = 6
        elif rng.random() < 0.1:
            a = int(rng.integers(0, 6))
        else:
            a = int(q[obs, :6].argmax())
        nxt, r, terminated, truncated, info = env.step(a)
        target = r if terminated else r + 0.95 * q[nxt, :6].max()
        q[obs, a] += 0.05 * (target - q[obs, a])
        obs = nxt
        if terminated or truncated:
            obs, info = env.reset()
    return steps / (time.perf_counter() - start)


@njit(cache=True)
def _bits(x: np.uint64) -> tuple[np.uint64, np.uint64]:
    x += np.uint64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x, z ^ (z >> np.uint64(31))


@njit(cache=True)
def minimal_loop(cum, choice_cum, reward, events, is_neg, is_conf, seed, episodes, w_rl, alpha, gamma):
    """The ``rl`` run of ``SINGLE``, written out: the default rule (k = 2, 2), 50 rounds, 15 triggers."""
    q = np.zeros((18, 7))
    x = np.uint64(seed)
    steps = 0
    for _ in range(episodes):
        s, rnd, triggers, neg, conf = 2, 0, 1, 0, 0  # the start state NR_Neu_No
        while True:
            if neg >= 2 or conf >= 2:
                a = 6
            else:
                x, z = _bits(x)
                coin = float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)
                x, z = _bits(x)
                random_action = np.int64(z % np.uint64(6))
                if coin < w_rl:
                    a = 0
                    for b in range(1, 6):
                        if q[s, b] > q[s, a]:
                            a = b
                else:
                    a = random_action
            x, z = _bits(x)
            u = float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            stop, new_trigger, all_used = False, False, False
            if a != 6:
                s1 = 17
                for j in range(18):
                    if u < cum[s, a, j]:
                        s1 = j
                        break
            else:
                outcome = 2
                for j in range(3):
                    if u < choice_cum[s, j]:
                        outcome = j
                        break
                s1 = s
                if outcome == 0:
                    stop = True
                elif outcome == 1:
                    if triggers < 15:
                        triggers, s1, new_trigger = triggers + 1, 2, True
                    else:
                        all_used = True
            rnd += 1
            if a == 6:
                neg, conf = 0, 0
            else:
                neg = neg + 1 if is_neg[s1] else 0
                conf = conf + 1 if is_conf[s1] else 0
            goal = all_used or (rnd >= 50 and not stop)
            r = reward[s1, a]
            if new_trigger:
                r += events[0]
            if stop:
                r += events[1]
            if goal:
                r += events[2]
            done = stop or goal
            if done:
                target = r
            else:
                if neg >= 2 or conf >= 2:
                    value = q[s1, 6]
                else:
                    value = q[s1, 0]
                    for b in range(1, 6):
                        if q[s1, b] > value:
                            value = q[s1, b]
                target = r + gamma * value
            q[s, a] += alpha * (target - q[s, a])
            steps += 1
            s = s1
            if done:
                break
    return q, steps


def minimal_vs_engine(rounds: int) -> tuple[list[float], float, float]:
    """Per round, the CPU seconds of the minimal loop over the engine's (``SINGLE`` on one thread);
    and the last round's rates (steps/s) of both."""
    _, m = session_models([SINGLE])
    seed = np.random.SeedSequence(SINGLE.seed).generate_state(2, dtype=np.uint64)[0]
    args = (m.cum[0], m.choice_cum[0], m.reward[0], m.events[0], m.is_neg, m.is_conf, seed,
            SINGLE.epochs * SINGLE.episodes_per_epoch, 0.9, SINGLE.learning_rate, SINGLE.gamma)  # fmt: skip
    minimal_loop(*args)
    ratios = []
    for _ in range(rounds):
        start = time.process_time()
        q, steps = minimal_loop(*args)
        t_minimal = time.process_time() - start
        start = time.process_time()
        result = run([SINGLE], n_threads=1)
        t_engine = time.process_time() - start
        assert np.array_equal(q, result.q_tables[0]), "the minimal loop is not the engine's run"
        ratios.append(t_minimal / t_engine)
    return ratios, steps / t_minimal, steps / t_engine


def reference(steps: int) -> float:
    model = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), seed=0)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def engine(specs: list[RunSpec], threads: int | None = None) -> tuple[float, float]:
    result = run(specs, n_threads=threads)
    return float(result.steps.sum()) / result.seconds, result.seconds


def _spread(values: list[float]) -> str:
    return f"median {np.median(values):.2f} (rounds {min(values):.2f}-{max(values):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    prior = oracle_prior()
    run([RunSpec("rl", epochs=1, episodes_per_epoch=1, eval_episodes=1)])  # compile once, outside the timings
    plain = plain_loop(args.steps)
    ref = reference(args.steps // 4)
    ratios, minimal, single = minimal_vs_engine(args.rounds)
    protocol = [RunSpec(m, seed=s, prior=prior) for m in ("rl", "dag", "crl_static", "crl_dynamic") for s in range(10)]
    full, seconds = engine(protocol)
    print(f"plain Python loop       {plain:>14,.0f} training steps/s")
    print(f"reference (SB3 QLearning){ref:>13,.0f} training steps/s")
    print(f"minimal numba loop      {minimal:>14,.0f} training steps/s (CPU time, last round)")
    print(
        f"engine, 1 run, 1 thread {single:>14,.0f} training steps/s  = {single / plain:,.0f}x plain, "
        f"{single / ref:,.0f}x reference (CPU time, last round)"
    )
    print(f"engine / minimal loop, 1 run: {_spread(ratios)}  (target >= 0.8)")
    print(
        f"engine, paper protocol  {full:>14,.0f} training steps/s  = {full / plain:,.0f}x plain "
        f"(evaluation steps not counted)"
    )
    threads = numba.get_num_threads()
    print(f"paper protocol (4 methods x 10 seeds, both modes every epoch): {seconds:.1f} s on {threads} threads")
    half = [RunSpec(m, seed=s, prior=prior) for m in ("rl", "dag", "crl_static", "crl_dynamic") for s in range(5)]
    speedups, t_half, t_one = [], 0.0, 0.0
    for _ in range(args.rounds):
        _, t_one = engine(half, threads=1)
        _, t_half = engine(half)
        speedups.append(t_one / t_half)
    print(
        f"scaling: 5 seeds {t_half:.1f} s vs 10 seeds {seconds:.1f} s (x{seconds / t_half:.2f}); "
        f"5 seeds on 1 thread {t_one:.1f} s vs {threads} threads (last round)"
    )
    print(f"speed-up, {threads} threads over 1: {_spread(speedups)}  (target >= 1.7 on 2)")


if __name__ == "__main__":
    main()
