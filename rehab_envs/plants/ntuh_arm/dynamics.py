"""NTUH-ARM dynamics (eqs 6-10): the arm's inertia matrix with its analytic partials, C
from the Christoffel symbols, gravity, joint friction and the range-of-motion limits."""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.plants.ntuh_arm.kinematics import frames, _coms, _cr
from rehab_envs.plants.ntuh_arm.params import (P_BL, P_FA, P_G, P_HC, P_HI, P_HV, P_KL, P_LO,
                                               P_RC, P_RV, P_UA, P_VC)


@njit(cache=True)
def mass_matrix_and_derivs(q, p, want_derivs):
    """Arm inertia matrix M_h (4×4), its partials dM[k] = ∂M/∂q_k, and the COM Jacobians.

    ``M = Σ_l m_l J_vlᵀ J_vl + J_ωlᵀ I_l J_ωl`` over the upper arm (link 3) and forearm
    (link 4); the partials use ``∂z_i/∂q_k = z_k × z_i`` (k < i), the corresponding rules
    for the COM lever arms, and ``∂I_l/∂q_k = [z_k]× I_l − I_l [z_k]×``.
    """
    O, R, RB = frames(q, p)
    com = _coms(O, R, RB, p)
    M = np.zeros((4, 4))
    dM = np.zeros((4, 4, 4))
    Jv = np.zeros((2, 3, 4))
    Jw = np.zeros((3, 4))
    dJv = np.zeros((3, 4))
    dJw = np.zeros((3, 4))
    I = np.zeros((3, 3))
    dI = np.zeros((3, 3))
    IJ = np.zeros((3, 4))
    dIJ = np.zeros((3, 4))
    mass = np.empty(2)
    mass[0], mass[1] = p[P_UA], p[P_FA]
    for l in range(2):
        nl = 3 + l
        m = mass[l]
        # world inertia: body RB[2] (upper arm, axis = local z) or RB[3] (forearm, local x)
        if l == 0:
            i0, i1, i2 = p[P_UA + 2], p[P_UA + 2], p[P_UA + 3]
        else:
            i0, i1, i2 = p[P_FA + 3], p[P_FA + 2], p[P_FA + 2]
        for a in range(3):
            for b in range(3):
                I[a, b] = (RB[2 + l, a, 0] * i0 * RB[2 + l, b, 0]
                           + RB[2 + l, a, 1] * i1 * RB[2 + l, b, 1]
                           + RB[2 + l, a, 2] * i2 * RB[2 + l, b, 2])
        Jw[:, :] = 0.0
        cx, cy, cz = com[l, 0], com[l, 1], com[l, 2]
        for i in range(nl):
            zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
            vx, vy, vz = _cr(zx, zy, zz, cx - O[i, 0], cy - O[i, 1], cz - O[i, 2])
            Jv[l, 0, i], Jv[l, 1, i], Jv[l, 2, i] = vx, vy, vz
            Jw[0, i], Jw[1, i], Jw[2, i] = zx, zy, zz
        # IJ = I Jw (3 x nl), so each entry below is a 3-term dot product
        for k in range(3):
            for i in range(nl):
                IJ[k, i] = I[k, 0] * Jw[0, i] + I[k, 1] * Jw[1, i] + I[k, 2] * Jw[2, i]
        for i in range(nl):
            for j in range(nl):
                acc = 0.0
                for k in range(3):
                    acc += m * Jv[l, k, i] * Jv[l, k, j] + Jw[k, i] * IJ[k, j]
                M[i, j] += acc
        if not want_derivs:
            continue
        for kq in range(nl):
            kx, ky, kz = R[kq, 0, 2], R[kq, 1, 2], R[kq, 2, 2]
            dJv[:, :] = 0.0
            dJw[:, :] = 0.0
            for i in range(nl):
                zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
                if kq < i:
                    vx, vy, vz = Jv[l, 0, i], Jv[l, 1, i], Jv[l, 2, i]
                    dJv[0, i], dJv[1, i], dJv[2, i] = _cr(kx, ky, kz, vx, vy, vz)
                    dJw[0, i], dJw[1, i], dJw[2, i] = _cr(kx, ky, kz, zx, zy, zz)
                else:
                    rx, ry, rz = _cr(kx, ky, kz, cx - O[kq, 0], cy - O[kq, 1], cz - O[kq, 2])
                    dJv[0, i], dJv[1, i], dJv[2, i] = _cr(zx, zy, zz, rx, ry, rz)
            # dI = S I − I S, S = [k]×:  (S I)[:, b] = k × I[:, b];  (I S)[a, :] = −k × I[a, :]
            for b in range(3):
                ux, uy, uz = _cr(kx, ky, kz, I[0, b], I[1, b], I[2, b])
                dI[0, b], dI[1, b], dI[2, b] = ux, uy, uz
            for a in range(3):
                ux, uy, uz = _cr(kx, ky, kz, I[a, 0], I[a, 1], I[a, 2])
                dI[a, 0] += ux
                dI[a, 1] += uy
                dI[a, 2] += uz
            for k in range(3):
                for i in range(nl):
                    dIJ[k, i] = dI[k, 0] * Jw[0, i] + dI[k, 1] * Jw[1, i] + dI[k, 2] * Jw[2, i]
            for i in range(nl):
                for j in range(i, nl):
                    acc = 0.0
                    for k in range(3):
                        acc += (m * (dJv[k, i] * Jv[l, k, j] + Jv[l, k, i] * dJv[k, j])
                                + dJw[k, i] * IJ[k, j] + Jw[k, i] * dIJ[k, j]
                                + IJ[k, i] * dJw[k, j])
                    dM[kq, i, j] += acc
                    if j != i:
                        dM[kq, j, i] += acc
    return M, dM, Jv, mass


