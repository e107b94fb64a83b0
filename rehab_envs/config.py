"""The one typed configuration of a training / evaluation run (``configs/*.yaml``).

A config is a frozen :class:`Config` made of one frozen dataclass per YAML section
(``env``, ``train``, ``ppo``, ``sac``, ``td3``, ``evaluate``). Every field has a type, a
default, a docstring (the string literal under it) and, where it matters, an allowed range
in its ``metadata``; :func:`load_config` checks all of them and raises
``ValueError("configs/x.yaml: ppo.learning_rate must be > 0, got -1")`` naming the file,
the key and what is allowed. Unknown keys are errors too (a typo must not silently fall
back to a default). Command-line overrides go through the same checks
(:func:`with_overrides`); nothing mutates a config at run time.

The resolved config of a run is written next to it as YAML (:func:`dump_config`), so that
``evaluate.py`` and ``train.py --resume`` rebuild exactly the same environment.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import yaml


def _f(default, *, gt=None, ge=None, lt=None, le=None, choices=None, factory=False):
    """A dataclass field with its allowed range kept beside it (one source of truth)."""
    meta = {k: v for k, v in dict(gt=gt, ge=ge, lt=lt, le=le, choices=choices).items()
            if v is not None}
    if factory:
        return field(default_factory=default, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class EnvConfig:
    """The environment every policy is trained and evaluated on."""

    id: str = "FiveBarCT-v0"
    """Environment id from ``rehab_envs.registry.ENVS`` (with or without the
    ``rehab_envs/`` namespace)."""
    patient: str = "moderate"
    """Patient population (or published profile) passed to the env as ``patient=``."""
    task: str | None = None
    """Task name passed as ``task=``; ``null`` keeps the env's default task."""
    backend: str = _f("analytic", choices=("analytic", "mujoco"))
    """Physics backend: the numba RK4 model (fast, used for training) or MuJoCo."""
    action_period_s: float = _f(0.1, gt=0.0, le=10.0)
    """How long one policy action (assistance setting) is held, s."""
    dt_s: float = _f(0.001, gt=0.0, le=0.1)
    """Control and physics step, s."""
    reward_weights: dict[str, float] = _f(dict, factory=True)
    """Overrides of the env's reward-term weights (term name -> weight); empty = env
    defaults. Term names are checked by the env."""
    kwargs: dict[str, Any] = _f(dict, factory=True)
    """Further keyword arguments passed verbatim to ``gym.make`` (checked by the env)."""


@dataclass(frozen=True)
class TrainConfig:
    """How ``train.py`` runs."""

    algo: str = _f("ppo", choices=("ppo", "sac", "td3"))
    """Algorithm; its hyperparameters are the section of the same name."""
    timesteps: int = _f(100_000, ge=1)
    """Total environment steps (policy actions) of the run, summed over the envs."""
    seed: int = _f(0, ge=0, lt=2**31)
    """Seed of the algorithm, the envs' generators and the training-patient draw."""
    n_envs: int = _f(4, ge=1, le=64)
    """Number of training environments (instances of the vector env)."""
    vec_env: str = _f("native", choices=("native", "dummy"))
    """How the training envs are stepped: ``native`` (one ``AssistVectorEnv``: every
    instance's loop in one compiled call, parallel over the cores) or ``dummy`` (SB3's
    ``DummyVecEnv`` of single envs, one after the other). Same transitions, bit for bit;
    ``native`` is faster. The MuJoCo backend steps instances one by one either way."""
    vec_threads: int = _f(1, ge=1, le=64)
    """``vec_env: native``: threads that run the instances' loops (``AssistVectorEnv``'s
    ``num_threads``). 1 by default: measured on a 2-core machine, PPO with 4 envs was not
    faster with 2 (about 780 vs 860 env steps/s, within noise), though the env alone is
    faster with 2 at 16 or more instances."""
    torch_threads: int = _f(1, ge=1, le=64)
    """``torch.set_num_threads``: the nets are tiny, more threads only add overhead."""
    normalize_obs: bool = True
    """Normalise observations with VecNormalize (its statistics are saved with every
    model and used by ``evaluate.py``)."""
    normalize_reward: bool = True
    """Scale rewards by VecNormalize's running return std during training (evaluation
    always reports the raw reward)."""
    checkpoint_freq: int = _f(10_000, ge=1)
    """Save a checkpoint (model + VecNormalize + replay buffer) every this many total
    timesteps."""
    eval_freq: int = _f(10_000, ge=1)
    """Evaluate on the validation patients every this many total timesteps; the best
    mean return is kept as ``best_model.zip``."""
    eval_episodes: int = _f(6, ge=1, le=1000)
    """Validation patients (episodes) per periodic evaluation."""
    train_patients: int = _f(1000, ge=1)
    """Size of the training-patient cohort the envs draw from at every reset."""
    progress_bar: bool = True
    """Show SB3's progress bar (tqdm/rich)."""
    action_mode: str = _f("absolute", choices=("absolute", "delta"))
    """How the learned policy's output sets the assistance: ``absolute`` (the env's action:
    the assistance level itself) or ``delta`` (a change of the current level, at most
    ``delta_rate_per_s`` of the range per second: the policy *adapts* the assistance, as an
    assist-as-needed law does; smooth by construction). Only the learned policy is
    parametrised so; every analytic baseline acts on the env directly."""
    delta_rate_per_s: float = _f(1.0, gt=0.0, le=100.0)
    """``delta`` mode: the assistance change per second at action ±1, as a fraction of the
    assistance range."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (stable-baselines3 names)."""

    learning_rate: float = _f(6e-4, gt=0.0, le=1.0)
    """Adam step size."""
    n_steps: int = _f(256, ge=2)
    """Steps per env per rollout (rollout = n_steps * n_envs)."""
    batch_size: int = _f(64, ge=2)
    """Minibatch size of the PPO update."""
    n_epochs: int = _f(10, ge=1, le=100)
    """Passes over each rollout."""
    gamma: float = _f(0.98, gt=0.0, le=1.0)
    """Discount factor (0.98: horizon ~50 actions = 5 s, shorter than the ~160-step episode)."""
    gae_lambda: float = _f(0.95, ge=0.0, le=1.0)
    """GAE lambda."""
    clip_range: float = _f(0.2, gt=0.0, le=1.0)
    """PPO ratio clip."""
    ent_coef: float = _f(0.0, ge=0.0, le=1.0)
    """Entropy bonus weight."""
    vf_coef: float = _f(0.5, ge=0.0, le=10.0)
    """Value-loss weight."""
    max_grad_norm: float = _f(0.5, gt=0.0)
    """Gradient clipping norm."""
    log_std_init: float = _f(-0.5, ge=-10.0, le=2.0)
    """Initial log std of the Gaussian policy (action space is [-1, 1])."""
    net_arch: list[int] = _f(lambda: [64, 64], factory=True)
    """Hidden layer sizes of the policy and the value net (separate nets)."""
    activation: str = _f("tanh", choices=("tanh", "relu"))
    """Hidden activation."""


