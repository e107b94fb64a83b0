"""SEA drive: spring kinematics and forces (mancisidor2017 eqs 1-18; package docstring)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.plants.uhp.params import _L, _P_K, _P_L0, _P_RP1, _P_RP2


# ---- SEA drive: spring kinematics (eqs 1-18) --------------------------------------------

@njit(cache=True)
def _spring_geom(i, p):
    """(a-axis, b-axis, pulley centre a_c, radius, side sgn, motor j, σ, l_ref) of spring i.

    i = 0..3 for S_A, S_B, S_C, S_D. ``sgn`` = +1 when P_Tr is on the +a side of the pulley.
    """
    l1, l2, r1, r2 = _L(p, 1), _L(p, 2), p[_P_RP1], p[_P_RP2]
    if i == 0:
        return 0, 1, -l1, r1, 1.0, 0, 1.0, l1
    if i == 1:
        return 1, 0, l1, r1, -1.0, 1, 1.0, l1
    if i == 2:
        return 0, 1, l2, r2, -1.0, 0, -1.0, l2
    return 1, 0, -l2, r2, 1.0, 1, -1.0, l2


@njit(cache=True)
def sphere_z(x, y, l3):
    """z_Tr on the lower hemisphere of eq 9 and its partials ∂z/∂x, ∂z/∂y."""
    S = math.sqrt(max(l3 * l3 - x * x - y * y, 1e-12))
    return l3 - S, x / S, y / S


@njit(cache=True)
def spring_kinematics(P, qm, p):
    """Spring extensions n (4) and ∇_P n (4, 3) at transmission point P (3) and motor angles.

    Also returns the tangent points (4, 3) and the geometric cable directions v_i (unit
    vectors from P_Tr toward the tangent point, the corrected eq 26).
    """
    r1 = p[_P_RP1]
    n = np.empty(4)
    grad = np.zeros((4, 3))
    tang = np.zeros((4, 3))
    v = np.zeros((4, 3))
    for i in range(4):
        ia, ib, ac, r, sgn, j, sig, lref = _spring_geom(i, p)
        xi = sgn * (P[ia] - ac)
        Z = P[2] + r
        b = P[ib]
        rho2 = xi * xi + Z * Z
        rho = math.sqrt(rho2)
        d = math.sqrt(max(rho2 - r * r, 1e-12))
        ln = math.sqrt(d * d + b * b)
        th = math.atan2(xi, Z) - math.acos(min(r / rho, 1.0))
        n[i] = ln + r * th + sig * r1 * qm[j] - lref
        dth_dxi = Z / rho2 - r * xi / (rho2 * d)
        dth_dZ = -xi / rho2 - r * Z / (rho2 * d)
        grad[i, ia] = sgn * (xi / ln + r * dth_dxi)
        grad[i, 2] = Z / ln + r * dth_dZ
        grad[i, ib] = b / ln
        # tangent point: angle th from the top toward P_Tr's side
        tang[i, ia] = ac + sgn * r * math.sin(th)
        tang[i, 2] = -r + r * math.cos(th)
        tang[i, ib] = 0.0
        for k in range(3):
            v[i, k] = tang[i, k] - P[k]
        nv = math.sqrt(v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
        for k in range(3):
            v[i, k] /= nv
    return n, grad, tang, v


@njit(cache=True)
def tensions(n, p):
    """Cable tensions T_i = k max(l_0i + n_i, 0) (pretensioned springs; slack cables carry 0)."""
    T = np.empty(4)
    for i in range(4):
        T[i] = p[_P_K] * max(p[_P_L0 + i] + n[i], 0.0)
    return T


@njit(cache=True)
def passive_angles(P, p):
    """β_i, δ_i of eqs 17-18 (i = A..D) from the tangent points (8 values)."""
    _, _, tang, _ = spring_kinematics(P, np.zeros(2), p)
    out = np.empty(8)
    for i in range(4):
        dx, dy, dz = P[0] - tang[i, 0], P[1] - tang[i, 1], P[2] - tang[i, 2]
        if i == 0:
            out[i] = math.atan(dy / dx)
        elif i == 1:
            out[i] = math.atan(dx / (-dy))
        elif i == 2:
            out[i] = math.atan(dy / (-dx))
        else:
            out[i] = math.atan(dx / dy)
        out[4 + i] = math.atan(dz / math.sqrt(dx * dx + dy * dy))
    return out


@njit(cache=True)
def transmission_point(x, y, p):
    P = np.empty(3)
    P[0] = x
    P[1] = y
    P[2] = sphere_z(x, y, _L(p, 3))[0]
    return P


@njit(cache=True)
def _jtr(x, y, p):
    """J_Tr = ∂P_Tr/∂(x_Tr, y_Tr) (3x2) on the sphere."""
    _, zx, zy = sphere_z(x, y, _L(p, 3))
    J = np.zeros((3, 2))
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[2, 0] = zx
    J[2, 1] = zy
    return J


@njit(cache=True)
def spring_forces(s, p):
    """(n, T, Q_s (2), tau_s (2)): extensions, tensions, the springs' generalized force on
    q = (x_Tr, y_Tr) and their load torque on the motors (``I q̈_m = τ − τ_s − ...``)."""
    P = transmission_point(s[2], s[3], p)
    n, grad, _, _ = spring_kinematics(P, s[0:2], p)
    T = tensions(n, p)
    J = _jtr(s[2], s[3], p)
    Q = np.zeros(2)
    tau = np.zeros(2)
    r1 = p[_P_RP1]
    for i in range(4):
        _, _, _, _, _, j, sig, _ = _spring_geom(i, p)
        tau[j] += T[i] * sig * r1
        for c in range(2):
            Q[c] -= T[i] * (grad[i, 0] * J[0, c] + grad[i, 1] * J[1, c] + grad[i, 2] * J[2, c])
    return n, T, Q, tau
