"""One composition simulated: a plant, a bound controller, a patient and a task, stepped at 1 kHz.

:class:`Simulation` is what every runner drives — the Gymnasium env (``envs/assist_env.py``),
the vector env (through :class:`BatchSimulation`), the paper reproductions
(``reproduce/``) — and it is the only owner of the compiled loop (``core/kernel.py``) or
of the MuJoCo model and data (``core/mj_loop.py``). It knows nothing of actions,
observations or rewards: those belong to whoever drives it (dm_control's ``Physics``
beside its ``Environment``).

The episode's mutable part is one public, picklable :class:`EpisodeState` (plant state,
time, the robot force the patient feels, the last measured force, the held assistance,
controller and patient memory, the sampled patient); :attr:`Simulation.state` gets it and
sets a copy of it, so a copy of a simulation continues bit for bit.
:meth:`Simulation.run` steps the loop ``n`` times at a held assistance and returns a
:class:`Block`: the logged rows as named views (``block.x``, ``block.f_h``,
``block.F_cmd``, ``block.cdiag``… of :data:`rehab_envs.core.layout.LOG_ENTRIES`), how many
steps ran, whether the state blew up, and the interaction coordinates at its end. What a
block *means* (metrics, safety events) is :func:`rehab_envs.metrics.summarise_block`, a
pure function of the block and the fixed components.

Randomness: the patient is sampled from ``np.random.default_rng(patient_seed)`` (or a
generator the caller passes); the per-step noise comes from the generator (or the array)
given to :meth:`Simulation.run` — the env passes its own seeded ``np_random``.

:class:`BatchSimulation` runs N simulations of one composition together: their loops in
few GIL-free compiled calls on worker threads (``core/batch.py``), each instance the same
compiled function on the same inputs as alone, so bit for bit N single simulations.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rehab_envs.core.batch import make_batch_runner
from rehab_envs.core.components import BoundController, Patient, Plant, Task
from rehab_envs.core.kernel import make_runner
from rehab_envs.core.layout import LOG_ENTRIES, LogLayout
from rehab_envs.core.mj_loop import make_mujoco_runner, mj_functions, mj_views

BACKENDS = ("analytic", "mujoco")


def make_loop(plant: Plant, controller, patient: Patient, task: Task):
    """The generated loop module of this composition (:func:`rehab_envs.core.kernel.make_runner`;
    ``controller`` bound or not: only its kernels are read)."""
    k = plant.kernels
    return make_runner(task.desired, k.observe, k.model, k.regressor, k.actuate, k.deriv,
                       k.measure, controller.control, patient.force, controller.reference,
                       human_jacobian=k.human_jacobian)


@dataclass
class EpisodeState:
    """Everything of one episode that changes while it runs (public, picklable).

    Arrays are float64. The memories are updated in place by the loop; a
    :class:`BatchSimulation` may replace them by views of rows of its stacked arrays (same
    values). ``patient_info`` is what the patient's ``reset`` returned about the sampled
    patient (its parameters), ``pat_p`` its parameter array.
    """

    s: np.ndarray               #: plant state (the plant's own vector)
    t: float                    #: simulated time, s
    F_prev: np.ndarray          #: robot force of the last step (what the patient feels)
    f_meas: np.ndarray          #: the interaction force measured at the last step
    assist: np.ndarray          #: the assistance held (physical units)
    ctrl_mem: np.ndarray        #: controller memory
    pat_p: np.ndarray           #: the sampled patient's parameter array
    pat_mem: np.ndarray         #: patient memory
    patient_seed: int           #: the seed the patient was sampled with
    patient_info: dict          #: the sampled patient's parameters (``Patient.reset``'s info)

    def copy(self) -> "EpisodeState":
        """A deep copy (new arrays: neither shares memory with the other)."""
        return EpisodeState(self.s.copy(), float(self.t), self.F_prev.copy(),
                            self.f_meas.copy(), self.assist.copy(), self.ctrl_mem.copy(),
                            self.pat_p.copy(), self.pat_mem.copy(), int(self.patient_seed),
                            copy.deepcopy(self.patient_info))


class Block:
    """The rows one :meth:`Simulation.run` logged, as named views (one row per 1 kHz step).

    ``block.<entry>`` for every log entry of :data:`~rehab_envs.core.layout.LOG_ENTRIES`
    (``t`` is 1-D, the others ``(n_done, size)``), also as ``block["<entry>"]``;
    ``log`` is the raw ``(n_done, width)`` rows. ``n_steps`` steps were asked for and
    ``n_done`` ran (fewer when the state became non-finite: ``blown``); ``assist`` is the
    assistance they held; ``x_end``, ``xdot_end`` the interaction coordinates at the end.
    The views share the simulation's log buffer, which the next ``run`` overwrites:
    :meth:`copy` keeps a block.
    """

    __slots__ = ("log", "n_steps", "n_done", "blown", "assist", "x_end", "xdot_end", "_slices")

    def __init__(self, log, slices, n_steps, n_done, blown, assist, x_end, xdot_end):
        self.log = log
        self._slices = slices
        self.n_steps = n_steps
        self.n_done = n_done
        self.blown = blown
        self.assist = assist
        self.x_end = x_end
        self.xdot_end = xdot_end

    def __getitem__(self, name: str) -> np.ndarray:
        sl = self._slices.get(name)
        if sl is None:
            raise KeyError(f"log has no entry {name!r}; entries: {list(self._slices)}")
        return self.log[:, sl.start] if name == "t" else self.log[:, sl]

    def keys(self):
        return self._slices.keys()

    def as_dict(self) -> dict[str, np.ndarray]:
        """Every entry's view, by name (what ``LogLayout.split`` gives)."""
        return {name: self[name] for name in self._slices}

    def copy(self) -> "Block":
        return Block(self.log.copy(), self._slices, self.n_steps, self.n_done, self.blown,
                     self.assist.copy(), self.x_end.copy(), self.xdot_end.copy())


