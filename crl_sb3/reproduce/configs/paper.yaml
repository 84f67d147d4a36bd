# The paper's protocol (crl-paper.tex "Training Details"; SPEC §5-6).
# `crl-sb3 reproduce --config experiments/configs/paper.yaml --out results/paper`
# Every key is validated on load; unknown keys are errors. docs/reproduction.md explains each choice.
name: paper
seed: 0                 # seeds data collection, discovery, cross-fitting and the bootstrap
persona: default        # the calibrated default patient
prior: learned          # learned: the causal stage's prior; oracle: the exact best immediate-reward action
methods: [rl, dag, crl_static, crl_dynamic]
learners: [corrected, paper]  # corrected: the forced bootstrap (primary); paper: Algorithm 1's max (docs/reproduction.md)
other_learners:         # the paper learner at a reduced budget: both at full size break the 30 minutes
  tabular_seeds: 20
  dqn_seeds: 10
  dqn_epochs: 300

causal:
  steps: 20000          # random-policy transitions with the safety rule on
  alpha: 0.01           # PC's significance level (G-squared test)
  refute_simulations: 5 # placebo and subset refuters per action
  identify_with: pc     # the graph DoWhy identifies the effects on
  figure_graph: lingam  # the paper draws LiNGAM's DAG

tabular:
  seeds: 100            # ours, the default for verdicts; the paper's 10 are its first 10 (statistics.verdict_seeds)
  epochs: 1500
  episodes_per_epoch: 30
  learning_rate: 0.05
  gamma: 0.95
  exploration: 0.1      # the random branch: 1 - w_RL - w_DAG

evaluation:
  modes: [rl_only, strategy]
  episodes_per_epoch: 30  # evaluation episodes of each epoch's final policy, per mode
  final_episodes: 100     # the final evaluation of the trained policy, per mode
  exact: true             # every epoch's policy valued exactly from the session model (the verdicts use it)
  exact_share_seeds: 10   # final policies' exact return shares (~1 s each): the first 10 seeds of each method

statistics:
  bootstrap_reps: 2000
  confidence: 0.95
  smoothing_window: 30    # the paper's sliding window
  early_epochs: 200       # the paper's "first 200 epochs" view
  jumpstart_epochs: 10
  threshold_fraction: 0.9 # episodes until the smoothed return first reaches 90% of the optimal value
  final_epochs: 100
  verdict_seeds: [10]     # verdicts also at the paper's 10 seeds (the leading 10 of the 100)

dqn:                      # the paper's full budget on the batched DQN engine (docs/reproduction.md)
  enabled: true
  engine: batched         # all 40 runs in lockstep; `--dqn-engine sb3` runs CRLDQN through SB3 instead
  seeds: 10               # the paper's
  epochs: 1500
  episodes_per_epoch: 30
  eval_episodes: 30       # the paper's Monte-Carlo evaluation per epoch and mode (the verdicts use the exact values)
  final_episodes: 100
  hyperparameters: {}     # overrides of crl_sb3.common.methods.DQN_DEFAULTS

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

ablations:                # the prior misspecified, the rule off, transfer, occupancy (docs/ablations.md)
  enabled: true
  seeds: 20
  priors: [reported, random, adversarial, permuted_dag, world_model]
  rule_off: true
  transfer: [mild, moderate, severe, ensemble]

ensemble:                 # every claim on each admissible simulator fit (docs/env.md)
  enabled: true
  seeds: 10
  personas: null          # every shipped fit

world_model:              # the causal world model: the exact value of its plan vs the logged data (docs/world-model.md)
  enabled: true
  seeds: 20
  sizes: [250, 500, 1000, 2000, 3500, 5000, 10000, 20000]
  alpha: 1.0              # Dirichlet pseudo-counts per value of every cell
  min_count: 5            # a parent configuration with fewer rows backs off to fewer parents
  learner_epochs: 1500     # crl_model and dyna on the engine (episodes to 90% of J*); 0: not run
  logged_rows: 1000       # crl_model's world model is fitted on this many logged rows (counted in its episodes)
  planning_steps: 10      # dyna: model updates per real step
  ensemble: true          # the failure claim with the multi-step prior on every ensemble fit
  charged_seeds: 10       # the comparison charged in full (discovery data counted); 0: not run
  alpha_grid: [0.03, 0.1, 0.3, 1.0, 3.0]   # every model's alpha chosen by held-out likelihood from these
  holdout_every: 5        # one session in 5 held out for that choice
  rl_epochs: 1500         # RL with both bootstraps (forced, max) on the engine; 0: not run
  cross_persona: confusion-mood   # repeated on the persona with a strong cross-factor effect; null: not run

replications:             # full replications: each its own data, graph, prior and runs (docs/reproduction.md)
  enabled: true
  seeds: 20               # each collects, discovers, estimates, builds its prior and trains the four methods
  causal_steps: null      # causal.steps (20,000), as the shared discovery
  refute: false           # skipped: the refuters run after the CATE table and never change it or the prior

executor:
  kind: local             # local processes; `ray` with --executor ray
  workers: 2
  address: null           # a Ray cluster address; null starts a local Ray instance

tensorboard: true
