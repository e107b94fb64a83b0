"""The component contract is enough: a plant, a controller and a task defined *here* run in
a Simulation and in AssistEnv, on both backends (docs/architecture.md §11).

The toy plant is a 1-DOF point mass on a damped spring, ``m ẍ + c ẋ + k x = F + f_h``
(state ``s = [x, ẋ]``), with its own MJCF (a slide joint with stiffness and damping); the
toy controller is a P-D law whose gain g is the assistance; the task holds x_d = 0 from a
start 5 cm away. With patient ``none`` the closed loop is the linear oscillator
``m ẍ + (c + g k_d) ẋ + (k + g k_p) x = 0``, whose solution is known in closed form.
"""
import math

import numpy as np
import pytest
from numba import njit

from rehab_envs.core.components import (Assistance, Controller, Patient, Plant, PlantKernels,
                                        Task)
from rehab_envs.core.simulation import Simulation
from rehab_envs.envs.assist_env import AssistEnv
from rehab_envs.patients import make_patient

MASS_KG, DAMP_NS_PER_M, SPRING_N_PER_M = 1.5, 2.0, 40.0
KP_N_PER_M, KD_NS_PER_M = 60.0, 3.0
X0_M = 0.05
DT_S = 0.001


# ---- the toy plant -------------------------------------------------------------------------
# The kernel ABI (rehab_envs.core.kernel): inputs, then the outputs as optional
# out-parameters that the kernel fills and returns; omitted (a Python caller), it allocates.
@njit(cache=True)
def toy_observe(s, p, x=None, xd=None):
    if x is None:
        x = np.empty(1)
    if xd is None:
        xd = np.empty(1)
    x[0], xd[0] = s[0], s[1]
    return x, xd


@njit(cache=True)
def toy_model(s, p, x=None, xd=None, D=None, C=None, G=None):
    if D is None:
        D = np.empty((1, 1))
    if C is None:
        C = np.empty((1, 1))
    if G is None:
        G = np.empty(1)
    x, xd = toy_observe(s, p, x, xd)
    D[0, 0], C[0, 0], G[0] = p[0], p[1], p[2] * s[0]
    return x, xd, D, C, G


@njit(cache=True)
def toy_regressor(s, v, a, p, Y=None):
    return np.empty((1, 0)) if Y is None else Y


@njit(cache=True)
def toy_actuate(s, F_cmd, p, u=None, F_eff=None):
    if u is None:
        u = np.empty(1)
    if F_eff is None:
        F_eff = np.empty(1)
    u[0] = F_eff[0] = F_cmd[0]
    return u, F_eff


@njit(cache=True)
def toy_deriv(s, u, f_h, p, out=None):
    if out is None:
        out = np.empty(2)
    out[0] = s[1]
    out[1] = (u[0] + f_h[0] - p[1] * s[1] - p[2] * s[0]) / p[0]
    return out


@njit(cache=True)
def toy_measure(s, f_h, p, noise, f_meas=None):
    if f_meas is None:
        f_meas = np.empty(1)
    f_meas[0] = f_h[0]
    return f_meas


@njit(cache=True)
def toy_human_jacobian(s, p, J=None):
    if J is None:
        J = np.empty((1, 1))
    J[0, 0] = 1.0
    return J


class SpringMass(Plant):
    name = "spring_mass"
    dim = 1
    n_state = 2
    n_u = 1
    n_sensor_noise = 0
    coord_names = ("x",)
    coord_unit = "m"
    force_unit = "N"
    human_capacity = np.array([40.0])
    kernels = PlantKernels(toy_observe, toy_model, toy_regressor, toy_actuate, toy_deriv,
                           toy_measure, toy_human_jacobian)

    def param_array(self):
        return np.array([MASS_KG, DAMP_NS_PER_M, SPRING_N_PER_M])

    def model_param_array(self, **variant):
        self._check_variant(variant, "(none)")
        return self.param_array()

    def initial_state(self, x0, xdot0):
        return np.array([x0[0], xdot0[0]], float)

    def contains(self, x):
        return bool(abs(x[0]) < 1.0)

    def mjcf(self):
        return f"""<mujoco model="spring_mass">
  <option timestep="{DT_S}" gravity="0 0 0" integrator="RK4"/>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0" stiffness="{SPRING_N_PER_M}"
             damping="{DAMP_NS_PER_M}"/>
      <inertial pos="0 0 0" mass="{MASS_KG}" diaginertia="1e-6 1e-6 1e-6"/>
      <geom type="sphere" size="0.02" contype="0" conaffinity="0"/>
      <site name="hand"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="1"/></actuator>
</mujoco>
"""

    def mujoco_reset(self, model, data, s):
        import mujoco
        data.qpos[0], data.qvel[0] = s[0], s[1]
        data.ctrl[:] = 0.0
        data.qfrc_applied[:] = 0.0
        mujoco.mj_forward(model, data)

    def mujoco_state(self, model, data):
        return np.array([data.qpos[0], data.qvel[0]])

    def mujoco_apply(self, model, data, u, f_h):
        data.ctrl[0] = u[0]
        data.qfrc_applied[0] = f_h[0]


