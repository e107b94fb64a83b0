# Five-bar rehabilitation robot + human arm (Peng et al.) with the computed-torque
# controller; the policy chooses the assistance gain g in [0, 1] every 0.1 s.
# Every key is documented in rehab_envs/config.py; unknown keys and out-of-range values are
# errors. `python train.py --env FiveBarCT-v0` trains on these settings (about 5 minutes on a 2-core
# laptop CPU); `--set key=value` overrides any key.
#
# What was chosen and why (shared by all 12 configs unless said otherwise):
# - population `mixed` (healthy to severe, every impairment): with one population the best
#   constant setting is near-optimal for everyone and there is nothing to adapt to.
# - episode = one task, 160 actions of 0.1 s; gamma 0.98 (a ~5 s horizon, shorter than
#   the episode: assistance pays off within seconds).
# - rollout n_steps 256 x 4 envs = 1024 steps (6.4 episodes) per PPO update.
# - budget 100000 steps: what fits in ~5 min of training on this machine for this plant's
#   loop cost (see the README's speed table).
# - action parametrisation: train.action_mode = delta, the learned policy *changes* the
#   assistance (by at most delta_rate_per_s = its whole range per second) instead of setting
#   it, as an assist-as-needed law does. Measured on FiveBarCT-v0 (100k steps, 20 held-out
#   mixed patients): delta 27.6 vs absolute 8.9 mean return (adaptive AAN law 30.4). And
#   env.kwargs.assist_rate_limit = 1.0 caps every policy's assistance change (analytic
#   baselines included) at its range per second: unfiltered policies chattered between low
#   and high assistance at 10 Hz, which no clinician would accept.
# - observation and reward normalisation (VecNormalize; statistics saved with the model).
env:
  id: rehab_envs/FiveBarCT-v0
  patient: mixed           # patient population sampled per episode (all impairments, healthy to severe)
  task: null               # the env's default task
  backend: analytic        # numba RK4 model; "mujoco" for the MuJoCo backend
  action_period_s: 0.1
  dt_s: 0.001
  reward_weights: {}       # {} = the env's default weights
  kwargs:
    assist_rate_limit: 1.0   # fraction of the assistance range per second (ours)

train:
  algo: ppo
  timesteps: 100000
  seed: 0
  n_envs: 4
  vec_env: native          # one vector env, every instance's loop in one compiled call (dummy: DummyVecEnv)
  vec_threads: 1           # threads of the native vector env (2 did not speed up PPO with 4 envs)
  torch_threads: 1
  normalize_obs: true
  normalize_reward: true
  checkpoint_freq: 10000
  eval_freq: 20000
  eval_at_start: true       # the untrained policy (residual: the law) competes for the best model
  eval_episodes: 12          # validation patients per evaluation (12, not 6: the best-model choice is less noisy; ~10-30 s more per run)
  train_patients: 1000
  progress_bar: true
  action_mode: residual  # tuned; delta: the policy changes the level, residual: it corrects the adaptive law's
  delta_rate_per_s: 1.0
  residual_scale: 1  # tuned
  residual_law: [0.07533789955465353, 1.7320508075688772]  # the adaptive law's [f, c], searched on training patients (the evaluation's search)
  obs_history: 0            # periods of summaries added to the observation (memory)

select:
  margin_per_step: 0.01     # a trained model replaces the timestep-0 one (residual: the law) only if it beats it on validation by 0.01 x episode steps

# tuned: benchmarks/tune.py, 6 trials (2 pruned) of 8000 steps on training patients, objective on validation patients;
#   best 30.06 (trial 1), median 27.53 over the 4 finished trials; 2026-12-17
#   a small study (6 trials < 20): these values are a starting point, not a converged optimum
# update cost (issue 21, benchmarks/train_cost.py, seeds 0-4, the best model on the 20 held-out
#   test patients evaluate.py uses, paired against the tuned batch_size 32 x 5 epochs):
#   batch_size 64 x 3 epochs cuts PPO's updates to ~0.25-0.35x (10 instead of 40 minibatches
#   per rollout), return -0.30, 95% CI [-0.89, +0.29] over the 100 seed x patient pairs: within
#   the +-1 equivalence margin fixed in advance, so adopted (over the 5 seeds alone the CI is
#   [-1.84, +1.25]; seeds 0-2 alone had given [-1.09, +0.68] on the pairs). batch_size 128 x 5
#   epochs was worse (-1.58 [-2.50, -0.66], seeds 0-1).
ppo:
  learning_rate: 0.000817  # tuned
  n_steps: 64  # tuned; x 4 envs per rollout
  batch_size: 64  # issue 21: 64 x 3 epochs, equivalent to the tuned 32 x 5 (note above)
  n_epochs: 3  # issue 21 (note above); the tuned value was 5
  gamma: 0.95  # tuned
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.000281  # tuned
  vf_coef: 0.5
  max_grad_norm: 0.5
  log_std_init: -0.5
  net_arch: [64, 64]  # tuned
  activation: tanh

sac:
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  ent_coef: 0.1
  ent_coef_auto: true
  net_arch: [64, 64]

td3:
  learning_rate: 0.001
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  action_noise_std: 0.1
  net_arch: [64, 64]

evaluate:
  # budgets sized for a ~2 min evaluation: the searches score every family's grid and the
  # adaptive law's (f, c) grid on training patients
  episodes: 20
  sweep_points: 3
  search_points: 9
  search_patients: 8
  families: [ct, region, aan]   # controller families compared on this plant and task
  adaptive: true           # the adaptive assist-as-needed law (Emken/Wolbrecht) as a baseline
  adaptive_forgetting: [0.7, 0.9, 0.97, 1.0]
  adaptive_gain: [0.03, 0.1, 0.3, 1.0]
  adaptive_search: interior   # the grid extended until its optimum is interior, then refined
  headroom: true           # per-patient hindsight oracles of the own law on the held-out patients
  headroom_constants: 6
  headroom_forgetting: [0.9, 1.0]
  headroom_gain: [0.03, 0.1, 0.3]
