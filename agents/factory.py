"""Environments, algorithms and saved policies from a run config (:class:`agents.config.Config`).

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

from rehab_envs.patients.cohorts import cohort_seeds
from rehab_envs.programs.registry import is_program_id

from .algorithms import ALGORITHMS, algorithm
from .config import Config
from .interface import InterfaceWrapper, PolicyInterface
from .native_vec import NativeVecEnv
from .wrappers import CohortPatients, DeltaAssistance, assist_slice, delta_to_absolute
from .wrappers import delta_step as _delta_step

__all__ = ["ALGORITHMS", "CohortPatients", "DeltaAssistance", "NormalizedPolicy",
           "assist_slice", "checkpoint_files", "cohort_source", "delta_step",
           "delta_to_absolute", "dumps_vecnormalize", "gym_id", "list_checkpoints",
           "load_model", "load_policy", "make_env", "make_interface", "make_model", "make_vec_env",
           "patient_seeds", "policy_kwargs", "saved_timesteps", "variant_name",
           "wrap_normalize"]


def patient_seeds(split: str, n: int) -> list[int]:
    """The first ``n`` patient seeds of cohort ``split`` ("train", "val", "eval", "test").

    :func:`rehab_envs.patients.cohorts.cohort_seeds` splits the seed space by construction:
    training patients below 2**31, the held-out cohorts above, disjoint.
    """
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


def delta_step(cfg: Config) -> float:
    """Normalised assistance change per action at delta ±1 (the range is 2 wide)."""
    return _delta_step(cfg.train.delta_rate_per_s, cfg.env.action_period_s)


def make_interface(cfg: Config, env) -> PolicyInterface:
    """The learned policy's view of ``env`` as ``cfg.train`` describes it (action mode,
    delta step, the residual's law and scale, the observation history); see
    :mod:`agents.interface`. ``residual`` needs ``train.residual_law`` resolved
    (:func:`agents.train.resolve_residual_law` does it when a run starts)."""
    t = cfg.train
    if t.action_mode == "residual" and t.residual_law is None:
        raise ValueError("train.action_mode is residual but train.residual_law is not set "
                         "(a new run searches it on training patients before the envs are "
                         "built; set it, e.g. --set train.residual_law=[0.97,0.1])")
    return PolicyInterface(env, t.action_mode, step=delta_step(cfg) if t.action_mode == "delta"
                           else None, law=t.residual_law if t.action_mode == "residual" else None,
                           scale=t.residual_scale if t.action_mode == "residual" else None,
                           history=t.obs_history)


def _env_kwargs(cfg: Config) -> dict[str, Any]:
    """``gym.make`` keyword arguments of ``cfg.env`` (the one place that turns the env
    section into kwargs; to become the env's spec). A program id (one step = one session)
    takes the population, the backend and ``env.kwargs`` (its ProgramSpec fields) only."""
    if is_program_id(cfg.env.id):
        return dict(patient=cfg.env.patient, backend=cfg.env.backend, **cfg.env.kwargs)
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
    compiled call, behind :class:`~agents.native_vec.NativeVecEnv` and ``VecMonitor``;
    otherwise a ``DummyVecEnv`` of Monitor-wrapped single envs. Both give the same
    transitions (``tests/test_vector_env.py``).
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    seeds = patient_seeds(split, n_patients)
    order = "random" if split == "train" else "cycle"
    if native is None:
        native = cfg.train.vec_env == "native"
    if is_program_id(cfg.env.id) and (native or cfg.train.action_mode == "delta"):
        raise ValueError(f"{cfg.env.id} is a program env (one step = one session, the action "
                         f"is the session's help level): set train.vec_env: dummy and "
                         f"train.action_mode: absolute")
    if native:
        import rehab_envs  # noqa: F401  (registers the ids)

        vec = gym.make_vec(gym_id(cfg), num_envs=n_envs, vectorization_mode="vector_entry_point",
                           num_threads=cfg.train.vec_threads, **_env_kwargs(cfg))
        interfaces = [make_interface(cfg, e) for e in vec.envs]
        venv = VecMonitor(NativeVecEnv(vec, seeds, order, rng_seed=seed,
                                       interfaces=None if interfaces[0].is_identity
                                       else interfaces))
        venv.seed(seed)
        return venv

    def one(i: int) -> gym.Env:
        env = CohortPatients(make_env(cfg), seeds, order, rng_seed=seed + 7919 * i)
        interface = make_interface(cfg, env)
        if not interface.is_identity:
            env = InterfaceWrapper(env, interface)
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
def policy_kwargs(cfg: Config) -> dict:
    """``policy_kwargs`` of the configured algorithm (its row's builder)."""
    return algorithm(cfg.train.algo).policy_kwargs(cfg.algo_config())


def make_model(cfg: Config, env, tensorboard_log: str | None):
    """A fresh model of ``cfg.train.algo`` (a row of the algorithm table) on ``env``,
    hyperparameters from its config section. A residual model starts with its action
    head zeroed (:func:`zero_action_head`): its untrained deterministic action is 0, i.e.
    the adaptive law, exactly."""
    row = algorithm(cfg.train.algo)
    a = cfg.algo_config()
    model = row.load_class()(policy=row.policy, env=env, policy_kwargs=row.policy_kwargs(a),
                             tensorboard_log=tensorboard_log, seed=cfg.train.seed,
                             device="cpu", verbose=0, **row.arguments(a, env))
    if cfg.train.action_mode == "residual":
        zero_action_head(model)
    return model


def zero_action_head(model) -> None:
    """Set the weights and bias of the layer that outputs the policy's action (the mean of
    PPO's and RecurrentPPO's Gaussian, ``policy.action_net``; SAC's pre-squash mean
    ``actor.mu``; TD3's last linear layer before its tanh, actor and target) to 0, so the
    untrained deterministic action is exactly 0 for every observation.

    Why: SB3 initialises PPO's action head orthogonally with gain 0.01, so an untrained
    residual policy outputs a small, observation-dependent correction, not 0; on RRRAAN-v0
    (law gain c = 9.24) that changed the timestep-0 validation return from the law's to
    -1 on 3 of 5 seeds (docs/benchmark.md). With the head at 0 a residual run *starts* at
    the law; exploration still comes from the policy's noise (PPO's ``log_std``), and the
    head's gradient (the hidden features times the advantage) is not 0, so the first
    update moves it (the hidden layers follow from the second)."""
    import torch

    def zero(layer):
        with torch.no_grad():
            layer.weight.zero_()
            if layer.bias is not None:
                layer.bias.zero_()

    policy = model.policy
    if hasattr(policy, "action_net"):                     # PPO, RecurrentPPO (on-policy)
        zero(policy.action_net)
        return
    actor = getattr(policy, "actor", None)
    mu = getattr(actor, "mu", None)
    if isinstance(mu, torch.nn.Linear):                   # SAC: tanh(mu) is the action
        zero(mu)
    elif isinstance(mu, torch.nn.Sequential):             # TD3: ..., Linear, Tanh
        zero([m for m in mu if isinstance(m, torch.nn.Linear)][-1])
    else:
        raise ValueError(f"zero_action_head: no known action head in {type(policy).__name__}")
    target = getattr(policy, "actor_target", None)
    if target is not None:
        target.load_state_dict(actor.state_dict())


def episode_steps(cfg: Config) -> int:
    """Env steps (actions) of one episode of the configured env and task."""
    env = make_env(cfg)
    try:
        steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    finally:
        env.close()
    if not steps:
        raise ValueError(f"{cfg.env.id}: the env has no episode length (max_episode_steps)")
    return int(steps)


def load_model(algo: str, path: Path, env=None):
    """Load a saved SB3 model; clear error if it is missing or not a model of ``algo``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} not found")
    cls = algorithm(algo).load_class()
    try:
        return cls.load(str(path), env=env, device="cpu")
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

    Takes the env's raw observation and returns the env's action: the run's
    :class:`~agents.interface.PolicyInterface` (``interface``: delta or residual actions,
    the observation history) turns one into what the model saw in training and its output
    into the env's action, the same code as the training envs ran. Observations are then
    normalised with the VecNormalize statistics saved with the model (frozen: evaluation
    never updates them). One observation at a time (one env, as the evaluation runs it).
    """

    def __init__(self, name: str, model, obs_rms_env, delta: tuple[slice, float] | None = None,
                 interface: PolicyInterface | None = None):
        self.name = name
        self.model = model
        self.vecnorm = obs_rms_env
        self.delta = delta   # legacy: (assist slice, step) without an interface
        self.interface = interface

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        raw = np.asarray(obs, dtype=np.float32)
        itf = self.interface
        if itf is not None:
            if raw.ndim != 1:
                raise ValueError(f"{self.name}: one observation at a time, got shape "
                                 f"{raw.shape}")
            view = itf.reset(raw) if itf.is_start(raw, episode_start) else itf.observe(raw)
        else:
            view = raw
        obs = self.vecnorm.normalize_obs(view) if self.vecnorm is not None else view
        action, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        if itf is not None:
            action = itf.action(action)
        elif self.delta is not None:
            action = delta_to_absolute(raw, action, *self.delta)
        return action, state


def load_policy(run_dir: Path, cfg: Config, env: gym.Env, which: str | None = None):
    """The learned policy of a run: ``best`` if present (or asked for), else ``final``.

    Raises ``ValueError`` naming the missing file, or the mismatch between the model's
    spaces and ``env``'s.
    """
    run_dir = Path(run_dir)
    row = algorithm(cfg.train.algo)
    if row.loader is not None:              # a learner with its own model files (ars)
        return row.load("loader")(run_dir, cfg, env, which)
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
    interface = make_interface(cfg, env)
    for what in ("observation_space", "action_space"):
        ms, es = getattr(model, what), getattr(env, what)
        if what == "observation_space":
            es = interface.observation_space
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
    if vn.norm_obs and vn.obs_rms.mean.shape != interface.observation_space.shape:
        raise ValueError(f"{norm_p}: statistics for observations of shape "
                         f"{vn.obs_rms.mean.shape}, the policy sees "
                         f"{interface.observation_space.shape}")
    how = interface.describe()
    return NormalizedPolicy(f"learned ({cfg.train.algo.upper()}, {kind} model"
                            f"{', ' + how if how else ''})", model,
                            vn if vn.norm_obs else None,
                            interface=None if interface.is_identity else interface), model_p


def variant_name(cfg: Config) -> str:
    """A short name of the run's learner variant for tables: ``PPO delta``, ``PPO residual
    + history 4``, ``RECURRENT_PPO residual``."""
    t = cfg.train
    out = f"{t.algo.upper()} {t.action_mode}"
    if t.obs_history:
        out += f" + history {t.obs_history}"
    return out


def dumps_vecnormalize(vn) -> bytes:
    """VecNormalize statistics as bytes (``VecNormalize.save`` pickles the same object)."""
    buf = io.BytesIO()
    pickle.dump(vn, buf)
    return buf.getvalue()
