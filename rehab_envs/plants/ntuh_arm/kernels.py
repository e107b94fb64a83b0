"""The NTUH-ARM's kernels (ABI of :mod:`rehab_envs.core.kernel`): observe, the model
(eq 6), actuation through the eq 1 mapping, forward dynamics, the sensor model, and the
two kernels of the compiled MuJoCo loop."""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.linalg import solve, solve_into
from rehab_envs.plants.ntuh_arm.dynamics import (_gravity_torque, arm_dynamics, friction,
                                                 limit_torque, mass_matrix_and_bias,
                                                 mass_matrix_and_derivs)
from rehab_envs.plants.ntuh_arm.kinematics import frames
from rehab_envs.plants.ntuh_arm.kinematics import robot_to_human_torque
from rehab_envs.plants.ntuh_arm.params import (P_BIAS, P_BL, P_FRIC_IN_G, P_G, P_HC, P_HI, P_HV,
                                               P_KL, P_LO, P_NF, P_NT, P_RC, P_RJ, P_RV,
                                               P_TL, P_VC)
from rehab_envs.plants.ntuh_arm.sensors import _sensor_wrenches, _torque_from_sensors


# ---- kernels (ABI of rehab_envs.core.kernel) ---------------------------------------------

@njit(cache=True)
def observe(s, p, x=None, xd=None):
    if x is None:
        x = np.empty(4)
    if xd is None:
        xd = np.empty(4)
    for i in range(4):
        x[i] = s[i]
        xd[i] = s[4 + i]
    return x, xd


@njit(cache=True)
def model(s, p, x=None, xd=None, D=None, C=None, G=None):
    """``D = M_h + J_r``, C, ``G = G_h`` (+ friction if the variant asks for it)."""
    q = s[:4]
    qd = s[4:8]
    M, Ca, Ga = arm_dynamics(q, qd, p)
    for i in range(4):
        M[i, i] += p[P_RJ + i]
    if p[P_FRIC_IN_G] > 0.5:
        Ga = Ga + friction(qd, p)
    if D is None:
        D = M
    else:
        D[:] = M
    if C is None:
        C = Ca
    else:
        C[:] = Ca
    if G is None:
        G = Ga
    else:
        G[:] = Ga
    x, xd = observe(s, p, x, xd)
    return x, xd, D, C, G


@njit(cache=True)
def regressor(s, v, a, p, Y=None):
    """No linear-in-parameters regressor is provided for this plant: shape (4, 0)."""
    return np.zeros((4, 0)) if Y is None else Y


@njit(cache=True)
def actuate(s, F_cmd, p, u=None, tau=None):
    """Human-joint torques saturated per joint, and robot efforts ``u = Aᵀ τ_h`` (7)."""
    if tau is None:
        tau = np.empty(4)
    if u is None:
        u = np.empty(7)
    for i in range(4):
        lim = p[P_TL + i]
        tau[i] = min(max(F_cmd[i], -lim), lim)
    u[0] = 0.0
    u[1] = tau[0]
    u[2] = tau[0]
    u[3] = tau[0]
    u[4] = -tau[1]
    u[5] = tau[2]
    u[6] = -tau[3]
    return u, tau


@njit(cache=True)
def deriv(s, u, f_h, p, out=None):
    """ṡ: ``(M_h + J_r) θ̈ = τ_robot + f_h − C θ̇ − G_h − F − τ_lim``.

    C θ̇ + G_h by Newton–Euler's velocity products (:func:`mass_matrix_and_bias`), not the
    partials ∂M/∂q_k; equal to :func:`deriv_reference` to rounding (tested)."""
    if out is None:
        out = np.empty(8)
    M = np.empty((4, 4))
    h = mass_matrix_and_bias(s[:4], s[4:8], p, M)
    vc = p[P_VC]
    tr = ((u[1] + u[2] + u[3]) / 3.0, -u[4], u[5], -u[6])      # robot_to_human_torque
    for i in range(4):
        qi, qdi = s[i], s[4 + i]
        M[i, i] += p[P_RJ + i]
        fr = ((p[P_HV + i] + p[P_RV + i]) * qdi
              + (p[P_HC + i] + p[P_RC + i]) * np.tanh(qdi / vc))
        lo, hi = p[P_LO + i], p[P_HI + i]
        lim = 0.0
        if qi > hi:
            lim = p[P_KL] * (qi - hi) + p[P_BL] * qdi
        elif qi < lo:
            lim = p[P_KL] * (qi - lo) + p[P_BL] * qdi
        out[4 + i] = tr[i] + f_h[i] - h[i] - fr - lim
    qdd = out[4:8]
    solve_into(M, qdd, qdd, True)
    for i in range(4):
        out[i] = s[4 + i]
    return out


