"""Environments, algorithms and saved policies from a :class:`rehab_envs.config.Config`.

Why not ``SubprocVecEnv``: the env's 1 kHz inner loop is a numba-compiled kernel (0.3-1 ms
of physics per 0.1 s action), so subprocess workers would add pickling and IPC per step
comparable to the step itself. Training instead uses the native vector env
(:mod:`rehab_envs.envs.vector`, ``train.vec_env: native``): all instances in the training
process, their loops in one compiled call parallel over the cores; ``vec_env: dummy`` is the
``DummyVecEnv`` of single envs, one after the other (same transitions, slower).

Patients: every reset of a training env draws its ``patient_seed`` from the first
``train.train_patients`` seeds of the *training* cohort (``cohort_seeds("train", n)``), the
periodic evaluation uses the *validation* cohort (``"val"``), and ``evaluate.py`` the
*eval* cohort; the three are disjoint by construction, so the reported results are on
patients neither the policy nor its model selection ever saw.
"""
from __future__ import annotations

import io
import pickle
import re
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from rehab_envs.config import Config

ALGOS = ("ppo", "sac", "td3")


def patient_seeds(split: str, n: int) -> list[int]:
    """The first ``n`` patient seeds of cohort ``split`` ("train", "val", "eval", "test").

    :func:`rehab_envs.patients.cohorts.cohort_seeds` splits the seed space by construction:
    training patients below 2**31, the held-out cohorts above, disjoint.
    """
    from rehab_envs.patients.cohorts import cohort_seeds

    return [int(s) for s in cohort_seeds(split, n)]


def cohort_source() -> str:
    """Where the patient seeds come from (goes into reports)."""
    return "rehab_envs.patients.cohorts.cohort_seeds"


# ------------------------------------------------------------------------------- envs
def gym_id(cfg: Config) -> str:
    return "rehab_envs/" + cfg.env.id.removeprefix("rehab_envs/")


def make_env(cfg: Config, render_mode: str | None = None) -> gym.Env:
    """One environment exactly as the config describes it (no patient-cohort wrapper)."""
    import rehab_envs  # noqa: F401  (registers the ids)

    kwargs = _env_kwargs(cfg)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    return gym.make(gym_id(cfg), **kwargs)


class CohortPatients(gym.Wrapper):
    """Each reset without an explicit ``patient_seed`` draws one from ``seeds``.

    ``order="random"`` draws uniformly with the wrapper's own generator (seeded by
    ``rng_seed``: training); ``order="cycle"`` goes through ``seeds`` in order and also
    reseeds the env with the patient seed, so every pass is the same set of episodes
    (periodic evaluation).
    """

    def __init__(self, env: gym.Env, seeds: list[int], order: str = "random", rng_seed: int = 0):
        super().__init__(env)
        if order not in ("random", "cycle"):
            raise ValueError(f"order must be 'random' or 'cycle', got {order!r}")
        if len(seeds) == 0:
            raise ValueError("CohortPatients needs at least one patient seed")
        self.seeds = [int(s) for s in seeds]
        self.order = order
        self._rng = np.random.default_rng(rng_seed)
        self._next = 0

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        if "patient_seed" not in options:
            if self.order == "random":
                options["patient_seed"] = self.seeds[int(self._rng.integers(len(self.seeds)))]
            else:
                options["patient_seed"] = self.seeds[self._next % len(self.seeds)]
                self._next += 1
                seed = options["patient_seed"]
        return self.env.reset(seed=seed, options=options)


def assist_slice(env) -> slice:
    """Where the current assistance (normalised to [-1, 1]) sits in the observation."""
    o = 0
    for name, size, _ in env.unwrapped.observation_fields():
        if name == "assist_normalised":
            return slice(o, o + size)
        o += size
    raise ValueError("the env's observation has no assist_normalised field")


def delta_to_absolute(raw_obs, delta, sl: slice, step: float) -> np.ndarray:
    """``delta`` mode: the env action that moves the current assistance (read from the raw
    observation) by ``delta * step`` (normalised units), clipped to [-1, 1]."""
    obs = np.asarray(raw_obs, dtype=np.float32)
    d = np.clip(np.asarray(delta, dtype=np.float32), -1.0, 1.0)
    return np.clip(obs[..., sl] + d * np.float32(step), -1.0, 1.0).astype(np.float32)


