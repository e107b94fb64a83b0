# Therapy program over FiveBarRegion-v0 (five-bar, region controller), the line in 10 s.
# One episode = one patient's course of 6 sessions; one step = one session (2 practice
# trials at the chosen help level, then an unassisted probe); the action is the session's
# help level, the reward the probe's improvement relative to the baseline probe
# (docs/programs.md). Every key is documented in rehab_envs/config.py and agents/config.py.
#
# What was chosen and why:
# - env.kwargs are ProgramSpec fields (sessions, trials, trial_s, history, ...) overriding
#   the registered program; {} = the registered settings. action_period_s/dt_s/task are
#   the base env's and are not used by a program.
# - train.vec_env dummy, action_mode absolute: a program env has no native vector env and
#   its action is a level, not a change.
# - budget: one program costs ~1 s of one core (benchmarks/bench_programs.py), so 6000
#   steps (1000 programs) are ~17-25 min of training on one core of this machine, under
#   the 30-minute goal; n_steps 24 x 2 envs = 8 programs per PPO update.
# - gamma 1.0: the return is the course's total gain (6 steps), nothing to discount.
# - evaluate: episodes = held-out patients (test cohort), search_patients = training
#   patients the baselines are fitted on; the oracle searches 9 schedules per patient.
env:
  id: rehab_envs/FiveBarRegionProgram-v0
  patient: mixed           # the base env's population (with its recovery parameters)
  task: null
  backend: analytic
  action_period_s: 0.1     # not used by a program (one action = one session)
  dt_s: 0.001              # not used by a program (the base env's 1 kHz step)
  reward_weights: {}
  kwargs: {}

train:
  algo: ppo
  timesteps: 6000
  seed: 0
  n_envs: 2
  vec_env: dummy
  vec_threads: 1
  torch_threads: 1
  normalize_obs: true
  normalize_reward: true
  checkpoint_freq: 1200
  eval_freq: 1200
  eval_episodes: 4
  train_patients: 1000
  progress_bar: false
  action_mode: absolute
  delta_rate_per_s: 1.0    # not used (absolute actions)
  eval_at_start: false      # the default: the untrained policy does not compete for the best model
  residual_scale: 0.5       # not used (absolute actions)
  residual_law: null        # not used (absolute actions)
  obs_history: 0            # not used: the program observation already holds the last 4 sessions

ppo:
  learning_rate: 0.0003
  n_steps: 24              # x 2 envs = 48 sessions = 8 programs per update
  batch_size: 24
  n_epochs: 10
  gamma: 1.0
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  log_std_init: -1.0
  net_arch: [64, 64]
  activation: tanh

evaluate:
  episodes: 24             # held-out patients (test cohort): what resolves a Δ of ~0.004 (docs/programs.md)
  search_patients: 4       # training patients the program baselines are fitted on
  # the program evaluation (rehab_envs/programs/evaluation.py) uses its own grids; these
  # keys of the single-episode evaluation are not used for a program
  sweep_points: 5
  search_points: 9
  families: [ct, region, aan]
  adaptive: true
  adaptive_forgetting: [0.9, 0.97, 1.0]
  adaptive_gain: [0.03, 0.1, 0.3]
  adaptive_search: grid      # not used (the program baselines search their own grids)
  headroom: false           # not used (the program evaluation runs its own oracle)
  headroom_constants: 6     # not used
  headroom_forgetting: [0.9, 1.0]  # not used
  headroom_gain: [0.03, 0.1, 0.3]  # not used
