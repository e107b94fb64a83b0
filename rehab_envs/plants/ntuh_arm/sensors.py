"""NTUH-ARM human torque measurement (eqs 2-5): the two F/T sensors' wrenches synthesised
from the interaction torque, and the paper's path from the wrenches back to joint torques."""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.linalg import solve
from rehab_envs.core.shared_kernels import cross3 as _cross
from rehab_envs.plants.ntuh_arm.dynamics import gravity_torque
from rehab_envs.plants.ntuh_arm.kinematics import frames, _point_jacobian
from rehab_envs.plants.ntuh_arm.params import P_CUFF, P_SHARE


@njit(cache=True)
def _min_norm_wrench(J, tau):
    """Minimum-norm w (6) with ``Jᵀ w = tau`` on the columns where tau is required."""
    JtJ = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(6):
                acc += J[k, i] * J[k, j]
            JtJ[i, j] = acc
    y = solve(JtJ, tau)
    w = np.zeros(6)
    for k in range(6):
        acc = 0.0
        for i in range(4):
            acc += J[k, i] * y[i]
        w[k] = acc
    return w


@njit(cache=True)
def sensor_frames(q, p):
    """Origins and rotations of {su} (cuff on the upper arm) and {sg} (gripper at wrist).

    {su} has the upper-arm body's orientation at ``cuff_position`` along the humerus;
    {sg} is the wrist frame {4}.
    """
    O, R, RB = frames(q, p)
    return _sensor_frames(O, R, RB, p)


@njit(cache=True)
def _sensor_frames(O, R, RB, p):
    o_su = O[2] + p[P_CUFF] * R[2, :, 2]
    return o_su, RB[2].copy(), O[4].copy(), R[4].copy()


@njit(cache=True)
def sensor_wrenches(q, tau_int, p):
    """Physical sensor readings [f_su, n_su, f_sg, n_sg] (in sensor frames) for an
    interaction torque ``tau_int`` the arm exerts on the robot (see module docstring)."""
    O, R, RB = frames(q, p)
    return _sensor_wrenches(O, R, RB, tau_int, p)


@njit(cache=True)
def _sensor_wrenches(O, R, RB, tau_int, p):
    """:func:`sensor_wrenches` at the frames ``frames(q, p)`` (the loop computes them once)."""
    o_su, R_su, o_sg, R_sg = _sensor_frames(O, R, RB, p)
    share = p[P_SHARE]
    tg = np.empty(4)
    tc = np.zeros(4)
    for i in range(3):
        tg[i] = share * tau_int[i]
        tc[i] = (1.0 - share) * tau_int[i]
    tg[3] = tau_int[3]
    Jg = _point_jacobian(O, R, o_sg, 4)
    Jc = _point_jacobian(O, R, o_su, 4)   # elbow column kept: forces zero moment about it
    wg = _min_norm_wrench(Jg, tg)
    wc = _min_norm_wrench(Jc, tc)
    out = np.zeros(12)
    for i in range(3):
        for k in range(3):
            out[i] += R_su[k, i] * wc[k]
            out[3 + i] += R_su[k, i] * wc[3 + k]
            out[6 + i] += R_sg[k, i] * wg[k]
            out[9 + i] += R_sg[k, i] * wg[3 + k]
    return out


@njit(cache=True)
def _ft_transform(R, P, f, n):
    """Force–moment transformation (eqs 2-3): ``[R f; P × R f + R n]``."""
    Rf = np.zeros(3)
    Rn = np.zeros(3)
    for i in range(3):
        for k in range(3):
            Rf[i] += R[i, k] * f[k]
            Rn[i] += R[i, k] * n[k]
    m = _cross(P, Rf) + Rn
    return Rf, m


@njit(cache=True)
def torque_from_sensors(q, w, p):
    """Eqs 2–5: joint torques from the two sensor wrenches ``w`` (12, sensor frames)."""
    O, R, RB = frames(q, p)
    return _torque_from_sensors(O, R, RB, w, p)


@njit(cache=True)
def _torque_from_sensors(O, R, RB, w, p):
    """:func:`torque_from_sensors` at the frames ``frames(q, p)``."""
    o_su, R_su, o_sg, R_sg = _sensor_frames(O, R, RB, p)
    R2, o2 = R[2], O[2]
    R4, o4 = R[4], O[4]
    # eq 2: {su} -> {2}; ²R_su = R2ᵀ R_su, ²P_su = R2ᵀ (o_su − o2)
    R2su = np.zeros((3, 3))
    P2su = np.zeros(3)
    R42 = np.zeros((3, 3))
    P42 = np.zeros(3)
    R4sg = np.zeros((3, 3))
    P4sg = np.zeros(3)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                R2su[i, j] += R2[k, i] * R_su[k, j]
                R42[i, j] += R4[k, i] * R2[k, j]
                R4sg[i, j] += R4[k, i] * R_sg[k, j]
            P2su[i] += R2[j, i] * (o_su[j] - o2[j])
            P42[i] += R4[j, i] * (o2[j] - o4[j])
            P4sg[i] += R4[j, i] * (o_sg[j] - o4[j])
    f2, n2 = _ft_transform(R2su, P2su, w[0:3], w[3:6])
    f4u, n4u = _ft_transform(R42, P42, f2, n2)          # eq 3
    f4g, n4g = _ft_transform(R4sg, P4sg, w[6:9], w[9:12])
    wt = np.empty(6)                                     # eq 4
    wt[0:3] = f4u + f4g
    wt[3:6] = n4u + n4g
    # eq 5: ⁴J₄ = blockdiag(R4ᵀ, R4ᵀ) J (wrist Jacobian in frame {4})
    J = _point_jacobian(O, R, o4, 4)
    tau = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for k in range(3):
            jv = R4[0, k] * J[0, i] + R4[1, k] * J[1, i] + R4[2, k] * J[2, i]
            jw = R4[0, k] * J[3, i] + R4[1, k] * J[4, i] + R4[2, k] * J[5, i]
            acc += jv * wt[k] + jw * wt[3 + k]
        tau[i] = acc
    return tau


@njit(cache=True)
def interaction_torque(s, f_h, p):
    """τ_int = τ_m − G_h(θ): what the arm exerts on the robot (eq 7's assumption)."""
    return f_h - gravity_torque(s[:4], p)


def cuff_elbow_error(q, wrench_su, p) -> float:
    """Elbow torque that eqs 3–5 assign to an upper-arm cuff wrench (physically 0)."""
    w = np.zeros(12)
    w[:6] = wrench_su
    return float(torque_from_sensors(np.asarray(q, float), w, p)[3])