def delta_step(cfg: Config) -> float:
    """Normalised assistance change per action at delta ±1 (the range is 2 wide)."""
    return 2.0 * cfg.train.delta_rate_per_s * cfg.env.action_period_s


class DeltaAssistance(gym.ActionWrapper):
    """The learned policy's action as a *change* of the current assistance
    (``train.action_mode: delta``); see :func:`delta_to_absolute`."""

    def __init__(self, env: gym.Env, step: float):
        super().__init__(env)
        self._sl = assist_slice(env)
        self._step = float(step)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(self.action(action))
        self._obs = obs
        return obs, r, term, trunc, info

    def action(self, action):
        return delta_to_absolute(self._obs, action, self._sl, self._step)


def _env_kwargs(cfg: Config) -> dict[str, Any]:
    kwargs: dict[str, Any] = dict(patient=cfg.env.patient, backend=cfg.env.backend,
                                  action_period_s=cfg.env.action_period_s, dt_s=cfg.env.dt_s)
    if cfg.env.task is not None:
        kwargs["task"] = cfg.env.task
    if cfg.env.reward_weights:
        kwargs["reward_weights"] = dict(cfg.env.reward_weights)
    kwargs.update(cfg.env.kwargs)
    return kwargs


def make_vec_env(cfg: Config, split: str, n_envs: int, seed: int, n_patients: int,
                 native: bool | None = None):
    """``n_envs`` envs drawing patients from ``split``, as an SB3 VecEnv.

    ``native`` (default: ``cfg.train.vec_env == "native"``): one
    :class:`rehab_envs.envs.vector.AssistVectorEnv` whose instances' loops run in one
    compiled call, behind :class:`agents.native_vec.NativeVecEnv` and ``VecMonitor``;
    otherwise a ``DummyVecEnv`` of Monitor-wrapped single envs. Both give the same
    transitions (``tests/test_vector_env.py``).
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    seeds = patient_seeds(split, n_patients)
    order = "random" if split == "train" else "cycle"
    if native is None:
        native = cfg.train.vec_env == "native"
    if native:
        import rehab_envs  # noqa: F401  (registers the ids)
        from agents.native_vec import NativeVecEnv

        vec = gym.make_vec(gym_id(cfg), num_envs=n_envs, vectorization_mode="vector_entry_point",
                           num_threads=cfg.train.vec_threads, **_env_kwargs(cfg))
        delta = None
        if cfg.train.action_mode == "delta":
            delta = (assist_slice(vec.envs[0]), delta_step(cfg))
        venv = VecMonitor(NativeVecEnv(vec, seeds, order, rng_seed=seed, delta=delta))
        venv.seed(seed)
        return venv

    def one(i: int) -> gym.Env:
        env = CohortPatients(make_env(cfg), seeds, order, rng_seed=seed + 7919 * i)
        if cfg.train.action_mode == "delta":
            env = DeltaAssistance(env, delta_step(cfg))
        return Monitor(env)

    def thunk(i: int) -> Callable[[], gym.Env]:
        return lambda: one(i)

    venv = DummyVecEnv([thunk(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


def wrap_normalize(cfg: Config, venv, training: bool, stats: bytes | None = None):
    """VecNormalize around ``venv``: fresh, or restored from pickled ``stats``."""
    from stable_baselines3.common.vec_env import VecNormalize

    if stats is not None:
        try:
            vn = pickle.loads(stats)
        except Exception as e:  # truncated or corrupt: UnpicklingError, EOFError, ...
            raise ValueError(f"cannot read the VecNormalize statistics "
                             f"({type(e).__name__}: {e})") from None
        if not isinstance(vn, VecNormalize):
            raise ValueError(f"normalisation file does not hold VecNormalize statistics "
                             f"(got {type(vn).__name__})")
        vn.set_venv(venv)
    else:
        vn = VecNormalize(venv, norm_obs=cfg.train.normalize_obs,
                          norm_reward=cfg.train.normalize_reward,
                          gamma=cfg.algo_config().gamma, clip_obs=10.0)
    vn.training = training
    if not training:
        vn.norm_reward = False
    return vn


# ------------------------------------------------------------------------- algorithms
def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in classes:
        raise ValueError(f"unknown algorithm {name!r}; allowed: {sorted(classes)}")
    return classes[name]


def policy_kwargs(cfg: Config) -> dict:
    """``policy_kwargs`` for the configured algorithm (small MLPs)."""
    import torch.nn as nn

    a = cfg.algo_config()
    if cfg.train.algo == "ppo":
        act = {"tanh": nn.Tanh, "relu": nn.ReLU}[a.activation]
        return dict(net_arch=dict(pi=list(a.net_arch), vf=list(a.net_arch)), activation_fn=act,
                    log_std_init=a.log_std_init)
    return dict(net_arch=list(a.net_arch))


def make_model(cfg: Config, env, tensorboard_log: str | None):
    """A fresh SB3 model of ``cfg.train.algo`` on ``env``, hyperparameters from ``cfg``."""
    name = cfg.train.algo
    cls = _algo_class(name)
    a = cfg.algo_config()
    common = dict(policy="MlpPolicy", env=env, learning_rate=a.learning_rate, gamma=a.gamma,
                  policy_kwargs=policy_kwargs(cfg), tensorboard_log=tensorboard_log,
                  seed=cfg.train.seed, device="cpu", verbose=0)
    if name == "ppo":
        return cls(n_steps=a.n_steps, batch_size=a.batch_size, n_epochs=a.n_epochs,
                   gae_lambda=a.gae_lambda, clip_range=a.clip_range, ent_coef=a.ent_coef,
                   vf_coef=a.vf_coef, max_grad_norm=a.max_grad_norm, **common)
    off = dict(buffer_size=a.buffer_size, learning_starts=a.learning_starts,
               batch_size=a.batch_size, tau=a.tau, train_freq=a.train_freq,
               gradient_steps=a.gradient_steps)
    if name == "sac":
        ent = f"auto_{a.ent_coef:g}" if a.ent_coef_auto else a.ent_coef
        return cls(ent_coef=ent, **off, **common)
    from stable_baselines3.common.noise import NormalActionNoise

    k = env.action_space.shape[0]
    noise = NormalActionNoise(np.zeros(k), a.action_noise_std * np.ones(k))
    return cls(policy_delay=a.policy_delay, action_noise=noise, **off, **common)


def load_model(algo: str, path: Path, env=None):
    """Load a saved SB3 model; clear error if it is missing or not a model of ``algo``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} not found")
    try:
        return _algo_class(algo).load(str(path), env=env, device="cpu")
    except Exception as e:  # SB3 raises many types here; all mean "not this model"
        raise ValueError(f"{path}: cannot load as a {algo.upper()} model "
                         f"(wrong algorithm, or a corrupt or mismatched file): {e}") from None


