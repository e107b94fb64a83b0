"""The algorithm table: every learner ``train.py`` can run, one row each.

A row (:class:`Algorithm`) names the algorithm (the ``train.algo`` value and the name of its
YAML section), where its class lives (a ``"module:Class"`` entry point, imported when first
used), its hyperparameter dataclass, whether it learns on-policy (rollouts of
``n_steps * n_envs``) or off-policy (a replay buffer, saved with every checkpoint), and two
builders: SB3's ``policy_kwargs`` and the constructor's other keyword arguments, both from
the config section. Everything else reads the table: the run config
(:mod:`agents.config`: one section per row, ``train.algo``'s choices), the factory
(:func:`agents.factory.make_model`, :func:`agents.factory.load_model`) and training (the
early checkpoint, the replay buffer on resume).

Adding an SB3 or sb3-contrib algorithm is its config dataclass and one row in
:data:`ALGORITHMS`. The dataclass's fields are named as the algorithm's constructor
arguments; :func:`sb3_arguments` passes them through, except those a row's builders turn into
something else (``net_arch`` into ``policy_kwargs``, ``action_noise_std`` into an action-noise
object). Every field has a docstring and, where it matters, its range (:func:`setting`), so a
config file is checked before anything runs.
"""
from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from rehab_envs.config import setting

from .program_policy import FEATURE_NAMES


# ------------------------------------------------------------------- hyperparameters
@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (stable-baselines3 names)."""

    learning_rate: float = setting(6e-4, gt=0.0, le=1.0)
    """Adam step size."""
    n_steps: int = setting(256, ge=2)
    """Steps per env per rollout (rollout = n_steps * n_envs)."""
    batch_size: int = setting(64, ge=2)
    """Minibatch size of the PPO update."""
    n_epochs: int = setting(10, ge=1, le=100)
    """Passes over each rollout."""
    gamma: float = setting(0.98, gt=0.0, le=1.0)
    """Discount factor (0.98: horizon ~50 actions = 5 s, shorter than the ~160-step episode)."""
    gae_lambda: float = setting(0.95, ge=0.0, le=1.0)
    """GAE lambda."""
    clip_range: float = setting(0.2, gt=0.0, le=1.0)
    """PPO ratio clip."""
    ent_coef: float = setting(0.0, ge=0.0, le=1.0)
    """Entropy bonus weight."""
    vf_coef: float = setting(0.5, ge=0.0, le=10.0)
    """Value-loss weight."""
    max_grad_norm: float = setting(0.5, gt=0.0)
    """Gradient clipping norm."""
    log_std_init: float = setting(-0.5, ge=-10.0, le=2.0)
    """Initial log std of the Gaussian policy (action space is [-1, 1])."""
    net_arch: list[int] = setting(lambda: [64, 64], factory=True)
    """Hidden layer sizes of the policy and the value net (separate nets)."""
    activation: str = setting("tanh", choices=("tanh", "relu"))
    """Hidden activation."""


@dataclass(frozen=True)
class RecurrentPPOConfig(PPOConfig):
    """RecurrentPPO (sb3-contrib): PPO's hyperparameters and an LSTM in front of the policy
    and value heads, so the policy can keep what the last actions' errors were."""

    lstm_hidden_size: int = setting(32, ge=1, le=4096)
    """Units of the LSTM."""
    n_lstm_layers: int = setting(1, ge=1, le=8)
    """Stacked LSTM layers."""
    shared_lstm: bool = False
    """One LSTM for the actor and the critic (else the critic has its own, see
    ``enable_critic_lstm``)."""
    enable_critic_lstm: bool = True
    """The critic has its own LSTM (when ``shared_lstm`` is false); else it sees the
    observation through a feed-forward net."""


@dataclass(frozen=True)
class OffPolicyConfig:
    """What SAC and TD3 share (stable-baselines3 names)."""

    learning_rate: float = setting(3e-4, gt=0.0, le=1.0)
    """Adam step size."""
    buffer_size: int = setting(200_000, ge=1)
    """Replay buffer capacity (transitions)."""
    learning_starts: int = setting(1000, ge=0)
    """Random-action steps before the first update."""
    batch_size: int = setting(256, ge=1)
    """Minibatch size."""
    tau: float = setting(0.005, gt=0.0, le=1.0)
    """Target-network Polyak coefficient."""
    gamma: float = setting(0.98, gt=0.0, le=1.0)
    """Discount factor."""
    train_freq: int = setting(1, ge=1)
    """Update every this many steps (per env)."""
    gradient_steps: int = setting(1, ge=1)
    """Gradient steps per update."""
    net_arch: list[int] = setting(lambda: [64, 64], factory=True)
    """Hidden layer sizes of actor and critics."""


@dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC hyperparameters: the off-policy ones and the entropy coefficient."""

    ent_coef: float = setting(0.1, gt=0.0, le=10.0)
    """Entropy coefficient: the initial value when ``ent_coef_auto``, else the fixed value."""
    ent_coef_auto: bool = True
    """Learn the entropy coefficient (SB3 ``ent_coef="auto_<ent_coef>"``)."""


@dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    """TD3 hyperparameters: the off-policy ones, the delayed actor and the exploration noise."""

    learning_rate: float = setting(1e-3, gt=0.0, le=1.0)
    """Adam step size."""
    policy_delay: int = setting(2, ge=1)
    """Actor update every this many critic updates."""
    action_noise_std: float = setting(0.1, ge=0.0, le=2.0)
    """Std of the Gaussian exploration noise (action units, range [-1, 1])."""


@dataclass(frozen=True)
class ARSConfig:
    """ARS for program envs (:mod:`agents.program_search`: a linear policy on named
    features of the program observation, augmented random search with common random
    numbers within an update). Programs per update: 2 x ``n_directions`` x
    ``patients_per_update``."""

    features: list[str] = setting(lambda: ["bias", "log_e0", "progress"], factory=True,
                                  choices=FEATURE_NAMES)
    """The policy's inputs (:data:`agents.program_search.FEATURES`); one weight each."""
    n_directions: int = setting(2, ge=1, le=64)
    """Random directions per update (N; each scored at +nu and -nu)."""
    top_directions: int = setting(2, ge=1, le=64)
    """Directions that step (b <= N: those with the best max(r+, r-))."""
    patients_per_update: int = setting(16, ge=1, le=1000)
    """Training patients (with their noise seeds) every candidate of an update runs: the
    common random numbers (M)."""
    step_size: float = setting(0.2, gt=0.0, le=10.0)
    """alpha: the step is alpha / (b sigma_R) sum (r+ - r-) delta (weight units)."""
    exploration_std: float = setting(0.3, gt=0.0, le=10.0)
    """nu: the perturbation of the weights (the features are O(1), the action in [-1, 1])."""