# ---- the toy controller and task --------------------------------------------------------------
@njit(cache=True)
def toy_pd_control(t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt, F=None,
                   diag=None):
    """``F = g (k_p e + k_d ė)``; diag = [rendered stiffness g k_p]."""
    if F is None:
        F = np.empty(1)
    if diag is None:
        diag = np.empty(1)
    g = assist[0]
    F[0] = g * (ctrl_p[0] * (des[0] - x[0]) + ctrl_p[1] * (des[1] - xd[0]))
    diag[0] = g * ctrl_p[0]
    return F, diag


class ToyPD(Controller):
    name = "toy_pd"
    control = staticmethod(toy_pd_control)
    stiffness_diag = "stiffness_n_per_m"

    def param_array(self, plant):
        return np.array([KP_N_PER_M, KD_NS_PER_M])

    def initial_memory(self, plant, s0):
        return np.zeros(0)

    def assistance(self, plant):
        return Assistance(names=("gain",), units=("1",), low=[0.0], high=[1.0], default=[1.0],
                          more_help=[1.0])

    def diag_names_for(self, plant):
        return ("stiffness_n_per_m",)


@njit(cache=True)
def toy_hold_desired(t, p, des=None):
    if des is None:
        des = np.empty(3)
    des[:] = 0.0
    return des


@njit(cache=True)
def toy_hold_desired_returning(t, p):
    """The older returning form of a kernel: the loop runs it behind a generated wrapper."""
    return np.zeros(3)


@njit(cache=True)
def toy_deriv_two_args(s, u):
    return s.copy()


class Hold(Task):
    name = "hold"
    dim = 1
    duration_s = 2.0
    desired = staticmethod(toy_hold_desired)

    def param_array(self):
        return np.zeros(1)

    def start(self):
        return np.array([X0_M]), np.zeros(1)


def oscillator(t, m, c, k, x0):
    """x(t) of ``m ẍ + c ẋ + k x = 0`` from x(0) = x0, ẋ(0) = 0 (underdamped)."""
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    assert zeta < 1.0
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


def trajectory(backend, action):
    """x at the end of every 0.1 s period of one episode at a constant action."""
    env = AssistEnv(plant=SpringMass(), controller=ToyPD(), task=Hold(), patient="none",
                    backend=backend, dt_s=DT_S)
    env.reset(seed=0)
    ts, xs = [], []
    done = False
    while not done:
        _, reward, term, trunc, info = env.step(np.array([action], np.float32))
        assert np.isfinite(reward)
        ts.append(info["metrics"]["t_s"])
        xs.append(info["metrics"]["x"][0])
        done = term or trunc
    assert trunc and not term
    return np.array(ts), np.array(xs), info


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_free_oscillation_matches_the_closed_form(backend):
    """g = 0 (action −1): no control force, the plant alone; RK4 at 1 ms is exact to
    O(dt⁴): within 1e-10 m of the closed form over 2 s (measured 8e-13; MuJoCo's RK4 likewise)."""
    t, x, info = trajectory(backend, -1.0)
    exact = oscillator(t, MASS_KG, DAMP_NS_PER_M, SPRING_N_PER_M, X0_M)
    np.testing.assert_allclose(x, exact, rtol=0, atol=1e-10)
    assert info["episode_metrics"]["mean_gain"] == 0.0


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_assisted_oscillation_matches_the_closed_form(backend):
    """g = 1: ``m ẍ + (c + k_d) ẋ + (k + k_p) x = 0``. The force is held over each 1 ms
    step (zero-order hold), an O(dt) perturbation: within 0.5 % of the 5 cm start
    (measured 0.24 %)."""
    t, x, info = trajectory(backend, 1.0)
    exact = oscillator(t, MASS_KG, DAMP_NS_PER_M + KD_NS_PER_M, SPRING_N_PER_M + KP_N_PER_M, X0_M)
    np.testing.assert_allclose(x, exact, rtol=0, atol=0.005 * X0_M)
    # and more help tracks better than none (the assistance does something)
    _, x_free, _ = trajectory(backend, -1.0)
    assert np.sqrt(np.mean(x ** 2)) < 0.75 * np.sqrt(np.mean(x_free ** 2))


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_a_simulation_of_the_toy_matches_the_closed_form(backend):
    """The toy components in a Simulation directly, no env: 2 s in blocks of 0.1 s at g = 0
    (the plant alone), the logged x within 1e-10 m of the closed form at the logged times;
    the toy has no compiled MuJoCo kernels, so MuJoCo runs from Python."""
    plant = SpringMass()
    sim = Simulation(plant, ToyPD().bind(plant), make_patient("none"), Hold(), backend=backend,
                     dt_s=DT_S, action_period_s=0.1)
    sim.reset(0)
    assert not sim.mujoco_compiled
    blocks = [sim.run(100, np.array([0.0])).copy() for _ in range(20)]
    t = np.concatenate([b.t for b in blocks])
    x = np.concatenate([b.x[:, 0] for b in blocks])
    assert t[-1] == pytest.approx(1.999) and sim.state.t == pytest.approx(2.0)
    exact = oscillator(t, MASS_KG, DAMP_NS_PER_M, SPRING_N_PER_M, X0_M)
    np.testing.assert_allclose(x, exact, rtol=0, atol=1e-10)
    assert all(not b.blown for b in blocks) and np.all(blocks[0].cdiag == 0.0)


