"""Agents: the SB3 algorithm factory, constant-action baselines and training callbacks.

- :mod:`agents.factory`: environments (DummyVecEnv + VecNormalize, patient cohorts),
  PPO/SAC/TD3 from a :class:`rehab_envs.config.Config`, loading saved policies;
- :mod:`agents.baselines`: constant-action policies (paper setting, sweep, best constant
  found on training patients) behind SB3's ``predict(obs, deterministic=True)``, and the
  episode runner that evaluates learned and analytic policies alike;
- :mod:`agents.callbacks`: TensorBoard logging of every reward term and metric, atomic
  checkpoints, best-model evaluation.
"""
