# RL Zoo hyperparameters for ReminiscenceTherapy-v0 (plain DQN; see docs/sb3.md):
#   python -m rl_zoo3.train --algo dqn --env ReminiscenceTherapy-v0 --gym-packages crl_sb3 \
#       -conf experiments/rl_zoo/dqn.yml
ReminiscenceTherapy-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 50000
  learning_starts: 500
  batch_size: 64
  gamma: 0.95
  train_freq: 4
  target_update_interval: 1000
  exploration_fraction: 0.2
  exploration_final_eps: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
