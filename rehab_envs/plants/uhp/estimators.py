"""Estimators from the prototype's sensors (mancisidor2017 §3.1, §4.2): P_Tr, F_Tr, P_Cn."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.plants.uhp.params import amplification, _L, _P_D1, _P_RP1, _P_SENC, _P_SPOT
from rehab_envs.plants.uhp.sea import (sphere_z, spring_kinematics, tensions,
                                       transmission_point, _spring_geom)


# ---- estimators (§3.1, §4.2, used by measure and the reproduction) ---------------------

@njit(cache=True)
def _spring_n_grad(i, P0, P1, P2, qmj, p):
    """Scalar (n_i, ∂n_i/∂x, ∂n_i/∂y, ∂n_i/∂z) of spring i (same as :func:`spring_kinematics`)."""
    ia, ib, ac, r, sgn, j, sig, lref = _spring_geom(i, p)
    Pa = P0 if ia == 0 else P1
    b = P1 if ia == 0 else P0
    xi = sgn * (Pa - ac)
    Z = P2 + r
    rho2 = xi * xi + Z * Z
    rho = math.sqrt(rho2)
    d = math.sqrt(max(rho2 - r * r, 1e-12))
    ln = math.sqrt(d * d + b * b)
    th = math.atan2(xi, Z) - math.acos(min(r / rho, 1.0))
    n = ln + r * th + sig * p[_P_RP1] * qmj - lref
    ga = sgn * (xi / ln + r * (Z / rho2 - r * xi / (rho2 * d)))
    gz = Z / ln + r * (-xi / rho2 - r * Z / (rho2 * d))
    gb = b / ln
    if ia == 0:
        return n, ga, gb, gz
    return n, gb, ga, gz


@njit(cache=True)
def estimate_ptr(qm, nA, nB, p):
    """P_Tr (3) from encoders and upper-spring potentiometers: eqs 5-9 by Newton on the sphere."""
    r1 = p[_P_RP1]
    l3 = _L(p, 3)
    x = -(nA - r1 * qm[0])
    y = nB - r1 * qm[1]
    for _ in range(10):
        z, zx, zy = sphere_z(x, y, l3)
        nA_, a0, a1, a2 = _spring_n_grad(0, x, y, z, qm[0], p)
        nB_, b0, b1, b2 = _spring_n_grad(1, x, y, z, qm[1], p)
        f0, f1 = nA_ - nA, nB_ - nB
        j00, j01 = a0 + a2 * zx, a1 + a2 * zy
        j10, j11 = b0 + b2 * zx, b1 + b2 * zy
        det = j00 * j11 - j01 * j10
        dx = (j11 * f0 - j01 * f1) / det
        dy = (-j10 * f0 + j00 * f1) / det
        x -= dx
        y -= dy
        if abs(dx) + abs(dy) < 1e-12:
            break
    return transmission_point(x, y, p)


@njit(cache=True)
def estimate_ftr(P, qm, nA, nB, p):
    """F_Tr (3) by eq 27: lower-spring lengths from eq 15, forces along the cables (eq 26 with
    the sign fix), tensions from the pretensioned spring law."""
    n, _, _, v = spring_kinematics(P, qm, p)
    n[0], n[1] = nA, nB
    T = tensions(n, p)
    F = np.zeros(3)
    for i in range(4):
        for k in range(3):
            F[k] += T[i] * v[i, k]
    return F


@njit(cache=True)
def contact_point(P, p):
    """P_Cn (3) by eq 29."""
    k = amplification(p)
    out = np.empty(3)
    out[0] = -k * P[0]
    out[1] = -k * P[1]
    out[2] = -k * P[2] + _L(p, 5) + p[_P_D1] + _L(p, 7)
    return out


@njit(cache=True)
def sensors(s, p, noise):
    """(q_m (2), n_SA, n_SB) as measured: encoders and potentiometers with Gaussian noise."""
    P = transmission_point(s[2], s[3], p)
    n, _, _, _ = spring_kinematics(P, s[0:2], p)
    qm = np.empty(2)
    qm[0] = s[0] + p[_P_SENC] * noise[0]
    qm[1] = s[1] + p[_P_SENC] * noise[1]
    return qm, n[0] + p[_P_SPOT] * noise[2], n[1] + p[_P_SPOT] * noise[3]
