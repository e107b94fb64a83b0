"""The one environment class: a plant, a controller, a patient and a task, composed.

Every registered id (``rehab_envs/{Plant}{Controller}-v0``) is this class with different
defaults (see :mod:`rehab_envs.registry`). The policy chooses the controller's assistance
parameter(s) once per action period (default 0.1 s); the controller, the patient and the
physics run at the control step (default 1 ms) inside a numba-compiled loop
(:func:`rehab_envs.core.kernel.run_substeps`), or with MuJoCo as the physics
(``backend="mujoco"``) and the identical controller/patient kernels.

Action
    Box(−1, 1, (k,)): the controller's assistance parameters, mapped linearly to their
    physical ranges ``controller.assist_low … assist_high`` (see the README's table); held
    for one action period. Non-finite actions raise; finite ones outside [−1, 1] are clipped.

Observation (float32; ``env.unwrapped.observation_fields()`` gives name, size, unit)
    tracking error x_d − x, its rate, desired velocity, measured interaction force, the
    current assistance parameters (normalised to [−1, 1]), task phase (sin, cos of 2π t/T
    and progress t/T_total), and the last period's RMS error, mean patient power and mean
    robot power. Hidden patient parameters are never observed.

Reward (named terms, weights in ``reward_weights``; their weighted sum is the reward)
    ``tracking``   −mean(max(‖e‖ − tol, 0)) / tol over the period (assist-as-needed band);
    ``assistance`` −mean robot force beyond gravity support ‖F_eff − Ĝ‖ / ‖patient capacity‖
                   (less help is better; every controller carries the arm's weight, the
                   simulated patient does not, see :mod:`rehab_envs.metrics`);
    ``patient``    +the patient's share of the period's positive mechanical work,
                   P_patient / (P_patient + P_assist + 1 mW) ∈ [0, 1], P_assist the robot's
                   positive power beyond gravity support (reward own effort;
                   tremor and spastic reflexes are not effort — a patient model that
                   reports ``voluntary_power_w`` is credited with that, else with f_hᵀẋ);
    ``safety``     −1 if the period had any safety event (force or impedance limit,
                   safety-stop region, numerical blow-up, leaving the workspace).

Episode
    One task (``task.duration_s``); ``truncated`` at its end, ``terminated`` on numerical
    blow-up or leaving the plant's workspace. ``info["episode_metrics"]`` at the end holds
    the episode summary (:mod:`rehab_envs.metrics`); ``info["patient"]`` at reset holds the
    sampled patient's parameters.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields

import gymnasium as gym
import numpy as np

from rehab_envs import registry
from rehab_envs.core.components import Controller, Plant, Task
from rehab_envs.core.kernel import LogLayout, make_runner
from rehab_envs.core.mj_loop import make_mujoco_runner, mj_functions, mj_views
from rehab_envs.metrics import EpisodeAccumulator
from rehab_envs.patients import make_patient

BACKENDS = ("analytic", "mujoco")
OBS_LIMIT = 1e4
POWER_FLOOR_W = 1e-3   # keeps the patient's work share defined when nothing moves


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (*ours*; docs/architecture.md)."""

    tracking: float = 1.0
    assistance: float = 0.5
    patient: float = 0.5
    safety: float = 5.0

    @classmethod
    def from_any(cls, spec) -> "RewardWeights":
        if spec is None:
            return cls()
        if isinstance(spec, cls):
            return spec
        if not isinstance(spec, dict):
            raise ValueError(f"reward_weights must be a dict, got {type(spec).__name__}")
        allowed = [f.name for f in fields(cls)]
        for k, v in spec.items():
            if k not in allowed:
                raise ValueError(f"reward_weights: unknown term {k!r}; allowed: {allowed}")
        return cls(**{k: _number(f"reward_weights.{k}", v, ge=0.0) for k, v in spec.items()})


def _number(name: str, v, *, gt: float | None = None, ge: float | None = None,
            le: float | None = None) -> float:
    """``v`` as a float if it is a real finite number (bools and strings are not) in range."""
    rng = " and ".join(([f"> {gt:g}"] if gt is not None else [])
                       + ([f">= {ge:g}"] if ge is not None else [])
                       + ([f"<= {le:g}"] if le is not None else []))
    what = f"{name} must be a finite number{' ' + rng if rng else ''}"
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{what}, got {v!r} ({type(v).__name__})")
    x = float(v)
    if (not math.isfinite(x) or (gt is not None and not x > gt)
            or (ge is not None and not x >= ge) or (le is not None and not x <= le)):
        raise ValueError(f"{what}, got {v!r}")
    return x


