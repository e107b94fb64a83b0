"""The UHP's kernels (ABI of :mod:`rehab_envs.core.kernel`): model, regressor, the SEA force
loop with implicit Coulomb friction (eq 19), forward dynamics and the sensor model."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.core.mj_loop import mj_point_force, mj_site_velocity
from rehab_envs.plants.uhp.params import (amplification, CONTACT_FORCE_LIMIT_N, UHPParams, _L,
                                          _P_BETA, _P_BM, _P_D1, _P_DT, _P_FC, _P_FCOMP, _P_G,
                                          _P_IM, _P_K, _P_LCM, _P_LOCKM, _P_LOCKP, _P_RP1,
                                          _P_TLIM, _P_TRAVEL, _P_WN, _P_ZETA)
from rehab_envs.plants.uhp.sea import (spring_forces, spring_kinematics, tensions,
                                       transmission_point, _jtr, _spring_geom)
from rehab_envs.plants.uhp.pantograph import (fourbar, gravity_q, joint_space_model, theta_of_q,
                                              _element_terms, _FD_H, _panto, _pantograph_accel)
from rehab_envs.plants.uhp.estimators import estimate_ftr, estimate_ptr, sensors


# ---- kernels (ABI of rehab_envs.core.kernel) ---------------------------------------------

@njit(cache=True)
def observe(s, p, x=None, xd=None):
    k = amplification(p)
    if x is None:
        x = np.empty(2)
    if xd is None:
        xd = np.empty(2)
    x[0], x[1] = -k * s[2], -k * s[3]
    xd[0], xd[1] = -k * s[6], -k * s[7]
    return x, xd


@njit(cache=True)
def model(s, p, x=None, xd=None, D=None, C=None, G=None):
    """Task-space pantograph model at P_Cn: D̂ = M_q/k_a², Ĉ = C_q/k_a², Ĝ = −G_q/k_a."""
    k = amplification(p)
    Mq, Cq, Gq = joint_space_model(s, p)
    x, xd = observe(s, p, x, xd)
    if D is None:
        D = np.empty((2, 2))
    if C is None:
        C = np.empty((2, 2))
    if G is None:
        G = np.empty(2)
    kk = k * k
    for i in range(2):
        for j in range(2):
            D[i, j] = Mq[i, j] / kk
            C[i, j] = Cq[i, j] / kk
        G[i] = -Gq[i] / k
    return x, xd, D, C, G


@njit(cache=True)
def _ab_columns(phi1, p):
    """Per inertial parameter j (element k: m_k, I1_k, I2_k, I3_k at 4k..4k+3): its unit
    contribution to a(φ1), b(φ1), Σ m w and Σ m w' (the model is linear in them)."""
    phi2, phi3, dphi2, dphi3, Hy, Hw = fourbar(phi1, p)
    l3, l4, l9 = _L(p, 3), _L(p, 4), _L(p, 9)
    d1 = p[_P_D1]
    s1, c1 = math.sin(phi1), math.cos(phi1)
    s2, c2, s3, c3 = math.sin(phi2), math.cos(phi2), math.sin(phi3), math.cos(phi3)
    A = np.zeros(20)
    B = np.zeros(20)
    MW = np.zeros(20)
    MDW = np.zeros(20)
    for k in range(5):
        w, dy, dw, cp, sp, dpsi, jy, jz = _element_terms(k, p[_P_LCM + k], c1, s1, c2, s2, c3, s3,
                                                         dphi2, dphi3, Hw, l3, l4, l9, d1)
        o = 4 * k
        A[o] = w * w
        B[o] = dy * dy + dw * dw
        MW[o] = w
        MDW[o] = dw
        B[o + 1] = dpsi * dpsi          # I1: about the normal of π
        A[o + jy] += cp * cp            # I_y (body y) term of a
        A[o + jz] += sp * sp            # I_z (body z) term of a
    return A, B, MW, MDW