@njit(cache=True)
def deriv_reference(s, u, f_h, p, out=None):
    """:func:`deriv` as the Christoffel contraction of the 64 partials ∂M/∂q_k (the
    readable form, kept as the test oracle of the fast one)."""
    q = s[:4]
    qd = s[4:8]
    M, dM, Jv, mass = mass_matrix_and_derivs(q, p, True)
    fr = friction(qd, p)
    lim = limit_torque(q, qd, p)
    tr = robot_to_human_torque(u)
    rhs = np.empty(4)
    g = p[P_G]
    for i in range(4):
        M[i, i] += p[P_RJ + i]
        # C θ̇ = Σ_k θ̇_k (∂_k M) θ̇ − ½ [θ̇ᵀ (∂_i M) θ̇]_i  (the Christoffel form, contracted)
        cq = 0.0
        for j in range(4):
            for k in range(4):
                cq += (dM[k, i, j] - 0.5 * dM[i, j, k]) * qd[j] * qd[k]
        Gi = g * (mass[0] * Jv[0, 2, i] + mass[1] * Jv[1, 2, i])
        rhs[i] = tr[i] + f_h[i] - Gi - fr[i] - lim[i] - cq
    qdd = solve(M, rhs)
    if out is None:
        out = np.empty(8)
    for i in range(4):
        out[i] = qd[i]
        out[4 + i] = qdd[i]
    return out


@njit(cache=True)
def human_jacobian(s, p, J=None):
    """Identity: the interaction coordinates are the patient's own joints."""
    if J is None:
        J = np.empty((4, 4))
    J[:] = 0.0
    for i in range(4):
        J[i, i] = 1.0
    return J


@njit(cache=True)
def measure(s, f_h, p, noise, f_meas=None):
    """The measured human torque (eqs 2–5) with bias and ``noise`` (12 standard normals).

    The frames are computed once for the gravity torque, the wrench synthesis and the
    reconstruction (the same operations as :func:`interaction_torque`,
    :func:`sensor_wrenches` and :func:`torque_from_sensors`, each of which computes them)."""
    if f_meas is None:
        f_meas = np.empty(4)
    O, R, RB = frames(s[:4], p)
    for i in range(4):
        f_meas[i] = 0.0
    _gravity_torque(O, R, RB, p, f_meas)
    for i in range(4):
        f_meas[i] = f_h[i] - f_meas[i]           # τ_int = τ_m − G_h (interaction_torque)
    exact = p[P_NF] == 0.0 and p[P_NT] == 0.0
    for k in range(12):
        exact = exact and p[P_BIAS + k] == 0.0
    if exact:
        # ideal sensors: eqs 2-5 return τ_int exactly (round trip tested to 1e-10), so the
        # 1 kHz loop skips the wrench synthesis (about 8 µs per step)
        return f_meas
    w = _sensor_wrenches(O, R, RB, f_meas, p)
    for k in range(12):
        std = p[P_NF] if (k % 6) < 3 else p[P_NT]
        w[k] += p[P_BIAS + k] + std * noise[k]
    tau = _torque_from_sensors(O, R, RB, w, p)
    for i in range(4):
        f_meas[i] = tau[i]
    return f_meas


# ---- the MuJoCo methods as kernels of the compiled loop (core/mj_loop.py) ----------------

@njit(cache=True)
def mj_apply(fns, mp, dp, mj, u, f_h, p):
    """:meth:`NTUHArm.mujoco_apply`: robot + patient torque − Coulomb friction − ROM limits."""
    q = mj[0][:4].copy()
    qd = mj[1][:4].copy()
    coul = (p[P_HC:P_HC + 4] + p[P_RC:P_RC + 4]) * np.tanh(qd / p[P_VC])
    tau = robot_to_human_torque(u) + f_h - coul - limit_torque(q, qd, p)
    qfrc = mj[3]
    for i in range(4):
        qfrc[i] = tau[i]


@njit(cache=True)
def mj_state(fns, mp, dp, mj, p):
    """:meth:`NTUHArm.mujoco_state`: s = (q, q̇)."""
    qpos, qvel = mj[0], mj[1]
    s = np.empty(8)
    for i in range(4):
        s[i] = qpos[i]
        s[4 + i] = qvel[i]
    return s