MAX_ACTION_PERIOD_S = 60.0   # one action held longer than a minute is not an assistance policy


def _with_background(xml: str) -> str:
    """The plant's MJCF with a light gradient skybox (offscreen frames are otherwise black
    wherever no geometry is, and dark geometry vanishes into it)."""
    sky = ('<texture type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.82 0.86 0.9" '
           'width="64" height="64"/>')
    if "<asset>" in xml:
        return xml.replace("<asset>", "<asset>" + sky, 1)
    head_end = xml.index(">", xml.index("<mujoco")) + 1
    return xml[:head_end] + "<asset>" + sky + "</asset>" + xml[head_end:]


def _build(table: dict, spec, what: str, kwargs: dict | None, base: type):
    """A component from a registry name (with kwargs) or an already-built object, which
    must subclass ``base`` (the contract of :mod:`rehab_envs.core.components`)."""
    if isinstance(spec, str):
        cls = registry.load(table, spec, what)
        try:
            return cls(**(kwargs or {}))
        except TypeError as exc:
            raise ValueError(f"{what} {spec!r}: {exc}") from None
    if kwargs:
        raise ValueError(f"{what}_kwargs given but {what} is an object, not a name")
    if not isinstance(spec, base):
        raise TypeError(f"{what} must be a registry name or a {base.__module__}.{base.__name__} "
                        f"object, got {type(spec).__name__}")
    return spec


def _mean(v: np.ndarray) -> float:
    """``float(np.mean(v))`` of a short vector, bit for bit, at a fraction of the cost:
    numpy reduces one or two elements exactly as ``v[0]`` and ``v[0] + v[1]``."""
    if v.shape[0] == 1:
        return float(v[0])
    if v.shape[0] == 2:
        return float((v[0] + v[1]) / 2.0)
    return float(np.mean(v))


class AssistEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    _view_angles = (-150.0, -15.0)   # azimuth, elevation (deg) of the free camera, 3-D plants

    def __init__(self, plant="five_bar", controller="ct", task="peng_circle", patient="moderate",
                 backend: str = "analytic", action_period_s: float = 0.1, dt_s: float = 0.001,
                 reward_weights: dict | None = None, error_tolerance: float | None = None,
                 plant_kwargs: dict | None = None, controller_kwargs: dict | None = None,
                 task_kwargs: dict | None = None, model_variant: dict | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (480, 480),
                 assist_rate_limit: float | None = None, registry_id: str | None = None,
                 **unknown):
        if unknown:
            import inspect
            allowed = [p for p in inspect.signature(AssistEnv.__init__).parameters
                       if p not in ("self", "unknown")]
            raise ValueError(f"AssistEnv: unknown keyword argument {sorted(unknown)[0]!r}; "
                             f"allowed: {allowed}")
        if registry_id is not None:
            # gym.make updates the registered kwargs shallowly; merge the dict-valued ones key
            # by key so that e.g. controller_kwargs={"kp": 500.0} keeps scale_feedforward
            if registry_id not in registry.ENVS:
                raise ValueError(f"registry_id {registry_id!r} unknown; allowed: "
                                 f"{sorted(registry.ENVS)}")
            base = registry.ENVS[registry_id]
            given = {"plant_kwargs": plant_kwargs, "controller_kwargs": controller_kwargs,
                     "task_kwargs": task_kwargs, "model_variant": model_variant}
            owner = {"plant_kwargs": ("plant", plant), "controller_kwargs": ("controller", controller),
                     "task_kwargs": ("task", task), "model_variant": ("plant", plant)}
            for key in registry.MERGED_KWARGS:
                comp, name = owner[key]
                if given[key] is not None and not isinstance(given[key], dict):
                    raise ValueError(f"{key} must be a dict, got {type(given[key]).__name__}")
                if key not in base:
                    continue
                if name == base.get(comp):   # defaults of the same component only
                    given[key] = {**base[key], **(given[key] or {})}
                elif given[key] == base[key]:
                    # another component than the registered one (task="zhang_line" on
                    # FiveBarCT-v0): gym.make still hands over the registered kwargs, which
                    # belong to the registered component, not to this one
                    given[key] = None
            plant_kwargs, controller_kwargs = given["plant_kwargs"], given["controller_kwargs"]
            task_kwargs, model_variant = given["task_kwargs"], given["model_variant"]
        self.registry_id = registry_id
        if assist_rate_limit is not None and not (
                isinstance(assist_rate_limit, (int, float)) and not isinstance(assist_rate_limit, bool)
                and math.isfinite(assist_rate_limit) and assist_rate_limit > 0):
            raise ValueError(f"assist_rate_limit must be None or a finite number > 0 (fraction "
                             f"of the assistance range per second), got {assist_rate_limit!r}")
        self.assist_rate_limit = None if assist_rate_limit is None else float(assist_rate_limit)
        # what the env was built from (names and the merged kwargs), e.g. to build the same
        # plant, task and patients with another controller family (evaluate.py)
        self.components = {"plant": plant if isinstance(plant, str) else None,
                           "controller": controller if isinstance(controller, str) else None,
                           "task": task if isinstance(task, str) else None,
                           "plant_kwargs": dict(plant_kwargs or {}),
                           "controller_kwargs": dict(controller_kwargs or {}),
                           "task_kwargs": dict(task_kwargs or {}),
                           "model_variant": dict(model_variant or {})}
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        dt_s = _number("dt_s", dt_s, gt=0.0, le=0.1)
        action_period_s = _number("action_period_s", action_period_s, gt=0.0,
                                  le=MAX_ACTION_PERIOD_S)
        if not (isinstance(render_size, (tuple, list)) and len(render_size) == 2
                and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                        and 16 <= v <= 4096 for v in render_size)):
            raise ValueError(f"render_size must be (height, width) in pixels, two integers in "
                             f"[16, 4096], got {render_size!r}")
        n_sub = action_period_s / dt_s
        # float32 periods (e.g. np.float32(0.1)) are whole multiples to their own precision
        if abs(n_sub - round(n_sub)) > 1e-6 * max(n_sub, 1.0) or round(n_sub) < 1:
            raise ValueError(f"action_period_s ({action_period_s}) must be a whole multiple "
                             f"of dt_s ({dt_s})")
        action_period_s = round(n_sub) * dt_s
        self.plant = _build(registry.PLANTS, plant, "plant", plant_kwargs, Plant)
        self.plant.check()
        controller = _build(registry.CONTROLLERS, controller, "controller", controller_kwargs,
                            Controller)
        self.task = _build(registry.TASKS, task, "task", task_kwargs, Task)
        self.patient = make_patient(patient)
        plant_dt = self.plant.actuator_dt_s
        if plant_dt is not None and abs(plant_dt - dt_s) > 1e-12:
            raise ValueError(f"plant {self.plant.name!r} integrates its actuators with "
                             f"dt_s = {plant_dt} s but the env steps with dt_s = {dt_s} s; "
                             f"pass plant_kwargs={{'dt_s': {dt_s}}}")
        if self.task.dim != self.plant.dim:
            raise ValueError(f"task {self.task.name!r} has dimension {self.task.dim}, plant "
                             f"{self.plant.name!r} has {self.plant.dim}")
        self.task.check_workspace(self.plant)
        self.backend = backend
        self.dt_s = float(dt_s)
        self.action_period_s = float(action_period_s)
        self.n_substeps = int(round(n_sub))
        self.weights = RewardWeights.from_any(reward_weights)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        m = self.plant.dim
        self.error_tolerance = (0.01 if self.plant.coord_unit == "m" else 0.05) \
            if error_tolerance is None else _number("error_tolerance", error_tolerance, gt=0.0)

        # parameter arrays (fixed per env) and the log layout
        self._plant_p = self.plant.param_array()
        try:
            self._model_p = self.plant.model_param_array(**(model_variant or {}))
        except TypeError as exc:
            raise ValueError(f"model_variant: {exc}") from None
        # the controller bound to this plant (parameters, assistance space, diag roles), once
        self.controller = controller.bind(self.plant)
        self._ctrl_p = self.controller.params.copy()   # writable: the loop's argument type
        self._task_p = self.task.param_array()
        self._n_pnoise = int(self.patient.n_noise)
        self._n_noise = self._n_pnoise + int(self.plant.n_sensor_noise)
        self.layout = LogLayout(m=m, n_u=self.plant.n_u, n_cdiag=len(self.controller.diag_names),
                                n_pdiag=len(self.patient.diag_names))
        self._log = np.zeros((self.n_substeps, self.layout.width))
        self._lo = np.asarray(self.controller.assist_low, float)
        self._hi = np.asarray(self.controller.assist_high, float)
        self._span = self._hi - self._lo
        k = self._lo.shape[0]
        self._cap = float(np.linalg.norm(self.plant.human_capacity))
        # the patient's *own* work: a patient that reports its voluntary power (without
        # tremor and spastic reflex) is rewarded for that, otherwise for f_hᵀẋ
        self._vol_col = self.patient.voluntary_power_index()

        self.action_space = gym.spaces.Box(-1.0, 1.0, (k,), dtype=np.float32)
        n_obs = sum(size for _, size, _ in self.observation_fields())
        # finite guard bounds: observations are clipped to ±OBS_LIMIT (never reached in practice)
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (n_obs,), dtype=np.float32)
        self._mj = None
        self._mj_compiled = None
        self._renderer = None
        self._rmj = None
        self._path_points = None
        self._s = None
        self._loop = self._make_loop()

    def _make_loop(self):
        k = self.plant.kernels
        return make_runner(self.task.desired, k.observe, k.model, k.regressor, k.actuate,
                           k.deriv, k.measure, self.controller.control, self.patient.force,
                           self.controller.reference, human_jacobian=k.human_jacobian)

    # -- pickling and copying: the generated loop (a module), MuJoCo's model/data and the GL
    # renderer are rebuilt on load; the episode state (plant state, memories, accumulators,
    # generators) travels with the object, so a copy continues the episode bit for bit.
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_loop"] = None
        state["_mj"] = None
        state["_mj_compiled"] = None
        state["_renderer"] = None
        state["_rmj"] = None
        state["_camera"] = None
        state["_path_points"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._loop = self._make_loop()
        if self.backend == "mujoco" and self._s is not None:
            self._mujoco_reset()

    # -- descriptions -----------------------------------------------------------------
    def observation_fields(self) -> list[tuple[str, int, str]]:
        """(name, size, unit) of each observation block, in order."""
        m, k = self.plant.dim, len(self.controller.assist_names)
        u, f = self.plant.coord_unit, self.plant.force_unit
        return [("error", m, u), ("error_rate", m, f"{u}/s"), ("desired_velocity", m, f"{u}/s"),
                ("measured_force", m, f), ("assist_normalised", k, "1"),
                ("phase_sin_cos", 2, "1"), ("progress", 1, "1"),
                ("last_rms_error", 1, u), ("last_patient_power", 1, "W"),
                ("last_robot_power", 1, "W")]

    def action_to_physical(self, action) -> np.ndarray:
        return self._to_physical(self._checked_action(action))

    def _checked_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != self._lo.shape:
            raise ValueError(f"action must have shape {self._lo.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return a

    def _to_physical(self, a: np.ndarray) -> np.ndarray:
        # np.minimum/np.maximum = np.clip on finite values, without np.clip's wrapper cost
        return self._lo + 0.5 * (np.minimum(np.maximum(a, -1.0), 1.0) + 1.0) * self._span

    def physical_to_action(self, values) -> np.ndarray:
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != self._lo.shape or np.any(v < self._lo - 1e-12) or np.any(v > self._hi + 1e-12):
            raise ValueError(f"assistance {v.tolist()} outside the allowed range "
                             f"{self._lo.tolist()} .. {self._hi.tolist()} "
                             f"({', '.join(self.controller.assist_names)})")
        return (2.0 * (v - self._lo) / (self._hi - self._lo) - 1.0).astype(np.float32)

    # -- gym API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict (keys 'assist', 'patient_seed') or "
                             f"None, got {type(options).__name__} {options!r}")
        options = dict(options or {})
        unknown = set(options) - {"patient_seed", "assist"}
        if unknown:
            raise ValueError(f"reset options: unknown {sorted(unknown)}; allowed: "
                             "['assist', 'patient_seed']")
        pseed = options.get("patient_seed")
        if pseed is None:
            pseed = int(self.np_random.integers(0, 2 ** 31))
        elif isinstance(pseed, (bool, np.bool_)) or not (
                isinstance(pseed, (int, np.integer)) and 0 <= pseed < 2 ** 63):
            raise ValueError(f"reset option patient_seed must be a non-negative int, got {pseed!r}")
        self.patient_seed = int(pseed)
        self._pat_p, self._pat_mem, pinfo = self.patient.reset(
            np.random.default_rng(self.patient_seed), self.plant, self.task)
        x0, xd0 = self.task.start()
        self._s = self.plant.initial_state(x0, xd0)
        self._ctrl_mem = self.controller.initial_memory(self._s)
        self._t = 0.0
        self._F_prev = np.zeros(self.plant.dim)
        self._assist = self._initial_assist(options.get("assist"))
        self._acc = EpisodeAccumulator(self.plant.coord_unit, self.plant.force_unit, self.dt_s)
        self._last = {"rms_error": 0.0, "patient_power": 0.0, "robot_power": 0.0}
        self._f_meas = np.zeros(self.plant.dim)
        self._done = False
        self._n_steps = 0
        self._tv = 0.0
        # controller-specific episode metrics (e.g. time per region): the controller's hooks
        # summarise_diag(block, assist) -> additive sums, finalise_diag(sums, n, dt) (no-op
        # by default)
        self._diag_sums = {}
        if self.backend == "mujoco":
            self._mujoco_reset()
        info = {"patient": pinfo, "patient_seed": self.patient_seed}
        return self._obs(), info

    def _initial_assist(self, value) -> np.ndarray:
        """The ``reset(options={"assist": …})`` value: physical assistance, one value per
        parameter, inside the controller's range (default: the paper's setting)."""
        if value is None:
            return np.asarray(self.controller.assist_default, float).copy()
        names = ", ".join(self.controller.assist_names)
        try:
            a = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"reset option assist must be {self._lo.size} number(s) ({names}), "
                             f"got {value!r}") from None
        if a.shape != self._lo.shape:
            raise ValueError(f"reset option assist must have {self._lo.size} value(s) ({names}), "
                             f"got {a.size}")
        if not np.all(np.isfinite(a)) or np.any(a < self._lo - 1e-12) or np.any(a > self._hi + 1e-12):
            raise ValueError(f"reset option assist {a.tolist()} must be finite and within "
                             f"{self._lo.tolist()} .. {self._hi.tolist()} ({names}, physical units)")
        return np.clip(a, self._lo, self._hi)

    def step(self, action):
        n, noise, log, clipped = self._begin_step(action)
        if self.backend == "analytic":
            s, F_prev, done = self._run_analytic(n, noise, log)
        else:
            s, F_prev, done = self._run_mujoco(n, noise, log)
        return self._end_step(s, F_prev, done, n, clipped)

    # step() in three pieces, so that the vector env (rehab_envs/envs/vector.py) can run the
    # middle one, the compiled loop, for all its instances in one call
    def _begin_step(self, action):
        """Check and apply the action; the substep count, noise and log rows of this step."""
        if self._s is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("episode is over: call reset() before step()")
        a_in = self._checked_action(action)
        target = self._to_physical(a_in)
        clipped = bool((np.abs(a_in) > 1.0).any())
        if self.assist_rate_limit is not None and self._n_steps > 0:
            # rate-limited assistance (*ours*): at most assist_rate_limit of the range per
            # second; the first action of an episode sets the level directly
            step = self.assist_rate_limit * self.action_period_s * self._span
            target = np.minimum(np.maximum(target, self._assist - step), self._assist + step)
        prev = self._assist
        self._assist = target
        if self._n_steps > 0:
            self._tv += _mean(np.abs(self._assist - prev) / self._span)
        n = min(self.n_substeps, max(1, int(round((self.task.duration_s - self._t) / self.dt_s))))
        noise = (self.np_random.standard_normal((n, self._n_noise)) if self._n_noise
                 else np.zeros((n, 0)))
        return n, noise, self._log[:n], clipped

    def _end_step(self, s, F_prev, done, n, clipped):
        """Everything after the loop ran ``done`` of ``n`` substeps: state, metrics, reward,
        observation and info of the step."""
        blown = done < n or not np.isfinite(s).all()
        log = self._log[:done]
        blk = self.layout.split(log)
        self._s, self._F_prev = s, F_prev
        self._t += done * self.dt_s
        if done:
            self._f_meas = blk["f_meas"][-1].copy()
        x, xd = self.plant.kernels.observe(self._s, self._plant_p)
        outside = not self.plant.contains(x)
        safety = self._safety_events(blk) + int(blown) + int(outside)
        level = _mean((self._assist - self._lo) / self._span)
        stats = self._acc.add(log, self.plant.dim, self.error_tolerance, self._assist, level,
                              safety)
        if self._vol_col is not None:
            pv = blk["pdiag"][:, self._vol_col]
            stats["patient_pos_power"] = float(np.clip(pv, 0.0, None).mean()) if done else 0.0
        if done:
            for key, v in self.controller.summarise_diag(blk, self._assist).items():
                self._diag_sums[key] = self._diag_sums.get(key, 0.0) + v
        self._last = stats
        terms = self._reward_terms(stats, safety)
        weighted = {k: float(getattr(self.weights, k) * v) for k, v in terms.items()}
        reward = float(sum(getattr(self.weights, k) * v for k, v in terms.items()))
        terminated = bool(blown or outside)
        truncated = bool(not terminated and self._t >= self.task.duration_s - 1e-9)
        self._n_steps += 1
        des = self.task.desired(self._t, self._task_p)
        # plain floats and small arrays: vector envs deep-copy every info dict
        info = {"reward_terms": weighted,
                "metrics": {"x": x, "x_des": des[:self.plant.dim].copy(),
                            "assist": self._assist.copy(), "assist_level": level,
                            f"error_{self._acc.u}": float(np.linalg.norm(des[:self.plant.dim] - x)),
                            "t_s": self._t, "safety_events": safety,
                            "action_clipped": clipped,
                            **{k: float(v) for k, v in stats.items()}}}
        obs = self._obs(des, x, xd)
        if not np.isfinite(obs).all():
            # a non-finite state or measurement ends the episode; it is reported, not hidden
            terminated, truncated = True, False
            obs = np.where(np.isfinite(obs), obs, 0.0).astype(np.float32)
            info["termination"] = "non-finite observation"
        elif blown:
            info["termination"] = "numerical blow-up (non-finite state)"
        elif outside:
            info["termination"] = "left the plant's workspace"
        if terminated or truncated:
            self._done = True
            info["episode_metrics"] = self.episode_metrics(completed=truncated)
        return obs, reward, terminated, truncated, info

    def episode_metrics(self, completed: bool | None = None) -> dict[str, float]:
        """The summary of the episode so far (what ``info["episode_metrics"]`` holds at its
        end). Call it after an outer ``TimeLimit`` shorter than the task ended the episode:
        Gymnasium's wrapper truncates from outside, and ``gym.make`` gives the env itself no
        ``max_episode_steps`` (``env.unwrapped.spec.max_episode_steps`` is None), so the env
        cannot know that its last step was the last."""
        if self._s is None:
            raise RuntimeError("call reset() before episode_metrics()")
        em = self._acc.summary(tuple(self.controller.assist_names))
        em["completed"] = float(self._t >= self.task.duration_s - 1e-9 if completed is None
                                else completed)
        # total variation of the assistance (normalised to its range, mean over the
        # parameters) per second: how much the level moves; 0 for a constant setting
        em["assist_tv_per_s"] = self._tv / max(self._t, 1e-9)
        em.update(self.controller.finalise_diag(self._diag_sums, self._acc.n, self.dt_s))
        return em

    # -- pieces ---------------------------------------------------------------------------
    def _run_analytic(self, n, noise, log):
        return self._loop.run(self._s, self._t, self.dt_s, n, self._assist, self._task_p,
                         self._plant_p, self._model_p, self._ctrl_p, self._ctrl_mem, self._pat_p,
                         self._pat_mem, noise, self._n_pnoise, self._F_prev, log)

    def _mujoco_reset(self):
        import mujoco
        if self._mj is None:
            model = self.plant.mujoco_model()
            model.opt.timestep = self.dt_s
            data = mujoco.MjData(model)
            self._mj = (model, data)
            # the compiled MuJoCo loop (core/mj_loop.py) when the plant has its kernels
            kernels = self.plant.mujoco_kernels()
            self._mj_compiled = None if kernels is None else (
                make_mujoco_runner(self._loop, *kernels), mj_functions(),
                mj_views(model, data, self.plant.mujoco_ids(model)))
        model, data = self._mj
        mujoco.mj_resetData(model, data)
        self.plant.mujoco_reset(model, data, self._s)

    def _run_mujoco(self, n, noise, log):
        model, data = self._mj
        if self._mj_compiled is not None:
            runner, fns, views = self._mj_compiled
            return runner.run_mujoco(self._s, self._t, self.dt_s, n, self._assist, self._task_p,
                                     self._plant_p, self._model_p, self._ctrl_p, self._ctrl_mem,
                                     self._pat_p, self._pat_mem, noise, self._n_pnoise,
                                     self._F_prev, log, fns, model._address, data._address, views)
        return self._run_mujoco_python(n, noise, log)

    def _run_mujoco_python(self, n, noise, log):
        """The MuJoCo loop in Python, for plants without compiled MuJoCo kernels."""
        import mujoco
        model, data = self._mj
        s, F_prev = self._s, self._F_prev
        t0, dt = self._t, self.dt_s
        assist, task_p, plant_p, model_p = self._assist, self._task_p, self._plant_p, self._model_p
        ctrl_p, ctrl_mem, pat_p, pat_mem = self._ctrl_p, self._ctrl_mem, self._pat_p, self._pat_mem
        n_pn = self._n_pnoise
        apply, state, mj_step = self.plant.mujoco_apply, self.plant.mujoco_state, mujoco.mj_step
        step = self._loop.control_step
        for i in range(n):
            u, f_h, F_eff = step(t0 + i * dt, s, assist, task_p, plant_p, model_p, ctrl_p,
                                 ctrl_mem, pat_p, pat_mem, noise[i], n_pn, F_prev, dt, log[i])
            apply(model, data, u, f_h)
            mj_step(model, data)
            s_new = state(model, data)
            if not np.isfinite(s_new).all():
                return s, F_prev, i
            s, F_prev = s_new, F_eff
        return s, F_prev, n

    def _safety_events(self, blk) -> int:
        """1 ms steps with a safety event in this block.

        Counted: the controller's declared safety diag above 0.5 (``safety_diag``, e.g.
        entering the safety-stop region); for plants with ``safety_force_limit``, the patient's
        force or the controller's commanded force above it (the plant enforces the limit on the
        latter); for plants with ``impedance_limit_n_per_m``, the controller's declared
        rendered stiffness (``stiffness_diag``) above it.
        """
        n = blk["t"].shape[0]
        if n == 0:
            return 0
        flag = np.zeros(n, dtype=bool)
        c = self.controller
        if c.safety_index is not None:
            flag |= blk["cdiag"][:, c.safety_index] > 0.5
        limit = self.plant.safety_force_limit
        if limit is not None:
            flag |= np.linalg.norm(blk["f_h"], axis=1) > limit
            flag |= np.linalg.norm(blk["F_cmd"], axis=1) > limit
        k_lim = self.plant.impedance_limit_n_per_m
        if k_lim is not None and c.stiffness_index is not None:
            flag |= blk["cdiag"][:, c.stiffness_index] > k_lim
        return int(np.count_nonzero(flag))

    def _reward_terms(self, stats, safety) -> dict[str, float]:
        tol = self.error_tolerance
        # assistance = the robot's force and power beyond the gravity support of its model
        # (metrics module doc: the patient model does not carry the arm's weight)
        return {"tracking": -min(stats["over_tolerance"] / tol, 10.0),
                "assistance": -min(stats["robot_assist_force"] / self._cap, 10.0),
                "patient": stats["patient_pos_power"] / (
                    stats["patient_pos_power"] + stats["robot_assist_pos_power"] + POWER_FLOOR_W),
                "safety": -float(safety > 0)}

    def _obs(self, des=None, x=None, xd=None) -> np.ndarray:
        """The observation at the current state (``des``, ``x``, ``xd``: the task's and the
        plant's values there, if the caller has them)."""
        m = self.plant.dim
        if des is None:
            des = self.task.desired(self._t, self._task_p)
            x, xd = self.plant.kernels.observe(self._s, self._plant_p)
        T = self.task.phase_period_s
        ph = 2.0 * np.pi * self._t / T
        a_norm = 2.0 * (self._assist - self._lo) / self._span - 1.0
        obs = np.concatenate([des[:m] - x, des[m:2 * m] - xd, des[m:2 * m], self._f_meas, a_norm,
                              [np.sin(ph), np.cos(ph), self._t / self.task.duration_s,
                               self._last["rms_error"], self._last["patient_power"],
                               self._last["robot_power"]]])
        # NaN passes the clip unchanged: step() terminates on it (never silently replaced);
        # np.minimum/np.maximum = np.clip, without its wrapper's cost
        return np.minimum(np.maximum(obs, -OBS_LIMIT), OBS_LIMIT).astype(np.float32)

    # -- rendering ------------------------------------------------------------------------
    def render(self):
        """An RGB frame (H, W, 3) of the robot, the patient's arm and the target.

        Rendered from a copy of the plant's MJCF with a light background, without shadows and
        without multisampling (the fast offscreen settings: ~190 ms a frame with MuJoCo's
        4096 shadow map on a CPU renderer, a few ms without), from the plant's ``top`` camera
        for planar plants, else a free camera framing the whole model. The target is a green
        sphere at the desired interaction point — for joint-space plants (NTUH-ARM) at the
        point the arm's end would reach at the desired joint angles — and the current point
        is red.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco
        if self._renderer is None:
            model = mujoco.MjModel.from_xml_string(_with_background(self.plant.mjcf()))
            model.vis.quality.shadowsize = 0
            model.vis.quality.offsamples = 0
            model.vis.headlight.ambient[:] = 0.45
            model.vis.headlight.diffuse[:] = 0.6
            h, w = self.render_size
            self._rmj = (model, mujoco.MjData(model), mujoco.MjData(model))
            self._renderer = mujoco.Renderer(model, height=h, width=w)
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            names = [model.site(i).name for i in range(model.nsite)]
            self._point_site = next((n for n in ("cn", "ee", "wrist", "handle", "hand")
                                     if n in names), None)
            # a free camera framing the whole model: top-down for the planar plants
            planar = self.plant.coord_unit == "m" and self.plant.dim == 2
            cam = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(model, cam)
            cam.lookat[:] = model.stat.center
            cam.distance = (1.5 if planar else 2.0) * model.stat.extent
            cam.azimuth, cam.elevation = (90.0, -90.0) if planar else self._view_angles
            self._camera = cam
        model, data, ghost = self._rmj
        s = self._s if self._s is not None else self.plant.initial_state(*self.task.start())
        self.plant.mujoco_reset(model, data, s)
        mujoco.mj_forward(model, data)
        self._renderer.update_scene(data, camera=self._camera)
        self._draw_points(model, data, ghost)
        return self._renderer.render()

    def _draw_points(self, model, data, ghost):
        import mujoco
        scn = self._renderer.scene
        m = self.plant.dim
        des = self.task.desired(self._t, self._task_p)[:m]
        target = current = None
        if self._point_site is not None:
            current = data.site(self._point_site).xpos.copy()
            if self.plant.coord_unit == "m":
                target = current.copy()
                target[:m] = des
            else:   # joint-space task: where the arm's end would be at the desired angles
                self.plant.mujoco_reset(model, ghost, self.plant.initial_state(des, np.zeros(m)))
                mujoco.mj_kinematics(model, ghost)
                target = ghost.site(self._point_site).xpos.copy()
        elif self.plant.coord_unit == "m":
            target = np.zeros(3)
            target[:m] = des
        r = 0.02 * max(model.stat.extent, 0.5)
        if self._path_points is None:
            self._path_points = self._render_path(model, ghost)
        for pos in self._path_points:   # the desired path, faint
            if scn.ngeom >= scn.maxgeom:
                break
            mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                np.array([0.3 * r, 0, 0]), pos, np.eye(3).ravel(),
                                np.array((0.1, 0.55, 0.1, 0.35), dtype=np.float32))
            scn.ngeom += 1
        for pos, rgba in ((target, (0.1, 0.75, 0.1, 0.85)), (current, (0.85, 0.1, 0.1, 0.9))):
            if pos is None or scn.ngeom >= scn.maxgeom:
                continue
            mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                np.array([r, 0, 0]), pos, np.eye(3).ravel(),
                                np.array(rgba, dtype=np.float32))
            scn.ngeom += 1

    def _render_path(self, model, ghost, n: int = 120) -> list[np.ndarray]:
        """Points of the desired path in the scene (the end point's path for joint-space
        tasks), sampled over one task period."""
        import mujoco
        m = self.plant.dim
        T = self.task.phase_period_s
        pts = []
        for t in np.linspace(0.0, min(T, self.task.duration_s), n):
            des = self.task.desired(t, self._task_p)[:m]
            if self.plant.coord_unit == "m":
                p = np.zeros(3)
                p[:m] = des
                if m == 2 and self._point_site is not None:
                    p[2] = self._rmj[1].site(self._point_site).xpos[2]
            elif self._point_site is not None:
                self.plant.mujoco_reset(model, ghost, self.plant.initial_state(des, np.zeros(m)))
                mujoco.mj_kinematics(model, ghost)
                p = ghost.site(self._point_site).xpos.copy()
            else:
                break
            pts.append(p)
        return pts

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._rmj = None
        self._mj = None
        self._mj_compiled = None
