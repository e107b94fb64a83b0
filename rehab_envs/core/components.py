"""What a plant, controller, patient and task provide: abstract base classes (Python side).

The numerics live in ``numba.njit`` kernels with the ABI documented in
:mod:`rehab_envs.core.kernel`; these classes are the thin objects that own a component's
parameters, build its float64 parameter/memory arrays, and hand its kernels to the env. An
env is *composed* from one of each (docs/architecture.md): nothing here knows which plant
runs with which controller.

Every component subclasses its base here. Abstract methods are what a component must
provide (a class that leaves one out is a ``TypeError`` when it is constructed). Every
optional capability is *declared* here, as a typed attribute with its default or a method
with a documented no-op default, so the env reads it directly and never probes with
``hasattr``: a misspelt override is an error (an unknown diag role is rejected by
:meth:`Controller.bind`), not a silently disabled metric.

A controller is bound to a plant once (:meth:`Controller.bind`), which returns a frozen
:class:`BoundController`: its parameter array, assistance space, diag names and roles and
kernels, computed once with no hidden state left on the controller.
"""
from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np


def resolve_params(owner: str, params_cls, params, overrides: dict):
    """``params`` as given, or ``params_cls(**overrides)``; a clear error for anything else.

    Every plant (and controller) takes either a complete frozen parameter object or
    keyword overrides of its fields, never both.
    """
    if params is not None and overrides:
        raise ValueError(f"{owner}: pass either params= or field overrides, not both")
    if params is not None:
        if not isinstance(params, params_cls):
            raise ValueError(f"{owner}: params must be a {params_cls.__name__}, "
                             f"got {type(params).__name__}")
        return params
    try:
        return params_cls(**overrides)
    except TypeError as exc:
        allowed = sorted(params_cls.__dataclass_fields__)
        raise ValueError(f"{owner}: {exc}; allowed fields: {allowed}") from None