@njit(cache=True)
def regressor(s, v, a, p, Y=None):
    """Y (2, 20) with ``Y @ theta = D̂ a + Ĉ(s, ẋ) v + Ĝ`` (task space at P_Cn).

    ``theta`` = (m_k, I1_k, I2_k, I3_k) for E1..E5 (:meth:`UHP.theta`): the pantograph model
    is linear in the element masses and principal moments. Coriolis columns use the same
    central differences in φ1 as :func:`_panto`.
    """
    k_a = amplification(p)
    l3 = _L(p, 3)
    al, ph = theta_of_q(s[2], s[3], l3)
    sa, ca, sp, cp = math.sin(al), math.cos(al), math.sin(ph), math.cos(ph)
    _, _, _, _, _, _, _, _, A, Ad, t0, t1, det = _panto(s[2], s[3], s[6], s[7], p)
    i00, i01, i10, i11 = A[3] / det, -A[1] / det, -A[2] / det, A[0] / det
    ua0, ua1 = i00 * a[0] + i01 * a[1], i10 * a[0] + i11 * a[1]
    uv0, uv1 = i00 * v[0] + i01 * v[1], i10 * v[0] + i11 * v[1]
    hv0, hv1 = Ad[0] * uv0 + Ad[1] * uv1, Ad[2] * uv0 + Ad[3] * uv1
    h0, h1 = i00 * hv0 + i01 * hv1, i10 * hv0 + i11 * hv1
    Ac, Bc, MW, MDW = _ab_columns(ph, p)
    Ap, Bp, _, _ = _ab_columns(ph + _FD_H, p)
    Am, Bm, _, _ = _ab_columns(ph - _FD_H, p)
    g = p[_P_G]
    if Y is None:
        Y = np.empty((2, 20))
    kk = k_a * k_a
    for j in range(20):
        da = (Ap[j] - Am[j]) / (2.0 * _FD_H)
        db = (Bp[j] - Bm[j]) / (2.0 * _FD_H)
        w0 = (Ac[j] * (ua0 - h0) + 0.5 * da * (t1 * uv0 + t0 * uv1)) / kk + g * MW[j] * sa / k_a
        w1 = (Bc[j] * (ua1 - h1) + (-0.5 * da * t0 * uv0 + 0.5 * db * t1 * uv1)) / kk \
            - g * MDW[j] * ca / k_a
        Y[0, j] = i00 * w0 + i10 * w1        # A⁻ᵀ w
        Y[1, j] = i01 * w0 + i11 * w1
    return Y


def theta(params: "UHPParams", mass_scale: float = 1.0) -> np.ndarray:
    """The 20 inertial parameters of :func:`regressor`: (m, I1, I2, I3) of E1..E5."""
    out = []
    for m, I in zip(params.mass_kg, params.inertia_kgm2):
        out += [m, *I]
    return np.asarray(out, float) * mass_scale


@njit(cache=True)
def _motor_friction(j, w, p):
    return p[_P_FC + j] * math.tanh(p[_P_BETA + j] * w)


@njit(cache=True)
def _implicit_friction(j, w0, tau_net, p):
    """Friction torque of the backward-Euler motor step: root of the monotone
    ``g(ω) = ω − ω_free + (dt/I) F_c tanh(β ω)`` by Newton safeguarded with bisection."""
    I, dt, Fc, beta = p[_P_IM + j], p[_P_DT], p[_P_FC + j], p[_P_BETA + j]
    c = dt / I * Fc
    w_free = w0 + dt / I * tau_net
    if c == 0.0:
        return 0.0
    lo = w_free - c - 1e-12
    hi = w_free + c + 1e-12
    w = min(max(0.0, lo), hi)
    for _ in range(100):
        th = math.tanh(beta * w)
        g = w - w_free + c * th
        if g > 0.0:
            hi = w
        else:
            lo = w
        step = g / (1.0 + c * beta * (1.0 - th * th))
        w_new = w - step
        if not (lo < w_new < hi):
            w_new = 0.5 * (lo + hi)
        if abs(w_new - w) < 1e-13:
            w = w_new
            break
        w = w_new
    return Fc * math.tanh(beta * w)


