# RL Zoo hyperparameters of the tabular QLearning (crl_sb3.QLearning) on ReminiscenceTherapy-v0:
# the paper's learning rate and discount, and the CRL keys (docs/zoo.md).
#   python -m crl_sb3.zoo train --algo qlearning --env ReminiscenceTherapy-v0
ReminiscenceTherapy-v0:
  n_timesteps: !!float 1e5
  policy: 'TabularPolicy'
  learning_rate: 0.05
  gamma: 0.95
  method: crl_dynamic
  prior: oracle
  rule: default