@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters (stable-baselines3 names)."""

    learning_rate: float = _f(3e-4, gt=0.0, le=1.0)
    """Adam step size."""
    buffer_size: int = _f(200_000, ge=1)
    """Replay buffer capacity (transitions)."""
    learning_starts: int = _f(1000, ge=0)
    """Random-action steps before the first update."""
    batch_size: int = _f(256, ge=1)
    """Minibatch size."""
    tau: float = _f(0.005, gt=0.0, le=1.0)
    """Target-network Polyak coefficient."""
    gamma: float = _f(0.98, gt=0.0, le=1.0)
    """Discount factor."""
    train_freq: int = _f(1, ge=1)
    """Update every this many steps (per env)."""
    gradient_steps: int = _f(1, ge=1)
    """Gradient steps per update."""
    ent_coef: float = _f(0.1, gt=0.0, le=10.0)
    """Entropy coefficient: the initial value when ``ent_coef_auto``, else the fixed value."""
    ent_coef_auto: bool = True
    """Learn the entropy coefficient (SB3 ``ent_coef="auto_<ent_coef>"``)."""
    net_arch: list[int] = _f(lambda: [64, 64], factory=True)
    """Hidden layer sizes of actor and critics."""


@dataclass(frozen=True)
class TD3Config:
    """TD3 hyperparameters (stable-baselines3 names)."""

    learning_rate: float = _f(1e-3, gt=0.0, le=1.0)
    """Adam step size."""
    buffer_size: int = _f(200_000, ge=1)
    """Replay buffer capacity (transitions)."""
    learning_starts: int = _f(1000, ge=0)
    """Random-action steps before the first update."""
    batch_size: int = _f(256, ge=1)
    """Minibatch size."""
    tau: float = _f(0.005, gt=0.0, le=1.0)
    """Target-network Polyak coefficient."""
    gamma: float = _f(0.98, gt=0.0, le=1.0)
    """Discount factor."""
    train_freq: int = _f(1, ge=1)
    """Update every this many steps (per env)."""
    gradient_steps: int = _f(1, ge=1)
    """Gradient steps per update."""
    policy_delay: int = _f(2, ge=1)
    """Actor update every this many critic updates."""
    action_noise_std: float = _f(0.1, ge=0.0, le=2.0)
    """Std of the Gaussian exploration noise (action units, range [-1, 1])."""
    net_arch: list[int] = _f(lambda: [64, 64], factory=True)
    """Hidden layer sizes of actor and critics."""


@dataclass(frozen=True)
class EvaluateConfig:
    """How ``evaluate.py`` compares policies."""

    episodes: int = _f(20, ge=2, le=100_000)
    """Held-out patients (one episode each) every policy is evaluated on."""
    sweep_points: int = _f(5, ge=2, le=101)
    """Constant-action sweep: this many evenly spaced settings from the low to the high
    end of each assistance parameter's physical range."""
    search_points: int = _f(11, ge=2, le=1001)
    """Best-constant search: grid size over the assistance range (then refined to half the
    grid spacing around the best grid point)."""
    search_patients: int = _f(16, ge=1, le=10_000)
    """Training patients the best-constant and adaptive searches are scored on (mean
    return)."""
    families: list[str] = _f(lambda: ["ct", "region", "aan"], factory=True,
                             choices=("ct", "region", "aan"))
    """Controller families compared on the run's plant and task, each at its paper setting,
    a constant sweep and its best constant (one search per family: the cost of the
    evaluation grows with this list). The run's own family is always included."""
    adaptive: bool = True
    """Compare with the adaptive assist-as-needed law on the run's controller
    (``agents.baselines.AdaptivePolicy``), its (f, c) searched on training patients."""
    adaptive_forgetting: list[float] = _f(lambda: [0.9, 0.97, 1.0], factory=True, gt=0.0, le=1.0)
    """Adaptive law: grid of forgetting factors f, each in (0, 1] (1 = no forgetting)."""
    adaptive_gain: list[float] = _f(lambda: [0.03, 0.1, 0.3], factory=True, gt=0.0, le=10.0)
    """Adaptive law: grid of error gains c (change of the normalised assistance per action
    period for an error of twice the tolerance), each in (0, 10]. The search runs the full
    grid ``adaptive_forgetting x adaptive_gain``."""