@njit(cache=True)
def sea_loop(s, F_cmd, p):
    """Inner SEA force loop: motor torques (2) realising contact force F_cmd, and q_m,d (2)."""
    k_a = amplification(p)
    r1 = p[_P_RP1]
    kk = p[_P_K]
    P = transmission_point(s[2], s[3], p)
    n, grad, _, _ = spring_kinematics(P, s[0:2], p)
    T = tensions(n, p)
    J = _jtr(s[2], s[3], p)
    gq = np.zeros((4, 2))        # ∇_q n_i = J_Trᵀ ∇_P n_i
    for i in range(4):
        for c in range(2):
            gq[i, c] = grad[i, 0] * J[0, c] + grad[i, 1] * J[1, c] + grad[i, 2] * J[2, c]
    Q = np.zeros(2)
    tau_s = np.zeros(2)
    Km = np.zeros((2, 2))        # ∂Q/∂q_m (all springs treated taut)
    Kq = np.zeros((2, 2))        # ∂Q/∂q without the pretension T·∂²n/∂q² term (≈ 12 %; the PD absorbs it)
    for i in range(4):
        _, _, _, _, _, j, sig, _ = _spring_geom(i, p)
        tau_s[j] += T[i] * sig * r1
        for c in range(2):
            Q[c] -= T[i] * gq[i, c]
            Km[c, j] -= kk * sig * r1 * gq[i, c]
            for e in range(2):
                Kq[c, e] -= kk * gq[i, c] * gq[i, e]
    Qd0, Qd1 = -k_a * F_cmd[0] - Q[0], -k_a * F_cmd[1] - Q[1]
    det = Km[0, 0] * Km[1, 1] - Km[0, 1] * Km[1, 0]
    dq0 = (Km[1, 1] * Qd0 - Km[0, 1] * Qd1) / det
    dq1 = (-Km[1, 0] * Qd0 + Km[0, 0] * Qd1) / det
    dq = np.empty(2)
    dq[0], dq[1] = dq0, dq1
    # keep the desired extensions within the ±travel of every spring on that motor
    trav = p[_P_TRAVEL]
    for j in range(2):
        lo, hi = -1e9, 1e9
        for i in range(4):
            _, _, _, _, _, jj, sig, _ = _spring_geom(i, p)
            if jj != j:
                continue
            b1 = (-trav - n[i]) / (sig * r1)
            b2 = (trav - n[i]) / (sig * r1)
            lo = max(lo, min(b1, b2))
            hi = min(hi, max(b1, b2))
        if lo > hi:
            dq[j] = 0.5 * (lo + hi)
        else:
            dq[j] = min(max(dq[j], lo), hi)
    # velocity feed-forward: keep Q constant while P_Tr moves, q̇_m,d = −K_m⁻¹ K_q q̇
    v0 = Kq[0, 0] * s[6] + Kq[0, 1] * s[7]
    v1 = Kq[1, 0] * s[6] + Kq[1, 1] * s[7]
    qdd0 = -(Km[1, 1] * v0 - Km[0, 1] * v1) / det
    qdd1 = -(-Km[1, 0] * v0 + Km[0, 0] * v1) / det
    wn, zeta = p[_P_WN], p[_P_ZETA]
    tau = np.empty(2)
    qdes = np.empty(2)
    lim = p[_P_TLIM]
    for j in range(2):
        vd = qdd0 if j == 0 else qdd1
        e = dq[j]
        ed = vd - s[4 + j]
        I = p[_P_IM + j]
        vref = vd + wn * e
        t = (tau_s[j] + p[_P_BM + j] * s[4 + j]
             + p[_P_FCOMP] * _motor_friction(j, vref, p)
             + I * (wn * wn * e + 2.0 * zeta * wn * ed))
        tau[j] = min(max(t, -lim), lim)
        qdes[j] = s[j] + e
    return tau, qdes, Q, tau_s


@njit(cache=True)
def limit_contact_force(F_cmd):
    """F_cmd scaled down (direction kept) to at most the paper's safe 60 N."""
    fn = np.sqrt(F_cmd[0] * F_cmd[0] + F_cmd[1] * F_cmd[1])
    if fn > CONTACT_FORCE_LIMIT_N:
        return F_cmd * (CONTACT_FORCE_LIMIT_N / fn)
    return F_cmd.copy()


@njit(cache=True)
def actuate(s, F_cmd, p, u=None, F_eff=None):
    """``u = [τ_m1, τ_m2, τ_f1, τ_f2]``: SEA-loop motor torques (saturated) and this step's
    implicit Coulomb friction torques; ``F_eff`` = the springs' present force at P_Cn.

    The commanded contact force is limited to the paper's safe ±60 N (by magnitude, keeping
    its direction) before the SEA loop: the limit is enforced, and AssistEnv reports each
    step the controller asked for more as a safety event.
    """
    tau, _, Q, tau_s = sea_loop(s, limit_contact_force(F_cmd), p)
    if u is None:
        u = np.empty(4)
    if F_eff is None:
        F_eff = np.empty(2)
    u[0], u[1] = tau[0], tau[1]
    for j in range(2):
        tau_net = tau[j] - tau_s[j] - p[_P_BM + j] * s[4 + j]
        u[2 + j] = _implicit_friction(j, s[4 + j], tau_net, p)
    k_a = amplification(p)
    F_eff[0], F_eff[1] = -Q[0] / k_a, -Q[1] / k_a
    return u, F_eff


