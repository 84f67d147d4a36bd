"""CRL on CartPole-v1 (``Box`` observations): SB3 DQN vs the same DQN routed through a prior.

Three arms, all with the rl-zoo3 tuned DQN hyperparameters for CartPole-v1:

* ``dqn`` -- plain ``stable_baselines3.DQN`` (its own epsilon-greedy);
* ``crl_heuristic`` -- ``crl_sb3.wrap(DQN(...), prior=heuristic, method="crl_dynamic")``, the prior
  a callable: push the cart the way the pole is falling;
* ``crl_guide`` -- the same with a weak pre-trained SB3 model as the prior (a guide policy: a PPO
  trained for a few thousand steps, saved and loaded).

The figure: training steps until the mean return of ``--eval-episodes`` evaluation episodes
(``evaluate_policy``, a separate env, the learner's greedy action) first reaches 475, evaluated
every ``--eval-every`` steps; "not reached" within the budget otherwise.

    python examples/cartpole_crl.py --seeds 5 --budget 50000
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from plugin_helpers import summary
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import crl_sb3

TARGET = 475.0
#: rl-zoo3's hyperparams/dqn.yml, CartPole-v1 (n_timesteps 5e4)
ZOO_DQN: dict[str, Any] = {
    "learning_rate": 2.3e-3,
    "batch_size": 64,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "gamma": 0.99,
    "target_update_interval": 10,
    "train_freq": 256,
    "gradient_steps": 128,
    "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04,
    "policy_kwargs": {"net_arch": [256, 256]},
}
ARMS = ("dqn", "crl_heuristic", "crl_guide")


def heuristic(obs: np.ndarray) -> int:
    """Push right (1) when the pole leans or turns right, else left (0)."""
    return int(obs[2] + 0.5 * obs[3] > 0)


def guide_policy(path: str | Path, steps: int = 4096, seed: int = 100) -> PPO:
    """A weak guide: PPO trained for ``steps`` steps, saved at ``path`` (loaded if it is there)."""
    path = Path(path)
    if not path.with_suffix(".zip").exists():
        # n_steps: one rollout per update, so that a short budget is really short (PPO's default is 2048)
        ppo = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=min(2048, steps), seed=seed, device="cpu")
        ppo.learn(steps).save(path)
    return PPO.load(path, device="cpu")


class StepsToTarget(BaseCallback):
    """Every ``every`` steps, the mean return of ``n`` evaluation episodes; stops at the target.

    :param every: training steps between evaluations.
    :param n: evaluation episodes, run side by side in ``n`` envs.
    :param seed: seed of the evaluation envs.
    :param stop: stop training once the target is reached.
    """

    def __init__(self, every: int, n: int, seed: int, stop: bool = True) -> None:
        super().__init__()
        self.every, self.stop = every, stop
        self.eval_env = make_vec_env("CartPole-v1", n_envs=n, seed=seed)
        self.curve: list[tuple[int, float]] = []

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every:
            return True
        n = self.eval_env.num_envs
        mean, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=n, warn=False)
        self.curve.append((self.num_timesteps, float(mean)))
        return not (self.stop and mean >= TARGET)


def make_model(
    arm: str, seed: int, guide: BaseAlgorithm | None = None, env: Any = None, **overrides: Any
) -> BaseAlgorithm:
    """The learner of an arm: a zoo-tuned DQN, plain or wrapped with CRL routing.

    :param arm: one of ``ARMS``.
    :param seed: seeds the env, SB3 and the router.
    :param guide: the guide policy (``crl_guide``).
    :param env: the training env (default ``gym.make("CartPole-v1")``).
    :param overrides: DQN arguments that replace the zoo's (the tests train a smaller network).
    """
    env = env if env is not None else gym.make("CartPole-v1")
    model = DQN("MlpPolicy", env, seed=seed, device="cpu", **{**ZOO_DQN, **overrides})
    if arm == "dqn":
        return model
    prior = heuristic if arm == "crl_heuristic" else guide
    return crl_sb3.wrap(model, prior=prior, method="crl_dynamic")


def run(arm: str, seed: int, budget: int, guide: BaseAlgorithm | None, every: int, n_eval: int) -> dict[str, Any]:
    """One training run: its evaluation curve and the steps it took to reach the target."""
    model = make_model(arm, seed, guide)
    evaluation = StepsToTarget(every, n_eval, seed=10_000 + seed)
    model.learn(budget, callback=evaluation)
    reached = [t for t, r in evaluation.curve if r >= TARGET]
    return {"curve": evaluation.curve, "steps_to_target": float(reached[0]) if reached else float("inf")}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--budget", type=int, default=50_000, help="training steps per run (the zoo's 5e4)")
    parser.add_argument("--eval-every", type=int, default=2500)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    parser.add_argument("--guide", default="cartpole_guide", help="where the guide policy is saved")
    parser.add_argument("--guide-steps", type=int, default=4096)
    args = parser.parse_args(argv)
    th.set_num_threads(1)  # small networks: one thread is as fast, and leaves the other cores alone
    guide = guide_policy(args.guide, args.guide_steps) if "crl_guide" in args.arms else None
    if guide is not None:
        mean, std = evaluate_policy(guide, make_vec_env("CartPole-v1", n_envs=20, seed=99), 20)
        print(f"guide policy (PPO, {args.guide_steps} steps): mean return {mean:.0f} ± {std:.0f} over 20 episodes")
    start = time.perf_counter()
    scores = {
        arm: [
            run(arm, seed, args.budget, guide, args.eval_every, args.eval_episodes)["steps_to_target"]
            for seed in range(args.seeds)
        ]
        for arm in args.arms
    }
    print(
        f"CartPole-v1, budget {args.budget} steps, evaluation every {args.eval_every} ({args.eval_episodes} episodes)"
    )
    print(summary(scores, f"steps to {TARGET:.0f}", baseline="dqn" if "dqn" in scores else None))
    print(f"wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