@dataclass(frozen=True)
class Config:
    """A whole run: environment, training, algorithm hyperparameters, evaluation."""

    env: EnvConfig = _f(EnvConfig, factory=True)
    """The environment."""
    train: TrainConfig = _f(TrainConfig, factory=True)
    """The training run."""
    ppo: PPOConfig = _f(PPOConfig, factory=True)
    """PPO hyperparameters (used when ``train.algo`` is ``ppo``)."""
    sac: SACConfig = _f(SACConfig, factory=True)
    """SAC hyperparameters (used when ``train.algo`` is ``sac``)."""
    td3: TD3Config = _f(TD3Config, factory=True)
    """TD3 hyperparameters (used when ``train.algo`` is ``td3``)."""
    evaluate: EvaluateConfig = _f(EvaluateConfig, factory=True)
    """The evaluation."""

    def algo_config(self):
        """The hyperparameter section of ``train.algo``."""
        return getattr(self, self.train.algo)


# ----------------------------------------------------------------------------- checks
def _range_text(meta: dict) -> str:
    parts = []
    if "gt" in meta:
        parts.append(f"> {meta['gt']:g}")
    if "ge" in meta:
        parts.append(f">= {meta['ge']:g}")
    if "lt" in meta:
        parts.append(f"< {meta['lt']:g}")
    if "le" in meta:
        parts.append(f"<= {meta['le']:g}")
    return " and ".join(parts)


def _type_name(tp) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _check_value(where: str, key: str, tp, value, meta: dict):
    """Return ``value`` converted to ``tp``; ValueError naming ``key`` otherwise."""
    given = value
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _check_value(where, key, inner[0], value, meta)
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: {key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: {key} must be an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: {key} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{where}: {key} must be finite, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: {key} must be a string, got {value!r}")
    elif origin is list:
        if not isinstance(value, (list, tuple)) or len(value) == 0:
            raise ValueError(f"{where}: {key} must be a non-empty list, got {value!r}")
        (item_tp,) = args
        # a list field's choices and range apply to each entry
        out = [_check_value(where, f"{key}[{i}]", item_tp, v, meta) for i, v in enumerate(value)]
        if item_tp is int and any(v < 1 for v in out):
            raise ValueError(f"{where}: {key} entries must be >= 1, got {value!r}")
        return out
    elif origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where}: {key} must be a mapping, got {value!r}")
        k_tp, v_tp = args
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"{where}: {key} keys must be strings, got {k!r}")
            out[k] = v if v_tp is Any else _check_value(where, f"{key}.{k}", v_tp, v, {})
        return out
    else:  # pragma: no cover - only the types above are used
        raise TypeError(f"config field {key} has unsupported type {tp}")
    if "choices" in meta and value not in meta["choices"]:
        raise ValueError(f"{where}: {key} must be one of {list(meta['choices'])}, got {given!r}")
    rng = _range_text(meta)
    if rng:
        ok = ((("gt" not in meta) or value > meta["gt"]) and (("ge" not in meta) or value >= meta["ge"])
              and (("lt" not in meta) or value < meta["lt"]) and (("le" not in meta) or value <= meta["le"]))
        if not ok:
            raise ValueError(f"{where}: {key} must be {rng}, got {given!r}")
    return value