def _entry_view(name: str, doc: str) -> property:
    if name == "t":
        return property(lambda self: self.log[:, self._slices["t"].start], doc=doc)
    return property(lambda self: self.log[:, self._slices[name]], doc=doc)


for _e in LOG_ENTRIES:     # block.x, block.f_h, … from the one log declaration
    setattr(Block, _e.name, _entry_view(_e.name, f"{_e.doc} ({_e.unit})"))
del _e


class Simulation:
    """A plant, a bound controller, a patient and a task, stepped by the 1 kHz loop.

    ``backend``: ``"analytic"`` (the compiled RK4 loop) or ``"mujoco"`` (the same
    controller and patient kernels, MuJoCo integrating the plant's MJCF). ``dt_s``: the
    control step; ``action_period_s``: the longest block :meth:`run` is usually asked for
    (the log buffer's length; a longer run allocates a longer buffer). ``model_params``:
    the controller's model of the plant (default ``plant.model_param_array()``).
    """

    def __init__(self, plant: Plant, controller: BoundController, patient: Patient, task: Task,
                 *, backend: str = "analytic", dt_s: float = 0.001,
                 action_period_s: float | None = None, model_params: np.ndarray | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if not isinstance(controller, BoundController) or controller.plant is not plant:
            raise ValueError("Simulation: controller must be a BoundController bound to this "
                             "plant (controller.bind(plant))")
        if task.dim != plant.dim:
            raise ValueError(f"task {task.name!r} has dimension {task.dim}, plant "
                             f"{plant.name!r} has {plant.dim}")
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"Simulation: dt_s must be a finite number > 0, got {dt_s!r}")
        period = dt_s if action_period_s is None else float(action_period_s)
        n_sub = period / dt_s
        if abs(n_sub - round(n_sub)) > 1e-6 * max(n_sub, 1.0) or round(n_sub) < 1:
            raise ValueError(f"Simulation: action_period_s ({period}) must be a whole "
                             f"multiple of dt_s ({dt_s})")
        self.plant, self.controller, self.patient, self.task = plant, controller, patient, task
        self.backend = backend
        self.dt_s = float(dt_s)
        self.n_substeps = int(round(n_sub))
        self.n_patient_noise = int(patient.n_noise)
        self.n_noise = self.n_patient_noise + int(plant.n_sensor_noise)
        self.layout = LogLayout(m=plant.dim, n_u=plant.n_u, n_cdiag=len(controller.diag_names),
                                n_pdiag=len(patient.diag_names))
        # the loop's arguments: writable float64 arrays (numba compiles per array type)
        self._task_p = np.array(task.param_array(), dtype=float)
        self._plant_p = np.array(plant.param_array(), dtype=float)
        self._model_p = (np.array(plant.model_param_array(), dtype=float) if model_params is None
                         else np.array(model_params, dtype=float))
        self._ctrl_p = controller.params.copy()
        self._slices = self.layout.slices()
        self._f_meas_col = self._slices["f_meas"]
        self._log = np.zeros((self.n_substeps, self.layout.width))
        self._state: EpisodeState | None = None
        self._mj = self._mj_compiled = None
        self._loop = make_loop(plant, controller, patient, task)

    # -- the fixed parts (the loop's parameter arrays: read, never write) ----------------------
    @property
    def loop(self):
        """The generated loop module (``run``, ``control_step``; :func:`make_loop`)."""
        return self._loop

    @property
    def task_params(self) -> np.ndarray:
        return self._task_p

    @property
    def plant_params(self) -> np.ndarray:
        return self._plant_p

    @property
    def model_params(self) -> np.ndarray:
        return self._model_p

    @property
    def controller_params(self) -> np.ndarray:
        return self._ctrl_p

    @property
    def mujoco_compiled(self) -> bool:
        """Whether the MuJoCo backend runs the compiled loop (the plant has
        ``mujoco_kernels``); False before the first reset and on the analytic backend."""
        return self._mj_compiled is not None

    # -- the episode ---------------------------------------------------------------------------
    def reset(self, patient_seed: int, *, assist=None, patient_params: dict | None = None,
              patient_rng: np.random.Generator | None = None) -> EpisodeState:
        """Start an episode at the task's start with patient ``patient_seed``.

        The patient is ``patient.reset(np.random.default_rng(patient_seed), plant, task)``
        (``patient_rng``: another generator to sample from, e.g. one the caller then draws
        its noise from). ``patient_params`` replaces some of the sampled patient's
        parameters (keys of its info dict; :meth:`Patient.reset_with`): the same patient
        otherwise (same random draws). ``assist``: the assistance held until the first
        :meth:`run` (default: the controller's paper setting). Returns the (live) state.
        """
        if isinstance(patient_seed, (bool, np.bool_)) or not (
                isinstance(patient_seed, (int, np.integer)) and patient_seed >= 0):
            raise ValueError(f"patient_seed must be a non-negative int, got {patient_seed!r}")
        if patient_params is not None and not isinstance(patient_params, dict):
            raise ValueError(f"patient_params must be a dict or None, got "
                             f"{type(patient_params).__name__}")
        rng = np.random.default_rng(patient_seed) if patient_rng is None else patient_rng
        if patient_params:
            pat_p, pat_mem, info = self.patient.reset_with(rng, self.plant, self.task,
                                                           patient_params)
        else:
            pat_p, pat_mem, info = self.patient.reset(rng, self.plant, self.task)
        x0, xd0 = self.task.start()
        s = self.plant.initial_state(x0, xd0)
        ctrl_mem = self.controller.initial_memory(s)
        m = self.plant.dim
        self._state = EpisodeState(s, 0.0, np.zeros(m), np.zeros(m), self._assist(assist),
                                   ctrl_mem, pat_p, pat_mem, int(patient_seed), info)
        if self.backend == "mujoco":
            self._mujoco_sync()
        return self._state

    def _assist(self, value) -> np.ndarray:
        c = self.controller
        if value is None:
            return np.asarray(c.assist_default, float).copy()
        a = np.asarray(value, dtype=float).reshape(-1)
        if a.shape != c.assist_low.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"assist must be {c.assist_low.size} finite value(s) "
                             f"({', '.join(c.assist_names)}), got {value!r}")
        return a

    @property
    def state(self) -> EpisodeState:
        """The live episode state (``state.copy()`` for a snapshot); setting it stores a
        copy (and re-syncs MuJoCo's data from ``s``)."""
        if self._state is None:
            raise RuntimeError("call reset() first: the simulation has no episode yet")
        return self._state

    @state.setter
    def state(self, value: EpisodeState) -> None:
        if not isinstance(value, EpisodeState):
            raise TypeError(f"state must be an EpisodeState, got {type(value).__name__}")
        m, k = self.plant.dim, self.controller.assist_low.shape[0]
        for name, shape in (("s", (self.plant.n_state,)), ("F_prev", (m,)), ("f_meas", (m,)),
                            ("assist", (k,))):
            got = np.shape(getattr(value, name))
            if got != shape:
                raise ValueError(f"state.{name} must have shape {shape}, got {got}")
        self._state = value.copy()
        if self.backend == "mujoco":
            self._mujoco_sync()

    def observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, ẋ, des)`` now: the true interaction coordinates and the task's desired
        ``[x_d, ẋ_d, ẍ_d]`` at the current time."""
        st = self.state
        x, xd = self.plant.kernels.observe(st.s, self._plant_p)
        return x, xd, self.task.desired(st.t, self._task_p)

    def run(self, n_steps: int, assist, noise=None) -> Block:
        """Run ``n_steps`` control steps holding ``assist`` (physical units, float64).

        ``noise``: None (no noise), a ``numpy.random.Generator`` (``n_steps × n_noise``
        standard normals drawn from it), or an array of at least that shape (patient's
        columns first, then the sensor's). Stops early on a non-finite state (``blown``).
        """
        st = self._state
        if st is None:
            raise RuntimeError("call reset() before run()")
        n = int(n_steps)
        if type(noise) is np.random.Generator:     # the env's case, without a call
            noise = noise.standard_normal((n, self.n_noise)) if self.n_noise else np.zeros((n, 0))
        else:
            noise = self._noise(n, noise)
        log = self._log if n <= self._log.shape[0] else self._grow_log(n)
        if self.backend == "analytic":
            s, F_prev, done = self._loop.run(st.s, st.t, self.dt_s, n, assist, self._task_p,
                                             self._plant_p, self._model_p, self._ctrl_p,
                                             st.ctrl_mem, st.pat_p, st.pat_mem, noise,
                                             self.n_patient_noise, st.F_prev, log)
        else:
            s, F_prev, done = self._run_mujoco(st, n, assist, noise, log)
        return self._finish(s, F_prev, done, n, assist, log)

    def _noise(self, n: int, noise) -> np.ndarray:
        k = self.n_noise
        if noise is None:
            return np.zeros((n, k))
        if isinstance(noise, np.random.Generator):
            return noise.standard_normal((n, k)) if k else np.zeros((n, 0))
        arr = np.asarray(noise, dtype=float)
        if arr.ndim != 2 or arr.shape[0] < n or arr.shape[1] != k:
            raise ValueError(f"noise must be a generator or an array of shape ({n}, {k}) "
                             f"(patient {self.n_patient_noise} + sensor columns), got "
                             f"{arr.shape}")
        return arr

    def _grow_log(self, n: int) -> np.ndarray:
        self._log = np.zeros((n, self.layout.width))
        return self._log

    def _finish(self, s, F_prev, done: int, n: int, assist, log) -> Block:
        """The state after a loop ran ``done`` of ``n`` steps, and their block."""
        st = self._state
        blown = done < n or not np.isfinite(s).all()
        st.s, st.F_prev = s, F_prev
        st.t += done * self.dt_s
        st.assist = assist
        if done:
            st.f_meas = log[done - 1, self._f_meas_col].copy()
        x, xd = self.plant.kernels.observe(s, self._plant_p)
        return Block(log[:done], self._slices, n, done, blown, assist, x, xd)

    # -- MuJoCo --------------------------------------------------------------------------------
    def _mujoco_sync(self) -> None:
        """MuJoCo's model and data (built once) reset to the state's ``s``."""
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
        self.plant.mujoco_reset(model, data, self._state.s)

    def _run_mujoco(self, st: EpisodeState, n: int, assist, noise, log):
        model, data = self._mj
        if self._mj_compiled is not None:
            runner, fns, views = self._mj_compiled
            return runner.run_mujoco(st.s, st.t, self.dt_s, n, assist, self._task_p,
                                     self._plant_p, self._model_p, self._ctrl_p, st.ctrl_mem,
                                     st.pat_p, st.pat_mem, noise, self.n_patient_noise,
                                     st.F_prev, log, fns, model._address, data._address, views)
        return self._run_mujoco_python(st, n, assist, noise, log)

    def _run_mujoco_python(self, st: EpisodeState, n: int, assist, noise, log):
        """The MuJoCo loop in Python, for plants without compiled MuJoCo kernels."""
        import mujoco
        model, data = self._mj
        s, F_prev = st.s, st.F_prev
        t0, dt = st.t, self.dt_s
        apply, state, mj_step = self.plant.mujoco_apply, self.plant.mujoco_state, mujoco.mj_step
        step = self._loop.control_step
        for i in range(n):
            u, f_h, F_eff = step(t0 + i * dt, s, assist, self._task_p, self._plant_p,
                                 self._model_p, self._ctrl_p, st.ctrl_mem, st.pat_p, st.pat_mem,
                                 noise[i], self.n_patient_noise, F_prev, dt, log[i])
            apply(model, data, u, f_h)
            mj_step(model, data)
            s_new = state(model, data)
            if not np.isfinite(s_new).all():
                return s, F_prev, i
            s, F_prev = s_new, F_eff
        return s, F_prev, n

    # -- pickling and copying: the generated loop (a module) and MuJoCo's model and data are
    # rebuilt on load; the episode state travels, so a copy continues the episode
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_loop"] = state["_mj"] = state["_mj_compiled"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._loop = make_loop(self.plant, self.controller, self.patient, self.task)
        if self.backend == "mujoco" and self._state is not None:
            self._mujoco_sync()

    def close(self) -> None:
        """Drop MuJoCo's model and data (rebuilt by the next reset)."""
        self._mj = self._mj_compiled = None


# ---- N simulations together --------------------------------------------------------------

_BATCHED = ("ctrl_mem", "pat_p", "pat_mem")


class BatchSimulation:
    """N :class:`Simulation` objects of one composition run together.

    Analytic backend: the per-episode arrays (controller memory, patient parameters and
    memory) of every instance are views of rows of stacked arrays, bound when an instance
    first runs after a reset, zero-padded to the longest instance (a patient's delay buffer
    is sized by its reaction delay, so memories differ in length). The kernels index their
    memory through sizes held in their parameter arrays (the kernel ABI,
    docs/architecture.md), never through the memory's own length, so the padding is never
    read. One :meth:`run` writes every instance's inputs into stacked arrays and runs
    contiguous ranges of instances on ``num_threads`` threads (the calling one waits), each
    range one GIL-free compiled call of the same loop a single simulation runs. MuJoCo
    backend: the instances run one after the other.
    """

    def __init__(self, simulations: Sequence[Simulation], num_threads: int = 1):
        sims = list(simulations)
        if not sims:
            raise ValueError("BatchSimulation needs at least one simulation")
        s0 = sims[0]
        for i, s in enumerate(sims):
            if s._loop is not s0._loop or s.backend != s0.backend or s.dt_s != s0.dt_s \
                    or s.n_substeps != s0.n_substeps:
                raise ValueError(f"BatchSimulation: simulation {i} is another composition, "
                                 f"backend, dt_s or action period than simulation 0")
        N = len(sims)
        self.simulations = sims
        self.num_threads = max(1, min(N, int(num_threads)))
        self.backend = s0.backend
        n_sub, width = s0.n_substeps, s0.layout.width
        self._S = np.zeros((N, s0.plant.n_state))
        self._F = np.zeros((N, s0.plant.dim))
        self._A = np.zeros((N, s0.controller.assist_low.shape[0]))
        self._T0 = np.zeros(N)
        self._NSUB = np.zeros(N, dtype=np.int64)
        self._NDONE = np.zeros(N, dtype=np.int64)
        self._NOISE = np.zeros((N, n_sub, s0.n_noise))
        self._LOG = np.zeros((N, n_sub, width))
        # per-instance constants stacked; each instance logs into its row of the stacked log
        self._TASK_P = np.stack([s._task_p for s in sims])
        self._PLANT_P = np.stack([s._plant_p for s in sims])
        self._MODEL_P = np.stack([s._model_p for s in sims])
        self._CTRL_P = np.stack([s._ctrl_p for s in sims])
        for i, s in enumerate(sims):
            s._log = self._LOG[i]
        self._stacked: dict[str, np.ndarray] = {}
        self._bound: list[dict | None] = [None] * N   # the views each instance's state holds
        self._batch = make_batch_runner(s0._loop) if self.backend == "analytic" else None
        self._bounds = [round(j * N / self.num_threads) for j in range(self.num_threads + 1)]
        self._pool = None

    @property
    def logs(self) -> np.ndarray | None:
        """The stacked logs ``(N, n_sub, width)`` every instance's block views (analytic
        backend; None on MuJoCo's): row ``i``'s first ``n_done[i]`` rows are its last block."""
        return None if self._batch is None else self._LOG

    @property
    def n_done(self) -> np.ndarray:
        """Steps each instance's last :meth:`run` ran (int64, ``(N,)``)."""
        return self._NDONE

    def run(self, requests) -> list[Block]:
        """Run ``(i, n_steps, assist, noise)`` for each request (at most one per instance;
        as :meth:`Simulation.run`, ``n_steps`` at most the action period); the blocks in
        request order. Instances not asked for are left alone."""
        sims = self.simulations
        if self._batch is None:
            return [sims[i].run(n, assist, noise) for i, n, assist, noise in requests]
        n_sub = self._LOG.shape[1]
        self._NSUB[:] = 0
        draws = {}      # instance -> (generator, n): drawn on the worker threads
        k = self._NOISE.shape[2]
        for i, n, assist, noise in requests:
            sim = sims[i]
            st = sim.state
            if not 0 <= n <= n_sub:
                raise ValueError(f"instance {i}: n_steps must be in [0, {n_sub}], got {n}")
            self._bind(i, st)
            self._S[i] = st.s
            self._F[i] = st.F_prev
            self._A[i] = assist
            self._T0[i] = st.t
            self._NSUB[i] = n
            if type(noise) is np.random.Generator and k:
                draws[i] = (noise, n)
            else:
                self._NOISE[i, :n] = sim._noise(n, noise)
        if requests:
            self._run_batch(draws)
        return [sims[i]._finish(self._S[i].copy(), self._F[i].copy(), int(self._NDONE[i]), n,
                                assist, self._LOG[i])
                for i, n, assist, _ in requests]

    def _bind(self, i: int, st: EpisodeState) -> None:
        """Instance ``i``'s memories as views of rows of the stacked arrays (unless they
        already are): the loop updates them in place, so the instance and the batch share
        them."""
        bound = self._bound[i]
        if bound is not None and all(getattr(st, n) is bound[n] for n in _BATCHED):
            return
        views = {}
        for name in _BATCHED:
            value = getattr(st, name)
            if value.ndim != 1:
                raise RuntimeError(f"instance {i}: {name} must be 1-D to be batched, has shape "
                                   f"{value.shape}")
            stacked = self._stacked.get(name)
            if stacked is None or value.shape[0] > stacked.shape[1]:
                width = value.shape[0] if stacked is None else max(value.shape[0],
                                                                   stacked.shape[1] * 3 // 2)
                grown = np.zeros((len(self.simulations), width))
                if stacked is not None:      # keep the other instances' live arrays
                    for j, other in enumerate(self.simulations):
                        mine = self._bound[j]
                        live = None if mine is None else getattr(other._state, name, None)
                        if j != i and live is not None and live is mine[name]:
                            grown[j, :live.shape[0]] = live
                            mine[name] = grown[j, :live.shape[0]]
                            setattr(other._state, name, mine[name])
                self._stacked[name] = stacked = grown
            stacked[i, :] = 0.0
            stacked[i, :value.shape[0]] = value
            views[name] = stacked[i, :value.shape[0]]
            setattr(st, name, views[name])
        self._bound[i] = views

    def _run_batch(self, draws: dict) -> None:
        """The loops of every instance with N_SUB > 0: ranges of instances on
        ``num_threads`` threads, each one compiled call that releases the GIL. ``draws``:
        the instances whose noise a generator gives, drawn by the thread that runs them
        (numpy fills the array without the GIL: the draw is ~30 % of a five-bar step's
        Python), the same numbers as ``Simulation.run`` draws."""
        s0 = self.simulations[0]
        args = (self._S, self._T0, s0.dt_s, self._NSUB, self._A, self._TASK_P, self._PLANT_P,
                self._MODEL_P, self._CTRL_P, self._stacked["ctrl_mem"], self._stacked["pat_p"],
                self._stacked["pat_mem"], self._NOISE, s0.n_patient_noise, self._F, self._LOG,
                self._NDONE)
        batch = self._batch.run_batch
        noise = self._NOISE

        def run(*a):
            lo, hi = a[-2], a[-1]
            for i in range(lo, hi):
                d = draws.get(i)
                if d is not None:
                    d[0].standard_normal(out=noise[i, :d[1]])
            batch(*a)
        bounds = self._bounds
        if len(bounds) == 2:
            run(*args, bounds[0], bounds[1])
            return
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor
            self._pool = ThreadPoolExecutor(max_workers=len(bounds) - 1,
                                            thread_name_prefix="rehab-batch")
        # every range on a worker, the calling thread waits: measured, running one range on
        # the calling thread made the woken worker queue behind it on the same core
        futures = [self._pool.submit(run, *args, bounds[j], bounds[j + 1])
                   for j in range(len(bounds) - 1)]
        for f in futures:
            f.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        for s in self.simulations:
            s.close()