@njit(cache=True)
def gravity_torque(q, p):
    """G_h(θ) = Σ_l m_l g J_vl[z, :] (without the inertia computations)."""
    O, R, RB = frames(q, p)
    return _gravity_torque(O, R, RB, p, np.zeros(4))


@njit(cache=True)
def _gravity_torque(O, R, RB, p, G):
    """:func:`gravity_torque` at the frames ``frames(q, p)``, added into ``G``."""
    com = _coms(O, R, RB, p)
    g = p[P_G]
    for l in range(2):
        m = p[P_UA] if l == 0 else p[P_FA]
        for i in range(3 + l):
            # z-component of z_i × (c − o_i)
            vz = R[i, 0, 2] * (com[l, 1] - O[i, 1]) - R[i, 1, 2] * (com[l, 0] - O[i, 0])
            G[i] += m * g * vz
    return G


@njit(cache=True)
def arm_dynamics(q, qd, p):
    """(M_h, C, G_h) of the arm alone (eq 6 without friction); C from Christoffel symbols."""
    M, dM, Jv, mass = mass_matrix_and_derivs(q, p, True)
    C = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += 0.5 * (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * qd[k]
            C[i, j] = acc
    G = np.zeros(4)
    g = p[P_G]
    for l in range(2):
        for i in range(4):
            G[i] += mass[l] * g * Jv[l, 2, i]
    return M, C, G


@njit(cache=True)
def friction(qd, p):
    """Human + reflected robot joint friction ``b θ̇ + F_c tanh(θ̇/v_c)`` (4)."""
    out = np.empty(4)
    vc = p[P_VC]
    for i in range(4):
        out[i] = ((p[P_HV + i] + p[P_RV + i]) * qd[i]
                  + (p[P_HC + i] + p[P_RC + i]) * np.tanh(qd[i] / vc))
    return out


@njit(cache=True)
def limit_torque(q, qd, p):
    """Resisting torque of the range-of-motion limits (one-sided spring–damper)."""
    out = np.zeros(4)
    for i in range(4):
        lo, hi = p[P_LO + i], p[P_HI + i]
        if q[i] > hi:
            out[i] = p[P_KL] * (q[i] - hi) + p[P_BL] * qd[i]
        elif q[i] < lo:
            out[i] = p[P_KL] * (q[i] - lo) + p[P_BL] * qd[i]
    return out


@njit(cache=True)
def mass_matrix_and_bias(q, qd, p, M):
    """M_h into ``M`` (4×4) and the bias ``h = C(q, q̇) q̇ + G_h(q)`` as a 4-tuple, without
    the partials ∂M/∂q_k: Newton–Euler's velocity products on each link,

        h = Σ_l J_vlᵀ m_l (J̇_vl q̇ + g e_z) + J_ωlᵀ (I_l J̇_ωl q̇ + ω_l × I_l ω_l),

    with ``J̇_ω q̇ = Σ_i q̇_i ż_i``, ``ż_i = ω⁽ⁱ⁾ × z_i`` (ω⁽ⁱ⁾ = Σ_{k<i} q̇_k z_k, the
    angular velocity of the body carrying axis i) and ``J̇_v q̇ = Σ_i q̇_i [ż_i × (c − o_i)
    + z_i × (ċ − ȯ_i)]``, ȯ_{i+1} = ȯ_i + ω⁽ⁱ⁺¹⁾ × (o_{i+1} − o_i). It equals the
    Christoffel contraction of :func:`arm_dynamics` (C q̇ + G) to rounding (tested), in
    about a third of the operations."""
    O, R, RB = frames(q, p)
    com = _coms(O, R, RB, p)
    g = p[P_G]
    # per joint i: axis z_i, ż_i and ȯ_i (rows 0-2, 3-5, 6-8 of W[i])
    W = np.empty((4, 9))
    wx = wy = wz = 0.0                        # ω⁽ⁱ⁾
    ox = oy = oz = 0.0                        # ȯ_i (o_0 is fixed)
    for i in range(4):
        zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        dzx, dzy, dzz = _cr(wx, wy, wz, zx, zy, zz)
        W[i, 0], W[i, 1], W[i, 2] = zx, zy, zz
        W[i, 3], W[i, 4], W[i, 5] = dzx, dzy, dzz
        W[i, 6], W[i, 7], W[i, 8] = ox, oy, oz
        wx += qd[i] * zx
        wy += qd[i] * zy
        wz += qd[i] * zz
        ax, ay, az = _cr(wx, wy, wz, O[i + 1, 0] - O[i, 0], O[i + 1, 1] - O[i, 1],
                         O[i + 1, 2] - O[i, 2])
        ox += ax
        oy += ay
        oz += az
    for i in range(4):
        for j in range(4):
            M[i, j] = 0.0
    h0 = h1 = h2 = h3 = 0.0
    for l in range(2):
        nl = 3 + l
        m = p[P_UA] if l == 0 else p[P_FA]
        if l == 0:
            i0, i1, i2 = p[P_UA + 2], p[P_UA + 2], p[P_UA + 3]
        else:
            i0, i1, i2 = p[P_FA + 3], p[P_FA + 2], p[P_FA + 2]
        B = RB[2 + l]
        # world inertia I = B diag(i0, i1, i2) Bᵀ (symmetric)
        I00 = B[0, 0] * i0 * B[0, 0] + B[0, 1] * i1 * B[0, 1] + B[0, 2] * i2 * B[0, 2]
        I01 = B[0, 0] * i0 * B[1, 0] + B[0, 1] * i1 * B[1, 1] + B[0, 2] * i2 * B[1, 2]
        I02 = B[0, 0] * i0 * B[2, 0] + B[0, 1] * i1 * B[2, 1] + B[0, 2] * i2 * B[2, 2]
        I11 = B[1, 0] * i0 * B[1, 0] + B[1, 1] * i1 * B[1, 1] + B[1, 2] * i2 * B[1, 2]
        I12 = B[1, 0] * i0 * B[2, 0] + B[1, 1] * i1 * B[2, 1] + B[1, 2] * i2 * B[2, 2]
        I22 = B[2, 0] * i0 * B[2, 0] + B[2, 1] * i1 * B[2, 1] + B[2, 2] * i2 * B[2, 2]
        cx, cy, cz = com[l, 0], com[l, 1], com[l, 2]
        # ċ, ω and α_bias = J̇_ω q̇ of the link
        vx = vy = vz = 0.0
        wx = wy = wz = 0.0
        alx = aly = alz = 0.0
        for i in range(nl):
            jx, jy, jz = _cr(W[i, 0], W[i, 1], W[i, 2], cx - O[i, 0], cy - O[i, 1], cz - O[i, 2])
            vx += qd[i] * jx
            vy += qd[i] * jy
            vz += qd[i] * jz
            wx += qd[i] * W[i, 0]
            wy += qd[i] * W[i, 1]
            wz += qd[i] * W[i, 2]
            alx += qd[i] * W[i, 3]
            aly += qd[i] * W[i, 4]
            alz += qd[i] * W[i, 5]
        # a_bias = J̇_v q̇, then the link's force f = m (a_bias + g e_z) and moment
        # n = I α_bias + ω × I ω
        abx = aby = abz = 0.0
        for i in range(nl):
            px, py, pz = _cr(W[i, 3], W[i, 4], W[i, 5], cx - O[i, 0], cy - O[i, 1], cz - O[i, 2])
            sx, sy, sz = _cr(W[i, 0], W[i, 1], W[i, 2], vx - W[i, 6], vy - W[i, 7], vz - W[i, 8])
            abx += qd[i] * (px + sx)
            aby += qd[i] * (py + sy)
            abz += qd[i] * (pz + sz)
        fx, fy, fz = m * abx, m * aby, m * (abz + g)
        Iwx = I00 * wx + I01 * wy + I02 * wz
        Iwy = I01 * wx + I11 * wy + I12 * wz
        Iwz = I02 * wx + I12 * wy + I22 * wz
        gx, gy, gz = _cr(wx, wy, wz, Iwx, Iwy, Iwz)
        nx = I00 * alx + I01 * aly + I02 * alz + gx
        ny = I01 * alx + I11 * aly + I12 * alz + gy
        nz = I02 * alx + I12 * aly + I22 * alz + gz
        for i in range(nl):
            zx, zy, zz = W[i, 0], W[i, 1], W[i, 2]
            jx, jy, jz = _cr(zx, zy, zz, cx - O[i, 0], cy - O[i, 1], cz - O[i, 2])
            hi = jx * fx + jy * fy + jz * fz + zx * nx + zy * ny + zz * nz
            if i == 0:
                h0 += hi
            elif i == 1:
                h1 += hi
            elif i == 2:
                h2 += hi
            else:
                h3 += hi
            # M += m J_vᵀ J_v + J_ωᵀ I J_ω (column i against the columns j ≥ i)
            Izx = I00 * zx + I01 * zy + I02 * zz
            Izy = I01 * zx + I11 * zy + I12 * zz
            Izz = I02 * zx + I12 * zy + I22 * zz
            for j in range(i, nl):
                kx, ky, kz = _cr(W[j, 0], W[j, 1], W[j, 2], cx - O[j, 0], cy - O[j, 1],
                                 cz - O[j, 2])
                acc = m * (jx * kx + jy * ky + jz * kz) + W[j, 0] * Izx + W[j, 1] * Izy \
                    + W[j, 2] * Izz
                M[i, j] += acc
                if j != i:
                    M[j, i] += acc
    return h0, h1, h2, h3