def _build(cls, data: dict, where: str, prefix: str):
    if not isinstance(data, dict):
        raise ValueError(f"{where}: {prefix[:-1] or 'the file'} must be a mapping of keys, "
                         f"got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        name = f"{prefix}{unknown[0]}"
        raise ValueError(f"{where}: unknown key {name}; allowed keys"
                         f"{' in ' + prefix[:-1] if prefix else ''}: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value if value is not None else {}, where, f"{prefix}{name}.")
        else:
            kwargs[name] = _check_value(where, f"{prefix}{name}", tp, value, fields[name].metadata)
    return cls(**kwargs)


def _cross_checks(cfg: Config, where: str) -> Config:
    from rehab_envs import registry

    env_id = cfg.env.id.removeprefix("rehab_envs/")
    if env_id not in registry.ENVS:
        raise ValueError(f"{where}: env.id must be one of {sorted(registry.ENVS)}, got {cfg.env.id!r}")
    if cfg.env.action_period_s < cfg.env.dt_s:
        raise ValueError(f"{where}: env.action_period_s must be >= env.dt_s "
                         f"({cfg.env.dt_s:g}), got {cfg.env.action_period_s:g}")
    ratio = cfg.env.action_period_s / cfg.env.dt_s
    if abs(ratio - round(ratio)) > 1e-6:
        raise ValueError(f"{where}: env.action_period_s must be a whole multiple of env.dt_s "
                         f"({cfg.env.dt_s:g}), got {cfg.env.action_period_s:g}")
    own = {"patient", "task", "backend", "action_period_s", "dt_s", "reward_weights"}
    clash = sorted(own & set(cfg.env.kwargs))
    if clash:
        raise ValueError(f"{where}: env.kwargs.{clash[0]} duplicates env.{clash[0]}; set "
                         f"env.{clash[0]} instead (the saved config must say what ran)")
    for k, v in cfg.env.reward_weights.items():
        if v < 0:
            raise ValueError(f"{where}: env.reward_weights.{k} must be >= 0 (each term has its "
                             f"sign built in), got {v!r}")
    rollout = cfg.ppo.n_steps * cfg.train.n_envs
    if cfg.ppo.batch_size > rollout:
        raise ValueError(f"{where}: ppo.batch_size must be <= ppo.n_steps * train.n_envs "
                         f"({rollout}), got {cfg.ppo.batch_size}")
    return cfg


def config_from_dict(data: dict | None, where: str = "config") -> Config:
    """A validated :class:`Config` from a nested mapping (``where`` prefixes errors)."""
    return _cross_checks(_build(Config, data or {}, where, ""), where)


def load_config(path: str | Path) -> Config:
    """Read and validate a YAML config; ``ValueError`` names the file and the bad key."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ValueError(f"{where}: config file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{where}: not valid YAML: {e}") from None
    return config_from_dict(data, where)


def config_to_dict(cfg: Config) -> dict:
    """Plain nested dict of ``cfg`` (the inverse of :func:`config_from_dict`)."""
    return dataclasses.asdict(cfg)


def dump_config(cfg: Config) -> str:
    """YAML text of the fully resolved config (every field, defaults included)."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)


def parse_set_args(items) -> dict[str, Any]:
    """``["ppo.gamma=0.99", ...]`` (command-line ``--set``) -> ``{"ppo.gamma": 0.99}``; the
    values are read as YAML, so ``true``, ``[64, 64]`` and numbers keep their types."""
    out = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. --set ppo.gamma=0.99")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ValueError(f"--set {item!r}: the value is not valid YAML: {e}") from None
    return out


def with_overrides(cfg: Config, overrides: dict[str, Any], where: str = "command line") -> Config:
    """A new config with dotted-key overrides (``{"train.seed": 3}``), checked like a file."""
    data = config_to_dict(cfg)
    for dotted, value in overrides.items():
        if value is None:
            continue
        node = data
        *parents, leaf = dotted.split(".")
        for i, p in enumerate(parents):
            if not isinstance(node, dict):
                raise ValueError(f"{where}: {'.'.join(parents[:i])} is not a section, cannot "
                                 f"set {dotted}")
            if p not in node:
                if i >= 2:
                    node[p] = {}          # a new key inside a free-form mapping (env.kwargs.x.y)
                else:
                    allowed = sorted(node) if i else sorted(data)
                    raise ValueError(f"{where}: unknown key {'.'.join(parents[:i + 1])}; "
                                     f"allowed: {allowed}")
            node = node[p]
        if not isinstance(node, dict):
            raise ValueError(f"{where}: {'.'.join(parents)} is not a section, cannot set {dotted}")
        node[leaf] = value
    return config_from_dict(data, where)