def _readonly(a, dtype=float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def _role_index(owner: str, role: str, name: str | None, names: tuple[str, ...]) -> int | None:
    """Index of the diag ``name`` declared for ``role``; a clear error if it is not a diag."""
    if name is None:
        return None
    if name not in names:
        raise ValueError(f"{owner}: {role} = {name!r} is not one of its diag names {list(names)}")
    return names.index(name)


def _require(obj, what: str, names: tuple[str, ...]) -> None:
    """The attributes a component must carry (class or instance attributes)."""
    missing = [n for n in names if n not in dir(obj)]
    if missing:
        raise TypeError(f"{what} {type(obj).__name__} lacks required attribute(s) {missing} "
                        f"(see rehab_envs.core.components.{what.capitalize()})")


class PlantKernels(NamedTuple):
    """The plant's njit functions (see :mod:`rehab_envs.core.kernel` for signatures): each
    takes its outputs as optional out-parameters (or, the older form, returns them);
    :func:`rehab_envs.core.kernel.kernel_abi` checks the signature when the loop is built
    and names the slot and the signature it wants otherwise."""

    observe: Callable
    model: Callable
    regressor: Callable
    actuate: Callable
    deriv: Callable
    measure: Callable
    human_jacobian: Callable


# ---- plant ------------------------------------------------------------------------------

class Plant(abc.ABC):
    """A robot (and the patient's limb it carries) in interaction coordinates.

    Required attributes (class or instance): ``name``, ``dim`` (m), ``n_state``, ``n_u``,
    ``n_sensor_noise`` (standard normals per step consumed by ``measure``), ``coord_names``,
    ``coord_unit`` ("m" or "rad"), ``force_unit`` ("N" or "N·m"), ``human_capacity`` (healthy
    voluntary force/torque per coordinate) and ``kernels`` (:class:`PlantKernels`).
    """

    name: str
    dim: int
    n_state: int
    n_u: int
    n_sensor_noise: int
    coord_names: tuple[str, ...]
    coord_unit: str
    force_unit: str
    human_capacity: np.ndarray
    kernels: PlantKernels

    # -- optional capabilities (declared defaults) --
    #: the patient's force and the commanded force above this norm is a safety event (None: no limit)
    safety_force_limit: float | None = None
    #: a rendered stiffness (the controller's stiffness diag) above this is a safety event
    impedance_limit_n_per_m: float | None = None
    #: ``measure`` reports the patient's force *plus* the arm's gravity G (F/T sensors on
    #: the arm): a controller that wants the patient's own force adds G back (AAN)
    measured_force_includes_gravity: bool = False
    #: viscous friction per coordinate a controller's reference model may include (AAN's B_ref)
    viscous_friction: float | np.ndarray = 0.0
    #: the patient's capacity at his own joints (τ_h = J_hᵀ f_h); None: ``human_capacity``
    human_joint_capacity: np.ndarray | None = None
    #: the control period the plant's actuator model integrates with (e.g. an implicit
    #: friction step); the env requires its ``dt_s`` to equal it. None: any step.
    actuator_dt_s: float | None = None

    @abc.abstractmethod
    def param_array(self) -> np.ndarray:
        """The true plant parameters as the kernels' ``plant_p``."""

    @abc.abstractmethod
    def model_param_array(self, **variant: Any) -> np.ndarray:
        """The controller's view ``model_p`` (e.g. ``exclude_human=True``)."""

    @abc.abstractmethod
    def initial_state(self, x0: np.ndarray, xdot0: np.ndarray) -> np.ndarray:
        """State vector s at interaction position ``x0`` and velocity ``xdot0``."""

    @abc.abstractmethod
    def contains(self, x: np.ndarray) -> bool:
        """Whether ``x`` is inside the reachable, non-singular workspace."""

    def theta(self) -> np.ndarray:
        """The dynamic parameters θ of ``kernels.regressor`` (``Y θ = D a + C v + G``).
        Default: none (shape (0,)), for a plant whose regressor returns shape (m, 0)."""
        return np.zeros(0)

    def _check_variant(self, variant: dict, allowed: str) -> None:
        """The error every ``model_param_array`` gives for an unknown variant keyword."""
        if variant:
            raise ValueError(f"{type(self).__name__}.model_param_array: unknown variant "
                             f"{sorted(variant)}; allowed: {allowed}")

    # -- MuJoCo backend (optional; rendering needs mjcf and mujoco_reset) --
    def mjcf(self) -> str:
        """MJCF text generated from the same parameter dataclass."""
        raise NotImplementedError(f"plant {self.name!r} has no MJCF: the MuJoCo backend and "
                                  "rendering are unavailable")

    def mujoco_model(self):
        """The compiled :meth:`mjcf` (a ``mujoco.MjModel``)."""
        import mujoco
        return mujoco.MjModel.from_xml_string(self.mjcf())

    def mujoco_reset(self, model, data, s: np.ndarray) -> None:
        """Set ``data.qpos/qvel`` from the plant state ``s``."""
        raise NotImplementedError(f"plant {self.name!r} has no MuJoCo backend (mujoco_reset)")

    def mujoco_state(self, model, data) -> np.ndarray:
        """The plant state ``s`` read back from ``data``."""
        raise NotImplementedError(f"plant {self.name!r} has no MuJoCo backend (mujoco_state)")

    def mujoco_apply(self, model, data, u: np.ndarray, f_h: np.ndarray) -> None:
        """Apply the actuator commands ``u`` and the patient's force ``f_h`` for one step."""
        raise NotImplementedError(f"plant {self.name!r} has no MuJoCo backend (mujoco_apply)")

    def mujoco_kernels(self) -> tuple[Callable, Callable] | None:
        """``(mj_apply, mj_state)``: njit kernels doing what :meth:`mujoco_apply` and
        :meth:`mujoco_state` do, for the compiled MuJoCo loop (:mod:`rehab_envs.core.mj_loop`,
        signatures there). Default None: the env steps MuJoCo from Python with the two
        methods (slower, same physics)."""
        return None

    def mujoco_ids(self, model) -> np.ndarray:
        """The integer ids (sites, bodies, joint addresses) the :meth:`mujoco_kernels` read
        from their ``mj[5]``, looked up once per model. Default: none."""
        return np.zeros(0, dtype=np.int64)

    def check(self) -> None:
        """TypeError if a required attribute is missing (the env calls it once)."""
        _require(self, "plant", ("name", "dim", "n_state", "n_u", "n_sensor_noise",
                                 "coord_names", "coord_unit", "force_unit", "human_capacity",
                                 "kernels"))


# ---- controller -------------------------------------------------------------------------

@dataclass(frozen=True)
class Assistance:
    """The controller's assistance parameters on one plant: what the policy's action sets.

    ``low``/``high`` is the physical range the action's [-1, 1] maps to, ``default`` the
    paper's setting and ``more_help`` +1 or −1 per parameter: the direction in which a
    larger value helps more (adaptive baselines move along it).
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    default: np.ndarray
    more_help: np.ndarray
    span: np.ndarray = dataclasses.field(init=False, repr=False)   #: high − low

    def __post_init__(self):
        k = len(self.names)
        for f in ("low", "high", "default", "more_help"):
            a = _readonly(np.reshape(getattr(self, f), -1))
            if a.shape != (k,):
                raise ValueError(f"Assistance.{f} needs {k} values ({self.names}), got {a.shape}")
            object.__setattr__(self, f, a)
        object.__setattr__(self, "span", _readonly(self.high - self.low))
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "units", tuple(self.units))
        if len(self.units) != k:
            raise ValueError(f"Assistance.units needs {k} entries, got {self.units}")
        if not np.all(self.low < self.high):
            raise ValueError(f"Assistance: low < high needed, got {self.low} .. {self.high}")
        if not np.all(np.isin(self.more_help, (-1.0, 1.0))):
            raise ValueError(f"Assistance.more_help must be +1 or -1, got {self.more_help}")


class Controller(abc.ABC):
    """An analytic controller whose assistance parameters the policy chooses.

    Provide ``name``, the ``control`` kernel (``control = staticmethod(kernel)``),
    :meth:`param_array`, :meth:`initial_memory`, :meth:`assistance` and :meth:`diag_names_for`.
    """

    name: str
    #: optional kernel: where the loop evaluates the regressor ``Y = regressor(s, v, a, model_p)``
    reference: Callable | None = None
    #: diag roles (a name of :meth:`diag_names_for`, or None): a diag > 0.5 is a safety event
    safety_diag: str | None = None
    #: the rendered stiffness (N/m) checked against ``plant.impedance_limit_n_per_m``
    stiffness_diag: str | None = None

    @property
    @abc.abstractmethod
    def control(self) -> Callable:
        """The njit ``control`` kernel (kernel ABI)."""

    @abc.abstractmethod
    def param_array(self, plant: Plant) -> np.ndarray:
        """``ctrl_p`` for ``plant`` (pure: sets nothing on the controller)."""

    @abc.abstractmethod
    def initial_memory(self, plant: Plant, s0: np.ndarray) -> np.ndarray:
        """The kernel's ``mem`` at the episode's start state ``s0``."""

    @abc.abstractmethod
    def assistance(self, plant: Plant) -> Assistance:
        """The assistance parameters (names, units, range, default, more-help direction)."""

    @abc.abstractmethod
    def diag_names_for(self, plant: Plant) -> tuple[str, ...]:
        """What the kernel's diag output holds on ``plant``, in order."""

    # -- episode hooks (no-op defaults) --
    def summarise_diag(self, bound: "BoundController", blk: dict, assist) -> dict[str, float]:
        """Additive sums over one block of log rows (``blk``: a
        :class:`~rehab_envs.core.simulation.Block`, named views also by key, as
        ``LogLayout.split`` gives them). Default: none."""
        return {}

    def finalise_diag(self, bound: "BoundController", sums: dict, n: int,
                      dt: float) -> dict[str, float]:
        """Controller-specific episode metrics from the sums over ``n`` steps. Default: none."""
        return {}

    def bind(self, plant: Plant) -> "BoundController":
        """Everything the env needs of this controller on ``plant``, computed once."""
        names = tuple(self.diag_names_for(plant))
        owner = f"controller {self.name!r}"
        return BoundController(
            controller=self, plant=plant, name=self.name,
            params=_readonly(self.param_array(plant)), assistance=self.assistance(plant),
            diag_names=names,
            safety_index=_role_index(owner, "safety_diag", self.safety_diag, names),
            stiffness_index=_role_index(owner, "stiffness_diag", self.stiffness_diag, names))


@dataclass(frozen=True, eq=False)
class BoundController:
    """A controller bound to one plant (:meth:`Controller.bind`): immutable, no hidden state.

    ``params`` is the read-only ``ctrl_p``; the assistance space is also available under
    the names the env and the baselines use (``assist_names``, ``assist_low``, …);
    ``safety_index`` / ``stiffness_index`` are the diag columns of the controller's declared
    roles (None if it declares none); ``control`` and ``reference`` its kernels.
    ``controller`` is the unbound object (its configuration, e.g. ``scale_feedforward``).
    """

    controller: Controller
    plant: Plant
    name: str
    params: np.ndarray
    assistance: Assistance
    diag_names: tuple[str, ...]
    safety_index: int | None
    stiffness_index: int | None

    # the kernels are read from the controller's class, so a pickled env refers to them by
    # name (the generated loop imports them by module and name)
    @property
    def control(self) -> Callable:
        return self.controller.control

    @property
    def reference(self) -> Callable | None:
        return self.controller.reference

    @property
    def assist_names(self) -> tuple[str, ...]:
        return self.assistance.names

    @property
    def assist_units(self) -> tuple[str, ...]:
        return self.assistance.units

    @property
    def assist_low(self) -> np.ndarray:
        return self.assistance.low

    @property
    def assist_high(self) -> np.ndarray:
        return self.assistance.high

    @property
    def assist_span(self) -> np.ndarray:
        return self.assistance.span

    @property
    def assist_default(self) -> np.ndarray:
        return self.assistance.default

    @property
    def assist_more_help(self) -> np.ndarray:
        return self.assistance.more_help

    def initial_memory(self, s0: np.ndarray) -> np.ndarray:
        return self.controller.initial_memory(self.plant, s0)

    def summarise_diag(self, blk: dict, assist) -> dict[str, float]:
        return self.controller.summarise_diag(self, blk, assist)

    def finalise_diag(self, sums: dict, n: int, dt: float) -> dict[str, float]:
        return self.controller.finalise_diag(self, sums, n, dt)


# ---- patient ----------------------------------------------------------------------------

class Patient(abc.ABC):
    """A simulated patient: the ``force`` kernel and a per-episode sample (:meth:`reset`).

    Provide ``name``, ``n_noise`` (standard normals per step the kernel consumes),
    ``diag_names`` and ``force = staticmethod(kernel)``.
    """

    name: str
    n_noise: int = 0
    diag_names: tuple[str, ...] = ()
    #: diag role: the patient's voluntary power f_volᵀẋ (W), which the reward credits as
    #: the patient's own effort (tremor and reflexes are not); None: f_hᵀẋ is credited
    voluntary_power_diag: str | None = None

    @property
    @abc.abstractmethod
    def force(self) -> Callable:
        """The njit ``force`` kernel (kernel ABI)."""

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator, plant: Plant, task: "Task"
              ) -> tuple[np.ndarray, np.ndarray, dict]:
        """Sample this episode's patient: ``(pat_p, pat_mem, params_for_info)``."""

    def reset_with(self, rng: np.random.Generator, plant: Plant, task: "Task",
                   params: dict) -> tuple[np.ndarray, np.ndarray, dict]:
        """:meth:`reset` with some sampled parameters replaced by ``params`` (keys of the
        info dict ``reset`` returns), the patient otherwise the same (the same draws from
        ``rng``): e.g. a later session of a recovering patient. Default: not supported."""
        raise ValueError(f"patient {self.name!r} ({type(self).__name__}) has no parameters "
                         f"that patient_params could replace (got {sorted(params)})")

    def voluntary_power_index(self) -> int | None:
        """The diag column of :attr:`voluntary_power_diag` (a clear error if misspelt)."""
        name, names = self.voluntary_power_diag, self.diag_names
        if name is None or name in names:    # the common path, once per block: no message
            return None if name is None else names.index(name)
        return _role_index(f"patient {self.name!r}", "voluntary_power_diag", name,
                           tuple(names))


# ---- task -------------------------------------------------------------------------------

class Task(abc.ABC):
    """A therapy exercise: the desired trajectory ``desired(t, task_p)`` of dimension m.

    Provide ``name``, ``dim``, ``duration_s`` and ``desired = staticmethod(kernel)``.
    """

    name: str
    dim: int
    duration_s: float
    #: the exercise's period (s) for the observation's phase; None: the duration
    period_s: float | None = None

    @property
    @abc.abstractmethod
    def desired(self) -> Callable:
        """The njit ``desired`` kernel (kernel ABI)."""

    @abc.abstractmethod
    def param_array(self) -> np.ndarray:
        """``task_p``."""

    @abc.abstractmethod
    def start(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial interaction position and velocity of an episode."""

    def check_workspace(self, plant: Plant) -> None:
        """Raise ValueError if the path leaves ``plant``'s workspace. Default: no check."""
        return None

    @property
    def phase_period_s(self) -> float:
        """The period of the observation's phase: :attr:`period_s`, else the duration."""
        return self.duration_s if self.period_s is None else self.period_s
