# RL Zoo hyperparameters of sb3-contrib's plain QR-DQN on ReminiscenceTherapy-v0 (no router, no
# safety rule: see docs/zoo.md); DQN's values (crl_sb3.common.methods.DQN_DEFAULTS), QR-DQN's quantiles.
#   python -m crl_sb3.zoo train --algo qrdqn --env ReminiscenceTherapy-v0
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
