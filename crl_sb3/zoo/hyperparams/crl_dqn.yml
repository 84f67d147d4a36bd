# RL Zoo hyperparameters of CRLDQN (crl_sb3.CRLDQN) on ReminiscenceTherapy-v0: DQN's values of
# crl_sb3.common.methods.DQN_DEFAULTS, and the CRL keys (docs/zoo.md). No exploration keys: the router's
# random branch explores (DQN's epsilon arguments are accepted and ignored).
#   python -m crl_sb3.zoo train --algo crl_dqn --env ReminiscenceTherapy-v0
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
  # rl | dag | crl_static | crl_dynamic
  method: crl_dynamic
  # oracle | discover (needs the causal extra) | path/to/prior.json | a list of 18 action indices
  prior: oracle
  # default (GiveChoice after 2 Neg or 2 confused turns) | auto (the same here; the env's mask
  # elsewhere) | null (no rule) | {k_neg: 3, k_conf: 2}
  rule: default

# Any Discrete-action env: the RL Zoo's tuned DQN values for CartPole-v1 (rl_zoo3's dqn.yml),
# routed with method rl (w_RL 0.9, random 0.1, in place of DQN's epsilon schedule). No prior
# (rl needs none); rule left to the constructor's default (auto: the env's own mask, if any).
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 2.3e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  policy_kwargs: "dict(net_arch=[256, 256])"
  method: rl
