"""The UHP behind the Plant API (see the package docstring)."""
from __future__ import annotations

import numpy as np

from rehab_envs.core.components import Plant, PlantKernels, resolve_params
from rehab_envs.plants.uhp.params import (amplification, CONTACT_FORCE_LIMIT_N,
                                          CONTACT_IMPEDANCE_LIMIT_N_PER_M, param_array,
                                          UHPParams, WORKSPACE_RADIUS_M)
from rehab_envs.plants.uhp.sea import spring_forces, spring_kinematics, transmission_point, _jtr
from rehab_envs.plants.uhp.pantograph import fourbar, joint_space_model, theta_of_q, _panto
from rehab_envs.plants.uhp.kernels import (mj_apply, mj_state, actuate, deriv, human_jacobian, measure, model,
                                           observe, regressor, theta)
from rehab_envs.plants.uhp.mjcf import uhp_mjcf


class UHP(Plant):
    """The Universal Haptic Pantograph (ARM mode) behind the Plant API (see module doc)."""

    name = "uhp"
    dim = 2
    n_state = 8
    n_u = 4
    n_sensor_noise = 4
    coord_names = ("x", "y")
    coord_unit = "m"
    force_unit = "N"
    contact_force_limit_n = CONTACT_FORCE_LIMIT_N
    safety_force_limit = CONTACT_FORCE_LIMIT_N   # read by AssistEnv's safety events
    impedance_limit_n_per_m = CONTACT_IMPEDANCE_LIMIT_N_PER_M
    workspace_radius_m = WORKSPACE_RADIUS_M
    kernels = PlantKernels(observe=observe, model=model, regressor=regressor, actuate=actuate,
                           deriv=deriv, measure=measure, human_jacobian=human_jacobian)

    def __init__(self, params: UHPParams | None = None, **overrides):
        self.params = resolve_params("UHP", UHPParams, params, overrides)
        self.human_capacity = np.full(2, self.params.hand_capacity_n)
        self._p = param_array(self.params)
        edge = WORKSPACE_RADIUS_M / self.params.amplification
        for q in ((0.0, 0.0), (0.0, edge), (0.0, -edge), (edge, 0.0)):
            al, ph = theta_of_q(q[0], q[1], self.params.l3_m)


            if not np.isfinite(fourbar(ph, self._p)[0]):
                raise ValueError(f"UHP: four-bar cannot close at d1={self.params.d1_m} m "
                                 "within the workspace")

    @property
    def actuator_dt_s(self) -> float:
        """The SEA loop's implicit friction step integrates over ``params.dt_s``."""
        return self.params.dt_s

    # -- Plant API --
    def param_array(self) -> np.ndarray:
        return self._p.copy()

    def model_param_array(self, mass_scale: float = 1.0, **variant) -> np.ndarray:
        self._check_variant(variant, "mass_scale")
        if not (np.isfinite(mass_scale) and mass_scale >= 0):
            raise ValueError(f"UHP.model_param_array: mass_scale must be >= 0, got {mass_scale}")
        return param_array(self.params, mass_scale=mass_scale)

    def theta(self, mass_scale: float = 1.0) -> np.ndarray:
        """Inertial parameters matching :func:`regressor` (model error via ``mass_scale``)."""
        return theta(self.params, mass_scale)

    def equilibrium_motor_angles(self, q, f_h=(0.0, 0.0)) -> np.ndarray:
        """Motor angles at which the springs hold the pantograph still at q = (x_Tr, y_Tr)
        against gravity and a constant patient force f_h (Newton on K_m)."""
        p = self._p
        s = np.zeros(8)
        s[2:4] = q
        k_a = amplification(p)
        _, _, Gq = joint_space_model(s, p)
        target = Gq + k_a * np.asarray(f_h, float)
        for _ in range(20):
            _, _, Q, _ = spring_forces(s, p)
            h = 1e-6
            Km = np.zeros((2, 2))
            for j in range(2):
                sp_ = s.copy()
                sp_[j] += h
                Km[:, j] = (spring_forces(sp_, p)[2] - Q) / h
            dq = np.linalg.solve(Km, target - Q)
            s[0:2] += dq
            if np.max(np.abs(dq)) < 1e-12:
                break
        return s[0:2].copy()

    def initial_state(self, x0, xdot0) -> np.ndarray:
        x0 = np.asarray(x0, float)
        xdot0 = np.asarray(xdot0, float)
        if x0.shape != (2,) or xdot0.shape != (2,) or not np.all(np.isfinite(np.r_[x0, xdot0])):
            raise ValueError(f"UHP.initial_state: x0, xdot0 must be finite 2-vectors, got {x0}, {xdot0}")
        if not self.contains(x0):
            raise ValueError(f"UHP: start {x0.tolist()} m is outside the ARM-mode workspace "
                             f"(disc of radius {WORKSPACE_RADIUS_M} m at P_Cn)")
        k_a = self.params.amplification
        s = np.zeros(8)
        s[2:4] = -x0 / k_a
        s[6:8] = -xdot0 / k_a
        s[0:2] = self.equilibrium_motor_angles(s[2:4])
        # motor rates that keep the spring extensions constant
        P = transmission_point(s[2], s[3], self._p)
        _, grad, _, _ = spring_kinematics(P, s[0:2], self._p)
        J = _jtr(s[2], s[3], self._p)
        r1 = self.params.r_p1_m
        s[4] = -(grad[0] @ J @ s[6:8]) / r1
        s[5] = -(grad[1] @ J @ s[6:8]) / r1
        return s

    def contains(self, x) -> bool:
        x = np.asarray(x, float)
        return bool(x.shape == (2,) and np.all(np.isfinite(x))
                    and np.hypot(x[0], x[1]) <= WORKSPACE_RADIUS_M)

    # -- MuJoCo backend --
    def mjcf(self, timestep_s: float = 0.0005) -> str:
        return uhp_mjcf(self.params, timestep_s)

    def _qpos_qvel(self, s):
        p = self._p
        l3 = self.params.l3_m
        al, ph = theta_of_q(s[2], s[3], l3)
        _, _, _, _, _, _, _, _, A, _, t0, t1, _ = _panto(s[2], s[3], s[6], s[7], p)
        phi2, phi3, dphi2, dphi3, _, _ = fourbar(ph, p)
        phi2_0, phi3_0 = fourbar(0.0, p)[:2]
        r1 = self.params.r_p1_m
        qpos = dict(alpha=al, phi1=ph, phi4=phi3 - ph - phi3_0, alpha5=al, phi2=phi2 - phi2_0,
                    slider1=r1 * s[0], slider2=r1 * s[1])
        qvel = dict(alpha=t0, phi1=t1, phi4=(dphi3 - 1.0) * t1, alpha5=t0, phi2=dphi2 * t1,
                    slider1=r1 * s[4], slider2=r1 * s[5])
        return qpos, qvel

    def mujoco_reset(self, model, data, s) -> None:
        import mujoco
        qpos, qvel = self._qpos_qvel(np.asarray(s, float))
        for name in qpos:
            jid = model.joint(name).id
            data.qpos[model.jnt_qposadr[jid]] = qpos[name]
            data.qvel[model.jnt_dofadr[jid]] = qvel[name]
        data.qfrc_applied[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)

    def mujoco_state(self, model, data) -> np.ndarray:
        import mujoco
        sid = model.site("tr").id
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jac, None, sid)
        v = jac @ data.qvel
        r1 = self.params.r_p1_m
        j1, j2 = model.joint("slider1").id, model.joint("slider2").id
        return np.array([data.qpos[model.jnt_qposadr[j1]] / r1, data.qpos[model.jnt_qposadr[j2]] / r1,
                         data.site_xpos[sid, 0], data.site_xpos[sid, 1],
                         data.qvel[model.jnt_dofadr[j1]] / r1, data.qvel[model.jnt_dofadr[j2]] / r1,
                         v[0], v[1]])

    def mujoco_apply(self, model, data, u, f_h) -> None:
        import mujoco
        r1 = self.params.r_p1_m
        data.ctrl[:2] = u[:2]
        data.qfrc_applied[:] = 0.0
        for j, name in enumerate(("slider1", "slider2")):
            data.qfrc_applied[model.jnt_dofadr[model.joint(name).id]] = -u[2 + j] / r1
        sid = model.site("cn").id
        f3 = np.array([f_h[0], f_h[1], 0.0])
        mujoco.mj_applyFT(model, data, f3, np.zeros(3), data.site_xpos[sid].copy(),
                          model.site_bodyid[sid], data.qfrc_applied)

    def mujoco_kernels(self):
        return mj_apply, mj_state

    def mujoco_ids(self, model) -> np.ndarray:
        """[cn site, its body, tr site, slider 1/2 qpos addresses, slider 1/2 dof addresses]."""
        cn, tr = model.site("cn").id, model.site("tr").id
        j1, j2 = model.joint("slider1").id, model.joint("slider2").id
        return np.array([cn, model.site_bodyid[cn], tr, model.jnt_qposadr[j1],
                         model.jnt_qposadr[j2], model.jnt_dofadr[j1], model.jnt_dofadr[j2]],
                        dtype=np.int64)