@njit(cache=True)
def motor_hold(s, qm_des, p):
    """u holding/tracking motor angles qm_des by a stiff PD (the paper's tests drive the motors
    along sinusoids); friction solved implicitly as in :func:`actuate`."""
    _, _, _, tau_s = spring_forces(s, p)
    wn, zeta = p[_P_WN], p[_P_ZETA]
    u = np.empty(4)
    lim = p[_P_TLIM]
    for j in range(2):
        I = p[_P_IM + j]
        e = qm_des[j] - s[j]
        vref = wn * e
        t = (tau_s[j] + p[_P_FCOMP] * _motor_friction(j, vref, p)
             + I * (wn * wn * e - 2.0 * zeta * wn * s[4 + j]))
        u[j] = min(max(t, -lim), lim)
    for j in range(2):
        u[2 + j] = _implicit_friction(j, s[4 + j], u[j] - tau_s[j] - p[_P_BM + j] * s[4 + j], p)
    return u


@njit(cache=True)
def deriv(s, u, f_h, p, out=None):
    """ṡ: motors by eq 19 (friction torque held from ``u[2:4]``), pantograph by Lagrange
    with the springs' and the patient's generalized forces (F_E = −J_xᵀ F_Cn, eq 54)."""
    n, T, Q, tau_s = spring_forces(s, p)
    if out is None:
        out = np.empty(8)
    for j in range(4):
        out[j] = s[4 + j]
    k_a = amplification(p)
    if p[_P_LOCKM] > 0.5:
        out[0], out[1], out[4], out[5] = 0.0, 0.0, 0.0, 0.0
    else:
        for j in range(2):
            out[4 + j] = (u[j] - u[2 + j] - p[_P_BM + j] * s[4 + j] - tau_s[j]) / p[_P_IM + j]
    if p[_P_LOCKP] > 0.5:
        out[2], out[3], out[6], out[7] = 0.0, 0.0, 0.0, 0.0
    else:
        Qt = np.empty(2)
        Qt[0] = Q[0] - k_a * f_h[0]
        Qt[1] = Q[1] - k_a * f_h[1]
        acc = _pantograph_accel(s, Qt, p)
        out[6], out[7] = acc[0], acc[1]
    return out


@njit(cache=True)
def human_jacobian(s, p, J=None):
    """Identity: the patient acts at the contact point (an end-point plant)."""
    if J is None:
        J = np.empty((2, 2))
    J[0, 0], J[0, 1], J[1, 0], J[1, 1] = 1.0, 0.0, 0.0, 1.0
    return J


@njit(cache=True)
def measure(s, f_h, p, noise, out=None):
    """Estimated patient force at P_Cn from the prototype's sensors (quasi-static eq 52)."""
    qm, nA, nB = sensors(s, p, noise)
    P = estimate_ptr(qm, nA, nB, p)
    F = estimate_ftr(P, qm, nA, nB, p)
    J = _jtr(P[0], P[1], p)
    Gq = gravity_q(P[0], P[1], p)
    k_a = amplification(p)
    if out is None:
        out = np.empty(2)
    for c in range(2):
        Qc = F[0] * J[0, c] + F[1] * J[1, c] + F[2] * J[2, c]
        out[c] = (Qc - Gq[c]) / k_a
    return out


# ---- UHP.mujoco_apply / mujoco_state as kernels of the compiled MuJoCo loop (core/mj_loop.py)

@njit(cache=True)
def mj_apply(fns, mp, dp, mj, u, f_h, p):
    """Pantograph motor torques u[:2], the SEA spring forces u[2:4] on the sliders (as joint
    forces −u/r_p1), the patient's force at site ``cn``."""
    ctrl, qfrc, ids = mj[2], mj[3], mj[5]
    r1 = p[_P_RP1]
    ctrl[0] = u[0]
    ctrl[1] = u[1]
    qfrc[:] = 0.0
    qfrc[ids[5]] = -u[2] / r1
    qfrc[ids[6]] = -u[3] / r1
    mj_point_force(fns, mp, dp, mj, f_h, ids[0], ids[1])


@njit(cache=True)
def mj_state(fns, mp, dp, mj, p):
    """s = (motor angles from the sliders, transmission point tr, their rates)."""
    qpos, qvel, xpos, ids = mj[0], mj[1], mj[4], mj[5]
    r1 = p[_P_RP1]
    tr = ids[2]
    v = mj_site_velocity(fns, mp, dp, mj, tr)
    return np.array([qpos[ids[3]] / r1, qpos[ids[4]] / r1, xpos[tr, 0], xpos[tr, 1],
                     qvel[ids[5]] / r1, qvel[ids[6]] / r1, v[0], v[1]])
