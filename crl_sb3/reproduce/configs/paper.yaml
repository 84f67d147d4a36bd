# The paper's protocol (crl-paper.tex "Training Details"; SPEC §5-6).
# `crl-sb3 reproduce --config experiments/configs/paper.yaml --out results/paper`
# Every key is validated on load; unknown keys are errors. docs/reproduction.md explains each choice.
name: paper
seed: 0                 # seeds data collection, discovery, cross-fitting and the bootstrap
persona: default        # the calibrated default patient
prior: learned          # learned: the causal stage's prior; oracle: the exact best immediate-reward action
methods: [rl, dag, crl_static, crl_dynamic]

causal:
  steps: 20000          # random-policy transitions with the safety rule on
  alpha: 0.01           # PC's significance level (G-squared test)
  refute_simulations: 5 # placebo and subset refuters per action
  identify_with: pc     # the graph DoWhy identifies the effects on
  figure_graph: lingam  # the paper draws LiNGAM's DAG

tabular:
  seeds: 10
  epochs: 1500
  episodes_per_epoch: 30
  learning_rate: 0.05
  gamma: 0.95
  exploration: 0.1      # the random branch: 1 - w_RL - w_DAG

evaluation:
  modes: [rl_only, strategy]
  episodes_per_epoch: 30  # evaluation episodes of each epoch's final policy, per mode
  final_episodes: 100     # the final evaluation of the trained policy, per mode

statistics:
  bootstrap_reps: 2000
  confidence: 0.95
  smoothing_window: 30    # the paper's sliding window
  early_epochs: 200       # the paper's "first 200 epochs" view
  jumpstart_epochs: 10
  threshold_fraction: 0.9 # episodes until the smoothed return first reaches 90% of the optimal value
  final_epochs: 100

dqn:                      # CRLDQN at a budget for 2 cores (docs/reproduction.md)
  enabled: true
  seeds: 5
  epochs: 40
  episodes_per_epoch: 30
  eval_episodes: 10
  final_episodes: 100
  hyperparameters: {}     # overrides of crl_sb3.harness.DQN_DEFAULTS

sweep:                    # one factor at a time around the settings above
  enabled: true
  seeds: 10
  epochs: 1500
  factors:
    lambda_stop: [-100.0, -300.0]
    delta: [0.25, 1.0]
    lambda_goal: [5.0, 30.0]
    learning_rate: [0.02, 0.1]
    gamma: [0.9, 0.99]
    exploration: [0.05, 0.2]
    dynamic_start: [[0.1, 0.8], [0.4, 0.5]]
    dynamic_end: [[0.5, 0.4], [0.9, 0.0]]

executor:
  kind: local             # local processes; `ray` with --executor ray
  workers: 2
  address: null           # a Ray cluster address; null starts a local Ray instance

tensorboard: true