# --------------------------------------------------------------------------- builders
def sb3_arguments(section, *, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The fields of a hyperparameter section as constructor keyword arguments (their
    names are SB3's), without those in ``skip``."""
    return {f.name: getattr(section, f.name) for f in dataclasses.fields(section)
            if f.name not in skip}


def _ppo_policy_kwargs(a: PPOConfig) -> dict:
    import torch.nn as nn

    act = {"tanh": nn.Tanh, "relu": nn.ReLU}[a.activation]
    return dict(net_arch=dict(pi=list(a.net_arch), vf=list(a.net_arch)), activation_fn=act,
                log_std_init=a.log_std_init)


def _ppo_arguments(a: PPOConfig, env) -> dict:
    return sb3_arguments(a, skip=("net_arch", "activation", "log_std_init"))


_LSTM_FIELDS = ("lstm_hidden_size", "n_lstm_layers", "shared_lstm", "enable_critic_lstm")


def _recurrent_ppo_policy_kwargs(a: RecurrentPPOConfig) -> dict:
    return dict(_ppo_policy_kwargs(a), **{k: getattr(a, k) for k in _LSTM_FIELDS})


def _recurrent_ppo_arguments(a: RecurrentPPOConfig, env) -> dict:
    return sb3_arguments(a, skip=("net_arch", "activation", "log_std_init", *_LSTM_FIELDS))


def _mlp_policy_kwargs(a) -> dict:
    return dict(net_arch=list(a.net_arch))


def _sac_arguments(a: SACConfig, env) -> dict:
    kw = sb3_arguments(a, skip=("net_arch", "ent_coef_auto"))
    kw["ent_coef"] = f"auto_{a.ent_coef:g}" if a.ent_coef_auto else a.ent_coef
    return kw


def _td3_arguments(a: TD3Config, env) -> dict:
    from stable_baselines3.common.noise import NormalActionNoise

    kw = sb3_arguments(a, skip=("net_arch", "action_noise_std"))
    k = env.action_space.shape[0]
    kw["action_noise"] = NormalActionNoise(np.zeros(k), a.action_noise_std * np.ones(k))
    return kw


# ------------------------------------------------------------------------------ table
@dataclass(frozen=True)
class Algorithm:
    """One learner of the table (module docstring)."""

    name: str
    """``train.algo`` value and the name of the config section of its hyperparameters."""
    entry_point: str
    """``"module:Class"`` of the SB3-style algorithm class (imported on first use; a module
    starting with ``.`` is a sibling in this package, ``agents`` or ``rehab_agents``)."""
    config: type
    """Its hyperparameter dataclass (fields named as the constructor's arguments)."""
    on_policy: bool
    """Rollouts of ``n_steps * n_envs`` (the section has ``n_steps`` and ``batch_size``),
    else off-policy (a replay buffer, saved with checkpoints; ``learning_starts``)."""
    policy_kwargs: Callable[[Any], dict]
    """The section -> SB3's ``policy_kwargs``."""
    arguments: Callable[[Any, Any], dict]
    """``(section, env)`` -> the constructor's other keyword arguments."""
    policy: str = "MlpPolicy"
    """SB3 policy name."""
    trainer: str | None = None
    """A learner that is not an SB3 algorithm: ``"module:function"`` training a run,
    ``(cfg, run_dir, resume, prog) -> exit status``; it writes its own model files and
    ``loader`` reads them (``None``: SB3's ``learn`` under :func:`agents.train.train`)."""
    loader: str | None = None
    """With ``trainer``: ``"module:function"`` ``(run_dir, cfg, env, which) -> (policy,
    model path)`` (:func:`agents.factory.load_policy` calls it)."""
    programs_only: bool = False
    """The learner trains program envs only (one step = one session)."""

    def load(self, what: str):
        """The ``trainer`` or ``loader`` function."""
        module, _, fn = getattr(self, what).partition(":")
        return getattr(importlib.import_module(module, __package__), fn)

    def load_class(self):
        """The algorithm class (``ValueError`` naming the package if it is missing)."""
        module, _, cls = self.entry_point.partition(":")
        try:
            return getattr(importlib.import_module(module, __package__), cls)
        except ImportError as e:
            raise ValueError(f"algorithm {self.name!r} needs {module.split('.')[0]!r}, which "
                             f"cannot be imported ({e}); pip install it") from None

    def first_update_at(self, section, n_envs: int) -> int:
        if self.trainer is not None:
            raise ValueError(f"{self.name} is not an SB3 algorithm (it has no updates in "
                             f"env steps)")
        """Timesteps at the end of the first update: PPO's first rollout of ``n_steps *
        n_envs``; an off-policy algorithm's first gradient step, after ``learning_starts``."""
        if self.on_policy:
            return section.n_steps * n_envs
        return section.learning_starts + 1

    def check(self, section, n_envs: int, where: str) -> None:
        """Checks that involve the training run (``ValueError`` naming the key)."""
        if self.name == "ars" and section.top_directions > section.n_directions:
            raise ValueError(f"{where}: ars.top_directions must be <= ars.n_directions "
                             f"({section.n_directions}), got {section.top_directions}")
        if self.name == "ars" and len(set(section.features)) != len(section.features):
            raise ValueError(f"{where}: ars.features must not repeat a feature, got "
                             f"{list(section.features)}")
        if self.name == "ars" and not section.features:
            raise ValueError(f"{where}: ars.features must name at least one feature; "
                             f"allowed: {list(FEATURE_NAMES)}")
        if self.on_policy:
            rollout = section.n_steps * n_envs
            if section.batch_size > rollout:
                raise ValueError(f"{where}: {self.name}.batch_size must be <= {self.name}.n_steps "
                                 f"* train.n_envs ({rollout}), got {section.batch_size}")


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("ppo", "stable_baselines3:PPO", PPOConfig, on_policy=True,
              policy_kwargs=_ppo_policy_kwargs, arguments=_ppo_arguments),
    Algorithm("sac", "stable_baselines3:SAC", SACConfig, on_policy=False,
              policy_kwargs=_mlp_policy_kwargs, arguments=_sac_arguments),
    Algorithm("td3", "stable_baselines3:TD3", TD3Config, on_policy=False,
              policy_kwargs=_mlp_policy_kwargs, arguments=_td3_arguments),
    Algorithm("recurrent_ppo", "sb3_contrib:RecurrentPPO", RecurrentPPOConfig, on_policy=True,
              policy_kwargs=_recurrent_ppo_policy_kwargs, arguments=_recurrent_ppo_arguments,
              policy="MlpLstmPolicy"),
    Algorithm("ars", ".program_search:ARS", ARSConfig, on_policy=False,
              policy_kwargs=lambda a: {}, arguments=lambda a, env: {}, policy="linear",
              trainer=".program_search:train_run", loader=".program_search:load_policy",
              programs_only=True),
)}
"""Every algorithm ``train.algo`` may name, in config-section order."""


def algorithm(name: str) -> Algorithm:
    """The row of ``name`` (``ValueError`` listing the table otherwise)."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; allowed: {sorted(ALGORITHMS)}")
    return ALGORITHMS[name]
