# RL Zoo hyperparameters of CRLQRDQN (crl_sb3.dqn.crl_qrdqn.CRLQRDQN) on ReminiscenceTherapy-v0:
# DQN's values of crl_sb3.common.methods.DQN_DEFAULTS, QR-DQN's quantiles, and the CRL keys (docs/zoo.md).
#   python -m crl_sb3.zoo train --algo crl_qrdqn --env ReminiscenceTherapy-v0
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
  policy_kwargs: "dict(net_arch=[64, 64])"
  method: crl_dynamic
  prior: oracle
  rule: default
