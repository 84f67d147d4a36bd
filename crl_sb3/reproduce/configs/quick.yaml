# The paper's pipeline in a minute or two: every stage, figure and claim, at small budgets.
# Its verdicts are a smoke test, not evidence: the budgets are far below the paper's (docs/reproduction.md).
# `crl-sb3 reproduce --config quick --out results/quick`
name: quick
seed: 0
persona: default
prior: learned
methods: [rl, dag, crl_static, crl_dynamic]

causal:
  steps: 6000
  alpha: 0.01
  refute_simulations: 1
  identify_with: pc
  figure_graph: lingam

tabular:
  seeds: 10
  epochs: 200
  episodes_per_epoch: 30
  learning_rate: 0.05
  gamma: 0.95
  exploration: 0.1

evaluation:
  modes: [rl_only, strategy]
  episodes_per_epoch: 20
  final_episodes: 100
  exact: true
  exact_share_seeds: 2

statistics:
  bootstrap_reps: 1000
  confidence: 0.95
  smoothing_window: 30
  early_epochs: 50
  jumpstart_epochs: 10
  threshold_fraction: 0.9
  final_epochs: 50
  verdict_seeds: [5]

dqn:
  enabled: true
  seeds: 2
  epochs: 3
  episodes_per_epoch: 8
  eval_episodes: 3
  final_episodes: 10
  hyperparameters: {learning_starts: 100}

sweep:
  enabled: true
  seeds: 5
  epochs: 200
  factors:
    lambda_stop: [-100.0]
    delta: [1.0]
    learning_rate: [0.1]
    gamma: [0.9]
    exploration: [0.2]
    dynamic_start: [[0.1, 0.8]]
    dynamic_end: [[0.9, 0.0]]

ablations:
  enabled: true
  seeds: 2
  priors: [reported, adversarial, world_model]
  rule_off: true
  transfer: [severe, fit-02]

ensemble:
  enabled: true
  seeds: 3
  personas: [fit-01]

world_model:              # the causal world model's data-size experiment (docs/world-model.md)
  enabled: true
  seeds: 2
  sizes: [500, 2000]
  learner_epochs: 60
  logged_rows: 1000
  planning_steps: 10
  ensemble: true
  charged_seeds: 2
  alpha_grid: [0.03, 0.1, 0.3, 1.0, 3.0]
  holdout_every: 5
  rl_epochs: 60
  cross_persona: confusion-mood

replications:             # full replications: each its own data, graph, prior and runs (docs/reproduction.md)
  enabled: true
  seeds: 5                # paired with the shared-prior runs' leading 5 seeds (tabular@5)
  causal_steps: null      # causal.steps
  refute: false           # the refuters never change the prior

executor:
  kind: local
  workers: 2
  address: null

tensorboard: true
