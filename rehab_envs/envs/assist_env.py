"""The one environment class: a Gymnasium adapter over a ``Simulation`` (``core/simulation.py``).

Every registered id (``rehab_envs/{Plant}{Controller}-v0``) is this class with different
defaults (see :mod:`rehab_envs.registry`); its settings are one frozen
:class:`~rehab_envs.envs.spec.EnvSpec` (``env.unwrapped.env_spec``). The policy chooses the
controller's assistance parameter(s) once per action period (default 0.1 s); the
controller, the patient and the physics run at the control step (default 1 ms) in the
simulation's compiled loop, or with MuJoCo as the physics (``backend="mujoco"``) and the
identical controller/patient kernels. The env owns what makes it an RL problem: the action
mapping, the observation, the reward, termination and info.

Action
    Box(−1, 1, (k,)): the controller's assistance parameters, mapped linearly to their
    physical ranges ``controller.assist_low … assist_high`` (see the table in docs/environments.md); held
    for one action period. Non-finite actions raise; finite ones outside [−1, 1] are clipped.

Observation (float32; declared once in :mod:`rehab_envs.envs.observation`,
``env.unwrapped.observation_fields()`` gives name, size, unit)
    tracking error x_d − x, its rate, desired velocity, measured interaction force, the
    current assistance parameters (normalised to [−1, 1]), task phase (sin, cos of 2π t/T
    and progress t/T_total), and the last period's RMS error, mean patient power and mean
    robot power. Hidden patient parameters are never observed.

Reward (named terms, :mod:`rehab_envs.envs.reward`; weights in ``reward_weights``; their
weighted sum is the reward)
    ``tracking`` (error beyond the tolerance band), ``assistance`` (robot force beyond
    gravity support, in patient capacities), ``patient`` (the patient's share of the
    positive work), ``safety`` (−1 for a period with a safety event).

Episode
    One task (``task.duration_s``); ``truncated`` at its end, ``terminated`` on numerical
    blow-up or leaving the plant's workspace. ``info["episode_metrics"]`` at the end holds
    the episode summary (:mod:`rehab_envs.metrics`); ``info["patient"]`` at reset holds the
    sampled patient's parameters.

``step`` is :meth:`AssistEnv.begin_step` (the action), ``simulation.run`` (the loop) and
:meth:`AssistEnv.end_step` (metrics, reward, observation, info): the vector env runs the
middle piece of many envs in one call.
"""
from __future__ import annotations

import inspect
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from rehab_envs import registry
from rehab_envs.core.simulation import Block, Simulation
from rehab_envs.envs.observation import OBS_LIMIT, Observation
from rehab_envs.envs.render import SceneRenderer
from rehab_envs.envs.spec import RENDER_MODES, EnvSpec, RewardWeights  # noqa: F401
from rehab_envs.envs.step_kernel import (N_OUT, O_ERROR, O_FINITE, O_SAFETY, O_WEIGHTED,
                                         TERM_NAMES, StepIO, step_constants, step_outputs)
from rehab_envs.metrics import (_LEVEL, _MEANS, _NSPEED, _NSTAT, SPEED_DECIMATION, STAT_NAMES,
                                BlockSummary, EpisodeAccumulator, SummaryRoles, short_mean)


class StepPlan(NamedTuple):
    """One step's action applied (:meth:`AssistEnv.begin_step`): run ``n_steps`` control
    steps holding ``assist``; ``clipped``: the action was outside [−1, 1]."""

    n_steps: int
    assist: np.ndarray
    clipped: bool


class _RenderModes(list):
    """The render modes (a list of :data:`RENDER_MODES`) that lets ``render_mode="human"``
    reach the env: ``gym.make`` replaces a ``"human"`` missing from ``render_modes`` by
    ``"rgb_array"`` and wraps the env in ``HumanRendering``, which fails with "pygame is not
    installed" instead of the project's message. Only the ``in`` test answers True for
    "human" (iterating, printing and comparing give the real modes); the env then refuses
    it, listing the allowed modes (:meth:`EnvSpec.from_kwargs`)."""

    def __contains__(self, mode):
        return mode == "human" or list.__contains__(self, mode)


