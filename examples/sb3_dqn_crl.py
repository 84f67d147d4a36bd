"""A Stable-Baselines3 DQN script on ReminiscenceTherapy-v0 (see docs/sb3.md)."""

import sys

import gymnasium as gym
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy

import crl_sb3  # noqa: F401  (registers ReminiscenceTherapy-v0)

timesteps = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
env = gym.make("ReminiscenceTherapy-v0")
model = DQN("MlpPolicy", env, learning_starts=500, seed=0, tensorboard_log="runs/")
model = crl_sb3.wrap(model, prior=crl_sb3.learned_prior(), method="crl_dynamic")  # CRL line 1 and 2
model.learn(total_timesteps=timesteps, callback=crl_sb3.CRLCallback())
mean, std = evaluate_policy(model, gym.make("ReminiscenceTherapy-v0"), n_eval_episodes=20)
print(f"mean return {mean:.1f} ± {std:.1f}")