def test_both_backends_agree():
    """The same compiled controller drives both; MuJoCo's RK4 of the same ODE with the same
    held force agrees with the analytic RK4 to 1e-12 m (measured 1e-17)."""
    for action in (-1.0, 0.0, 1.0):
        _, xa, _ = trajectory("analytic", action)
        _, xm, _ = trajectory("mujoco", action)
        np.testing.assert_allclose(xm, xa, rtol=0, atol=1e-12)


def test_declared_roles_reach_the_env():
    env = AssistEnv(plant=SpringMass(), controller=ToyPD(), task=Hold(), patient="none")
    c = env.controller
    assert c.stiffness_index == 0 and c.safety_index is None
    assert c.assist_names == ("gain",) and c.controller.name == "toy_pd"
    assert env.observation_space.shape == (4 * 1 + 1 + 6,)
    with pytest.raises(ValueError):
        c.params[0] = 1.0            # the bound parameters are read-only


# ---- a missing piece is a clear error -------------------------------------------------------
def test_a_plant_without_a_required_method_cannot_be_built():
    class Broken(Plant):     # no contains()
        name, dim = "broken", 1

        def param_array(self):
            return np.zeros(1)

        def model_param_array(self, **variant):
            return np.zeros(1)

        def initial_state(self, x0, xdot0):
            return np.zeros(2)

    with pytest.raises(TypeError, match="contains"):
        Broken()


def test_a_controller_without_a_kernel_cannot_be_built():
    class NoKernel(Controller):
        name = "no_kernel"
        param_array, initial_memory = ToyPD.param_array, ToyPD.initial_memory
        assistance, diag_names_for = ToyPD.assistance, ToyPD.diag_names_for

    with pytest.raises(TypeError, match="control"):
        NoKernel()


def test_a_task_without_start_cannot_be_built():
    class NoStart(Task):
        name, dim, duration_s = "no_start", 1, 1.0
        desired = staticmethod(toy_hold_desired)

        def param_array(self):
            return np.zeros(1)

    with pytest.raises(TypeError, match="start"):
        NoStart()


def test_a_misspelt_diag_role_is_an_error_not_a_silent_metric():
    class Misspelt(ToyPD):
        stiffness_diag = "stiffnes_n_per_m"

    with pytest.raises(ValueError, match="stiffnes_n_per_m"):
        AssistEnv(plant=SpringMass(), controller=Misspelt(), task=Hold(), patient="none")

    class WrongPatient(Patient):
        name = "wrong"
        force = staticmethod(toy_hold_desired)
        diag_names = ("power_w",)
        voluntary_power_diag = "voluntary_power"

        def reset(self, rng, plant, task):
            return np.zeros(1), np.zeros(0), {}

    with pytest.raises(ValueError, match="voluntary_power"):
        AssistEnv(plant=SpringMass(), controller=ToyPD(), task=Hold(), patient=WrongPatient())


def test_an_object_outside_the_contract_is_refused_clearly():
    class DuckPlant:
        name, dim = "duck", 1

    with pytest.raises(TypeError, match="rehab_envs.core.components.Plant"):
        AssistEnv(plant=DuckPlant(), controller=ToyPD(), task=Hold(), patient="none")


def test_a_kernel_of_the_returning_form_runs_behind_the_wrapper():
    """A task kernel ``desired(t, p) -> des`` (no out-parameter) gives the same episode."""
    class HoldReturning(Hold):
        desired = staticmethod(toy_hold_desired_returning)

    def run(task):
        plant = SpringMass()
        sim = Simulation(plant, ToyPD().bind(plant), make_patient("none"), task,
                         dt_s=DT_S, action_period_s=0.1)
        sim.reset(0)
        return np.concatenate([sim.run(100, np.array([0.5])).x[:, 0] for _ in range(3)])

    np.testing.assert_array_equal(run(HoldReturning()), run(Hold()))


def test_a_kernel_of_another_signature_is_a_clear_error():
    class WrongDeriv(SpringMass):
        kernels = SpringMass.kernels._replace(deriv=toy_deriv_two_args)

    with pytest.raises(ValueError, match=r"plant_deriv: kernel 'toy_deriv_two_args' takes 2 "
                                         r"arguments; the kernel ABI wants \(s, u, f_h, plant_p, sdot=None\)"):
        plant = WrongDeriv()
        Simulation(plant, ToyPD().bind(plant), make_patient("none"), Hold(), dt_s=DT_S,
                   action_period_s=0.1)