class AssistEnv(gym.Env):
    """A plant, a controller, a patient and a task as a Gymnasium env (module docstring);
    keyword arguments as docs/environments.md lists them, or ``env_spec=`` an :class:`EnvSpec`."""

    metadata = {"render_modes": _RenderModes(RENDER_MODES), "render_fps": 10}

    def __init__(self, plant="five_bar", controller="ct", task="peng_circle", patient="moderate",
                 backend: str = "analytic", action_period_s: float = 0.1, dt_s: float = 0.001,
                 reward_weights: dict | None = None, error_tolerance: float | None = None,
                 plant_kwargs: dict | None = None, controller_kwargs: dict | None = None,
                 task_kwargs: dict | None = None, model_variant: dict | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (480, 480),
                 assist_rate_limit: float | None = None, registry_id: str | None = None,
                 env_spec: EnvSpec | None = None, **unknown):
        params = inspect.signature(AssistEnv.__init__).parameters
        if unknown:
            allowed = [p for p in params if p not in ("self", "unknown")]
            raise ValueError(f"AssistEnv: unknown keyword argument {sorted(unknown)[0]!r}; "
                             f"allowed: {allowed}")
        # the keyword arguments as given (the signature is their one declaration)
        given = {k: v for k, v in locals().items() if k in params and k not in
                 ("self", "unknown", "env_spec")}
        if env_spec is None:
            env_spec = EnvSpec.from_kwargs(**given)
        else:
            _check_only_spec(env_spec, given, params)
        self.env_spec = spec = env_spec
        self.simulation = Simulation(spec.plant, spec.controller, spec.patient, spec.task,
                                     backend=spec.backend, dt_s=spec.dt_s,
                                     action_period_s=spec.action_period_s,
                                     model_params=spec.model_params)
        c = spec.controller
        self.observation = Observation(spec.plant.dim, len(c.assist_names),
                                       spec.plant.coord_unit, spec.plant.force_unit)
        self.render_mode = spec.render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, (len(c.assist_names),), dtype=np.float32)
        # finite guard bounds: observations are clipped to ±OBS_LIMIT (never reached in practice)
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.observation.size,),
                                                dtype=np.float32)
        self._lo, self._hi = np.asarray(c.assist_low, float), np.asarray(c.assist_high, float)
        self._span = self._hi - self._lo
        self._cap = float(np.linalg.norm(spec.plant.human_capacity))
        self._renderer = None
        self._acc = None            # the episode's accumulator (None before the first reset)
        # the compiled step summary's constants and preallocated arrays (envs/step_kernel.py)
        m, k = spec.plant.dim, len(c.assist_names)
        roles = SummaryRoles(spec.plant, c, spec.patient, spec.error_tolerance, self.layout)
        self._cfg = step_constants(roles, self._cap, spec.task, spec.reward_weights)
        self._roles_lo, self._roles_span = roles.lo, roles.span
        self._io_sl = StepIO(m, k)
        self._io = np.zeros(self._io_sl.size)
        self._io_arrays = self._io[self._io_sl.x.start:]
        self._out = np.zeros(N_OUT)
        self._obs64 = np.zeros(self.observation.size)
        self._obs32 = np.zeros(self.observation.size, dtype=np.float32)
        n_sub = spec.n_substeps
        self._speed = np.zeros(-(-n_sub // SPEED_DECIMATION))
        self._work = np.zeros(n_sub)
        self._n_steps = 0

    # -- the spec's settings, by name --------------------------------------------------------
    plant = property(lambda self: self.env_spec.plant)
    controller = property(lambda self: self.env_spec.controller,
                          doc="The bound controller (its ``.controller`` the configuration).")
    task = property(lambda self: self.env_spec.task)
    patient = property(lambda self: self.env_spec.patient)
    backend = property(lambda self: self.env_spec.backend)
    dt_s = property(lambda self: self.env_spec.dt_s)
    action_period_s = property(lambda self: self.env_spec.action_period_s)
    n_substeps = property(lambda self: self.env_spec.n_substeps)
    weights = property(lambda self: self.env_spec.reward_weights)
    error_tolerance = property(lambda self: self.env_spec.error_tolerance)
    assist_rate_limit = property(lambda self: self.env_spec.assist_rate_limit)
    render_size = property(lambda self: self.env_spec.render_size)
    registry_id = property(lambda self: self.env_spec.registry_id)
    components = property(lambda self: self.env_spec.components,
                          doc="Names and merged kwargs the env was built from (copies).")
    layout = property(lambda self: self.simulation.layout, doc="The 1 kHz log's layout.")

    # -- the episode, read-only ----------------------------------------------------------------
    @property
    def patient_seed(self) -> int:
        return self.simulation.state.patient_seed

    @property
    def assist(self) -> np.ndarray:
        """The assistance held now (physical units, a copy)."""
        return self.simulation.state.assist.copy()

    @property
    def t_s(self) -> float:
        """Simulated time of the episode, s."""
        return self.simulation.state.t

    @property
    def elapsed_steps(self) -> int:
        """Actions taken in this episode."""
        return self._n_steps

    # -- descriptions --------------------------------------------------------------------------
    def observation_fields(self) -> list[tuple[str, int, str]]:
        """(name, size, unit) of each observation block, in order."""
        return self.observation.fields()

    def action_to_physical(self, action) -> np.ndarray:
        return self._to_physical(self._checked_action(action))

    def _checked_action(self, action) -> np.ndarray:
        # exactly the action space's shape (k,): a (1, k) or (k, 1) array is not reshaped
        a = np.asarray(action, dtype=float)
        if a.shape != self._lo.shape:
            raise ValueError(f"action must have shape {self._lo.shape} (one value per "
                             f"assistance parameter: {', '.join(self.controller.assist_names)}),"
                             f" got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return a

    def _to_physical(self, a: np.ndarray) -> np.ndarray:
        # np.minimum/np.maximum = np.clip on finite values, without np.clip's wrapper cost
        return self._lo + 0.5 * (np.minimum(np.maximum(a, -1.0), 1.0) + 1.0) * self._span

    def physical_to_action(self, values) -> np.ndarray:
        v = np.asarray(values, dtype=float).reshape(-1)
        lo, hi = self._lo, self._hi
        if v.shape != lo.shape or np.any(v < lo - 1e-12) or np.any(v > hi + 1e-12):
            raise ValueError(f"assistance {v.tolist()} outside the allowed range "
                             f"{self._lo.tolist()} .. {self._hi.tolist()} "
                             f"({', '.join(self.controller.assist_names)})")
        return (2.0 * (v - self._lo) / (self._hi - self._lo) - 1.0).astype(np.float32)

    # -- gym API -------------------------------------------------------------------------------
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
        assist = self._initial_assist(options.get("assist"))
        st = self.simulation.reset(int(pseed), assist=assist)
        self._acc = EpisodeAccumulator(self.plant.coord_unit, self.plant.force_unit, self.dt_s)
        self._last = {"rms_error": 0.0, "patient_power": 0.0, "robot_power": 0.0}
        self._done = False
        self._n_steps = 0
        self._tv = 0.0
        x, xd, des = self.simulation.observe()
        return self._obs(st, des, x, xd), {"patient": st.patient_info,
                                           "patient_seed": st.patient_seed}

    def _initial_assist(self, value) -> np.ndarray:
        """The ``reset(options={"assist": …})`` value: physical assistance, one value per
        parameter, inside the controller's range (default: the paper's setting)."""
        c = self.controller
        if value is None:
            return np.asarray(c.assist_default, float).copy()
        names = ", ".join(c.assist_names)
        lo, hi = self._lo, self._hi
        try:
            a = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"reset option assist must be {lo.size} number(s) ({names}), "
                             f"got {value!r}") from None
        if a.shape != lo.shape:
            raise ValueError(f"reset option assist must have {lo.size} value(s) ({names}), "
                             f"got {a.size}")
        if not np.all(np.isfinite(a)) or np.any(a < lo - 1e-12) or np.any(a > hi + 1e-12):
            raise ValueError(f"reset option assist {a.tolist()} must be finite and within "
                             f"{lo.tolist()} .. {hi.tolist()} ({names}, physical units)")
        return np.clip(a, lo, hi)

    def step(self, action):
        plan = self.begin_step(action)
        return self.end_step(plan, self.simulation.run(plan.n_steps, plan.assist, self.np_random))

    def begin_step(self, action) -> StepPlan:
        """Check and apply the action: the assistance to hold and how many control steps
        (the period, or what is left of the task). Draws nothing: the noise comes from
        ``np_random`` when the simulation runs."""
        if self._acc is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("episode is over: call reset() before step()")
        spec, st = self.env_spec, self.simulation.state
        a_in = self._checked_action(action)
        target = self._to_physical(a_in)
        clipped = bool((np.abs(a_in) > 1.0).any())
        prev = st.assist
        if spec.assist_rate_limit is not None and self._n_steps > 0:
            # rate-limited assistance (*ours*): at most assist_rate_limit of the range per
            # second; the first action of an episode sets the level directly
            step = spec.assist_rate_limit * spec.action_period_s * self._span
            target = np.minimum(np.maximum(target, prev - step), prev + step)
        if self._n_steps > 0:
            self._tv += short_mean(np.abs(target - prev) / self._span)
        n = min(spec.n_substeps, max(1, int(round((spec.task.duration_s - st.t) / spec.dt_s))))
        return StepPlan(n, target, clipped)

    def end_step(self, plan: StepPlan, block: Block):
        """Everything after the simulation ran ``plan``: metrics, reward, observation and
        info; returns what ``step`` returns. The summary, reward and observation are one
        compiled call (:func:`rehab_envs.envs.step_kernel.step_outputs`, equal to
        ``summarise_block``, ``reward_terms`` and :meth:`_obs`)."""
        outside, des = self.prepare_step(block)
        reward = self.compute_step(block.log)
        return self.finish_step(plan, block, outside, des, reward)

    def prepare_step(self, block: Block):
        """The step's inputs of the compiled summary into ``_io`` (the time, the state at
        the period's end, the task's desired state there); ``(outside, des)``."""
        spec, sim = self.env_spec, self.simulation
        st = sim.state
        t = st.t
        outside = not spec.plant.contains(block.x_end)
        des = spec.task.desired(t, sim.task_params)
        io = self._io
        io[0] = t
        io[1] = block.n_steps
        io[2] = block.blown
        io[3] = outside
        np.concatenate((block.x_end, block.xdot_end, des, st.assist, st.f_meas),
                       out=self._io_arrays)
        return outside, des

    def bind_step_arrays(self, io, out, obs64, obs32, speed, work) -> None:
        """Use these arrays (rows of a vector env's stacked ones, same shapes) for the
        compiled step's inputs and outputs."""
        for name, new in (("_io", io), ("_out", out), ("_obs64", obs64), ("_obs32", obs32),
                          ("_speed", speed), ("_work", work)):
            old = getattr(self, name)
            if new.shape != old.shape or new.dtype != old.dtype:
                raise ValueError(f"bind_step_arrays: {name} must be {old.dtype} {old.shape}, "
                                 f"got {new.dtype} {new.shape}")
            new[...] = old
            setattr(self, name, new)
        self._io_arrays = self._io[self._io_sl.x.start:]

    @property
    def step_constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(cfg, lo, span)`` of the compiled step (``step_outputs``' constant arguments;
        read them, never write)."""
        return self._cfg, self._roles_lo, self._roles_span

    def compute_step(self, log) -> float:
        """The compiled summary, reward and observation of ``log`` (the period's rows) with
        the step's inputs already in ``_io``; the reward."""
        return step_outputs(log, self._cfg, self._io, self._roles_lo, self._roles_span,
                            self._out, self._obs64, self._obs32, self._speed, self._work)

    def finish_step(self, plan: StepPlan, block: Block, outside: bool, des, reward: float):
        """The Python after the compiled step: the episode's sums, termination and info."""
        spec = self.env_spec
        L = self._out.tolist()
        n = block.n_done
        stats = dict(zip(STAT_NAMES, L[_MEANS:_MEANS + len(STAT_NAMES)]))
        safety = int(L[O_SAFETY])
        ns = int(L[_NSPEED])
        blown = bool(block.blown)
        summary = BlockSummary(
            n, L[:_NSTAT], stats, safety, blown, outside, block.assist, L[_LEVEL],
            spec.controller.summarise_diag(block, block.assist) if n else {},
            self._speed[:ns].copy() if n else None)
        self._acc.add(summary)
        self._last = stats
        weighted = dict(zip(TERM_NAMES, L[O_WEIGHTED:O_WEIGHTED + 4]))
        terminated = blown or outside
        t = self.simulation.state.t
        truncated = bool(not terminated and t >= spec.task.duration_s - 1e-9)
        self._n_steps += 1
        m = spec.plant.dim
        x = block.x_end
        # plain floats and small arrays: vector envs deep-copy every info dict
        info = {"reward_terms": weighted,
                "metrics": {"x": x, "x_des": des[:m].copy(), "assist": plan.assist.copy(),
                            "assist_level": L[_LEVEL],
                            f"error_{self._acc.u}": L[O_ERROR],
                            "t_s": t, "safety_events": safety,
                            "action_clipped": plan.clipped, **stats}}
        obs = self._obs32.copy()
        if not L[O_FINITE]:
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

    def end_episode(self, completed: bool = False) -> dict[str, float]:
        """End the episode from outside (an outer time limit): later steps need a reset.
        Returns its summary (:meth:`episode_metrics`)."""
        em = self.episode_metrics(completed=completed)
        self._done = True
        return em

    def episode_metrics(self, completed: bool | None = None) -> dict[str, float]:
        """The summary of the episode so far (what ``info["episode_metrics"]`` holds at its
        end). Call it after an outer ``TimeLimit`` shorter than the task ended the episode:
        Gymnasium's wrapper truncates from outside, and ``gym.make`` gives the env itself no
        ``max_episode_steps`` (``env.unwrapped.spec.max_episode_steps`` is None), so the env
        cannot know that its last step was the last."""
        if self._acc is None:
            raise RuntimeError("call reset() before episode_metrics()")
        acc, t = self._acc, self.simulation.state.t
        em = acc.summary(tuple(self.controller.assist_names))
        em["completed"] = float(t >= self.task.duration_s - 1e-9 if completed is None
                                else completed)
        # total variation of the assistance (normalised to its range, mean over the
        # parameters) per second: how much the level moves; 0 for a constant setting
        em["assist_tv_per_s"] = self._tv / max(t, 1e-9)
        em.update(self.controller.finalise_diag(acc.diag_sums, acc.n, self.dt_s))
        return em

    def _obs(self, st, des, x, xd) -> np.ndarray:
        """The observation at the state ``st`` (``des``, ``x``, ``xd``: the task's and the
        plant's values there)."""
        spec = self.env_spec
        m, task, t = spec.plant.dim, spec.task, st.t
        ph = 2.0 * np.pi * t / task.phase_period_s
        last = self._last
        return self.observation.vector({
            "error": des[:m] - x, "error_rate": des[m:2 * m] - xd,
            "desired_velocity": des[m:2 * m], "measured_force": st.f_meas,
            "assist_normalised": 2.0 * (st.assist - self._lo) / self._span - 1.0,
            "phase_sin_cos": (np.sin(ph), np.cos(ph)), "progress": t / task.duration_s,
            "last_rms_error": last["rms_error"], "last_patient_power": last["patient_power"],
            "last_robot_power": last["robot_power"]})

    # -- rendering (rehab_envs/envs/render.py) -------------------------------------------------
    def render(self):
        """An RGB frame (H, W, 3) of the robot, the patient's arm, the path and the target
        (:class:`~rehab_envs.envs.render.SceneRenderer`)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = SceneRenderer(self.plant, self.task, self.render_size)
        sim = self.simulation
        if self._acc is None:     # before the first reset: the task's start
            return self._renderer.frame(self.plant.initial_state(*self.task.start()), 0.0,
                                        sim.task_params)
        return self._renderer.frame(sim.state.s, sim.state.t, sim.task_params)

    # -- pickling and copying: the simulation rebuilds its loop and MuJoCo data itself; the
    # GL renderer is rebuilt on the next render(); the episode (state, accumulator,
    # generators) travels with the object, so a copy continues the episode bit for bit
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        del state["_io_arrays"]          # a view of _io: rebuilt on load, not copied apart
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._io_arrays = self._io[self._io_sl.x.start:]

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.simulation.close()


def _check_only_spec(spec: EnvSpec, given: dict, params) -> None:
    """With ``env_spec=``, the other arguments may only be their defaults or what
    ``gym.make`` hands over for ``registry_id`` (the spec holds every setting)."""
    if not isinstance(spec, EnvSpec):
        raise TypeError(f"env_spec must be a rehab_envs.envs.spec.EnvSpec, got "
                        f"{type(spec).__name__}")
    rid = given.get("registry_id")
    if rid is not None and spec.registry_id not in (None, rid):
        raise ValueError(f"AssistEnv: env_spec is of {spec.registry_id!r}, made as {rid!r}")
    registered = registry.ENVS.get(rid, {}) if rid is not None else {}
    for k, v in given.items():
        if k == "registry_id" or v == params[k].default or (k in registered and v == registered[k]):
            continue
        raise ValueError(f"AssistEnv: env_spec holds every setting; got {k}={v!r} as well")
