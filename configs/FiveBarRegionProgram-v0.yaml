# Therapy program over FiveBarRegion-v0 (five-bar + arm, region controller), the line in 10 s.
# One episode = one patient's course of 6 sessions; one step = one session (2 practice
# trials, then an unassisted probe); the reward is the probe's improvement relative to
# the baseline probe (docs/programs.md). Every key is documented in rehab_envs/config.py
# and agents/config.py.
#
# What was chosen and why (issue 19, third round; numbers in docs/programs.md):
# - env.kwargs are ProgramSpec fields overriding the registered program. residual:
#   the action is a correction delta = 0.75 * a to the constant level h = 0.75
#   (h = clip(0.75 + delta, 0, 1)): the best non-oracle baseline on the 24 held-out
#   patients (mean return 0.0750; the oracle 0.0777, choosing h = 0.75 or 0 per patient,
#   hence the scale: a = -1 is h = 0).
# - train.algo ars (agents/program_search.py): a linear policy on [1, log2 e_0, progress],
#   zero at the start (= the residual's baseline, bitwise), fitted by random search whose
#   2 x 2 candidates of an update all run the same 16 training patients and noise seeds
#   (common random numbers): 64 programs = 384 sessions per update. The ppo section is
#   round 1's learner (--set train.algo=ppo), kept for the comparison.
# - budget: train.timesteps are training sessions; 3072 = 8 updates = 512 programs
#   + 16 validation programs per evaluation.
# - validation: 16 `val` patients at the start (the untrained policy, the baseline,
#   competes for the best model) and every 4 updates; select.margin_per_step 0:
#   the validation patients and noise are the same at every evaluation (paired), so the
#   higher mean wins.
# - train.vec_env dummy, action_mode absolute: a program env has no native vector env; its
#   action is the env's own (the residual's correction), not a change.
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
  kwargs: {residual: {help: 0.75, scale: 0.75}}   # the residual (above)

train:
  algo: ars
  timesteps: 3072
  seed: 0
  n_envs: 2                # ppo only
  vec_env: dummy
  vec_threads: 1
  torch_threads: 1
  normalize_obs: true      # ppo only (the ars features are fixed transforms)
  normalize_reward: true   # ppo only
  checkpoint_freq: 384     # every update (an ars checkpoint is a few hundred bytes)
  eval_freq: 1536
  eval_episodes: 16        # validation patients (val cohort)
  train_patients: 1000
  progress_bar: false
  action_mode: absolute
  delta_rate_per_s: 1.0    # not used (absolute actions)
  eval_at_start: true      # the untrained policy (the residual's baseline) competes for the best model
  residual_scale: 0.5      # not used (absolute actions)
  residual_law: null       # not used (absolute actions)
  obs_history: 0           # not used: the program observation already holds the last 4 sessions

select:
  margin_per_step: 0.0     # paired validation: the higher mean wins (above)

ars:
  features: [bias, log_e0, progress]
  n_directions: 2
  top_directions: 2
  patients_per_update: 16  # common random numbers: every candidate of an update runs these
  step_size: 0.2
  exploration_std: 0.3

# round 1's learner (train.algo: ppo, absolute actions: without the residual), kept for the comparison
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