# ----------------------------------------------------------------------- saved policies
# Run-directory layout written by train.py (model and its VecNormalize statistics side by
# side; a model without its statistics is refused, never silently used unnormalised).
MODEL_FILES = {"best": ("best_model.zip", "best_vecnormalize.pkl"),
               "final": ("final_model.zip", "final_vecnormalize.pkl")}
CKPT_RE = re.compile(r"^ckpt_(\d+)_steps\.zip$")


def checkpoint_files(run_dir: Path, steps: int) -> dict[str, Path]:
    d = Path(run_dir) / "checkpoints"
    return {"model": d / f"ckpt_{steps}_steps.zip",
            "vecnormalize": d / f"ckpt_{steps}_steps_vecnormalize.pkl",
            "replay_buffer": d / f"ckpt_{steps}_steps_replay_buffer.pkl"}


def saved_timesteps(path: Path) -> int | None:
    """``num_timesteps`` recorded in a saved SB3 model (``None`` if unreadable); reads only
    the zip's small ``data`` member, not the weights."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return int(json.loads(z.read("data"))["num_timesteps"])
    except Exception:
        return None


def list_checkpoints(run_dir: Path) -> list[int]:
    """Timesteps of the complete checkpoints in ``run_dir/checkpoints`` (ascending)."""
    d = Path(run_dir) / "checkpoints"
    if not d.is_dir():
        return []
    steps = []
    for p in d.iterdir():
        m = CKPT_RE.match(p.name)
        if m and checkpoint_files(run_dir, int(m.group(1)))["vecnormalize"].is_file():
            steps.append(int(m.group(1)))
    return sorted(steps)


class NormalizedPolicy:
    """A trained SB3 model behind the baselines' ``predict`` interface.

    Observations are normalised with the VecNormalize statistics saved with the model
    (frozen: evaluation never updates them), exactly as the model saw them in training.
    """

    def __init__(self, name: str, model, obs_rms_env, delta: tuple[slice, float] | None = None):
        self.name = name
        self.model = model
        self.vecnorm = obs_rms_env
        self.delta = delta   # (assist slice, step): the model's output is a change (delta mode)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        raw = np.asarray(obs, dtype=np.float32)
        obs = self.vecnorm.normalize_obs(raw) if self.vecnorm is not None else raw
        action, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        if self.delta is not None:
            action = delta_to_absolute(raw, action, *self.delta)
        return action, state


def load_policy(run_dir: Path, cfg: Config, env: gym.Env, which: str | None = None):
    """The learned policy of a run: ``best`` if present (or asked for), else ``final``.

    Raises ``ValueError`` naming the missing file, or the mismatch between the model's
    spaces and ``env``'s.
    """
    run_dir = Path(run_dir)
    order = [which] if which else ["best", "final"]
    for kind in order:
        if kind not in MODEL_FILES:
            raise ValueError(f"unknown model kind {kind!r}; allowed: {sorted(MODEL_FILES)}")
        model_p, norm_p = (run_dir / f for f in MODEL_FILES[kind])
        if model_p.is_file():
            break
    else:
        names = [MODEL_FILES[k][0] for k in order]
        raise ValueError(f"{run_dir}: no trained model found (looked for {', '.join(names)}); "
                         f"train with `python train.py --out {run_dir}` or resume an "
                         f"interrupted run with `python train.py --resume {run_dir}`")
    if not norm_p.is_file():
        raise ValueError(f"{model_p} has no observation statistics {norm_p.name} beside it; "
                         f"the policy cannot be evaluated without them")
    model = load_model(cfg.train.algo, model_p)
    for what in ("observation_space", "action_space"):
        ms, es = getattr(model, what), getattr(env, what)
        if ms.shape != es.shape:
            raise ValueError(f"{model_p}: model {what} {ms.shape} does not match env "
                             f"{gym_id(cfg)} {what} {es.shape} (model trained on another env?)")
    from stable_baselines3.common.vec_env import VecNormalize

    with open(norm_p, "rb") as fh:
        try:
            vn = pickle.load(fh)
        except Exception as e:  # corrupt pickle: say which file
            raise ValueError(f"{norm_p}: cannot read VecNormalize statistics: {e}") from None
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"{norm_p}: does not hold VecNormalize statistics")
    vn.training = False
    if vn.norm_obs and vn.obs_rms.mean.shape != env.observation_space.shape:
        raise ValueError(f"{norm_p}: statistics for observations of shape "
                         f"{vn.obs_rms.mean.shape}, env has {env.observation_space.shape}")
    delta = ((assist_slice(env), delta_step(cfg)) if cfg.train.action_mode == "delta" else None)
    return NormalizedPolicy(f"learned ({cfg.train.algo.upper()}, {kind} model"
                            f"{', delta actions' if delta else ''})", model,
                            vn if vn.norm_obs else None, delta), model_p


def dumps_vecnormalize(vn) -> bytes:
    """VecNormalize statistics as bytes (``VecNormalize.save`` pickles the same object)."""
    buf = io.BytesIO()
    pickle.dump(vn, buf)
    return buf.getvalue()
