"""Pantograph kinematics and Lagrange dynamics (mancisidor2017 eqs 28-54; package docstring)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.plants.uhp.params import _L, _P_D1, _P_G, _P_INER, _P_LCM, _P_MASS


# ---- pantograph kinematics (eqs 28-41) ---------------------------------------------------

@njit(cache=True)
def fourbar(phi1, p):
    """Four-bar in plane π (eqs 30-38): (φ2, φ3, dφ2/dφ1, dφ3/dφ1, y_H^π, w_H^π).

    Returns NaNs when the circles of eq 32 do not intersect.
    """
    l8, l9, l10 = _L(p, 8), _L(p, 9), _L(p, 10)
    LG = _L(p, 4) + p[_P_D1] + _L(p, 6)
    s1, c1 = math.sin(phi1), math.cos(phi1)
    Gy, Gw = -LG * s1, LG * c1
    Iy, Iw = l10, 0.0
    dy, dw = Iy - Gy, Iw - Gw
    dd = math.sqrt(dy * dy + dw * dw)
    a = (l8 * l8 - l9 * l9 + dd * dd) / (2.0 * dd)
    h2 = l8 * l8 - a * a
    if h2 < 0.0:
        return np.nan, np.nan, np.nan, np.nan, np.nan, np.nan
    h = math.sqrt(h2)
    uy, uw = dy / dd, dw / dd
    # branch continuous with the parallelogram at d1 = 0: (G − I) × (H − I) < 0
    Hy, Hw = Gy + a * uy - h * uw, Gw + a * uw + h * uy
    if (Gy - Iy) * (Hw - Iw) - (Gw - Iw) * (Hy - Iy) > 0.0:
        Hy, Hw = Gy + a * uy + h * uw, Gw + a * uw - h * uy
    phi2 = math.atan2(-(Hy - Iy), Hw - Iw)
    phi3 = math.atan2(Hw - Gw, Hy - Gy)
    s2, c2, s3, c3 = math.sin(phi2), math.cos(phi2), math.sin(phi3), math.cos(phi3)
    # velocity loop: l8 (−s3, c3) φ3' + l9 (c2, s2) φ2' = −G' = LG (c1, s1)
    a00, a01, a10, a11 = -l8 * s3, l9 * c2, l8 * c3, l9 * s2
    r0, r1 = LG * c1, LG * s1
    det = a00 * a11 - a01 * a10
    dphi3 = (r0 * a11 - a01 * r1) / det
    dphi2 = (a00 * r1 - a10 * r0) / det
    return phi2, phi3, dphi2, dphi3, Hy, Hw


@njit(cache=True)
def theta_of_q(x, y, l3):
    """(α, φ1) of eqs 34-35 from the transmission point on the sphere."""
    S = math.sqrt(max(l3 * l3 - x * x - y * y, 1e-12))
    return math.atan2(-x, S), math.asin(max(min(y / l3, 1.0), -1.0))


@njit(cache=True)
def _elements(phi1, p):
    """Per element k: COM (y^π, w^π), its φ1-derivative, ψ, ψ', principal moments (Ix, Iy, Iz).

    Returns arrays (5, 2), (5, 2), (5,), (5,), (5, 3).
    """
    phi2, phi3, dphi2, dphi3, Hy, Hw = fourbar(phi1, p)
    l3, l4, l9, l10 = _L(p, 3), _L(p, 4), _L(p, 9), _L(p, 10)
    d1 = p[_P_D1]
    lcm = p[_P_LCM:_P_LCM + 5]
    rho = np.empty((5, 2))
    drho = np.empty((5, 2))
    psi = np.empty(5)
    dpsi = np.empty(5)
    Ib = np.empty((5, 3))
    s1, c1 = math.sin(phi1), math.cos(phi1)
    cs = (-(l3 - lcm[0]), l4 + d1 - lcm[1], l4 + d1 + lcm[2])   # eq 45, E1..E3 along the bar
    for k in range(3):
        rho[k, 0], rho[k, 1] = -cs[k] * s1, cs[k] * c1
        drho[k, 0], drho[k, 1] = -cs[k] * c1, -cs[k] * s1
        psi[k], dpsi[k] = phi1, 1.0
    s2, c2, s3, c3 = math.sin(phi2), math.cos(phi2), math.sin(phi3), math.cos(phi3)
    # E4: from P_H toward P_G by l_CM_E4;  P_H = P_I + l9 (−s2, c2)
    rho[3, 0], rho[3, 1] = Hy - lcm[3] * c3, Hw - lcm[3] * s3
    drho[3, 0] = -l9 * c2 * dphi2 + lcm[3] * s3 * dphi3
    drho[3, 1] = -l9 * s2 * dphi2 - lcm[3] * c3 * dphi3
    psi[3], dpsi[3] = phi3, dphi3
    # E5: from P_I along the parallel bar
    rho[4, 0], rho[4, 1] = l10 - lcm[4] * s2, lcm[4] * c2
    drho[4, 0], drho[4, 1] = -lcm[4] * c2 * dphi2, -lcm[4] * s2 * dphi2
    psi[4], dpsi[4] = phi2, dphi2
    for k in range(5):
        I1, I2, I3 = p[_P_INER + 3 * k], p[_P_INER + 3 * k + 1], p[_P_INER + 3 * k + 2]
        Ib[k, 0] = I1                       # about the normal of π (body x)
        if k == 3:                          # transverse bar: long axis = body y
            Ib[k, 1], Ib[k, 2] = I2, I3
        else:                               # bars along body z
            Ib[k, 1], Ib[k, 2] = I3, I2
    return rho, drho, psi, dpsi, Ib


@njit(cache=True)
def _element_terms(k, lc, c1, s1, c2, s2, c3, s3, dphi2, dphi3, Hw, l3, l4, l9, d1):
    """Element k's scalars for the closed-form model: COM height w on π, the COM's rates
    (dy, dw) per unit φ̇1, (cos, sin) of its angle ψ, ψ' = dψ/dφ1, and which principal
    moment (2 = I2, 3 = I3) acts as I_y and I_z. E1..E3 lie along the bar (eq 45), E4 is the
    transverse bar from P_H, E5 the parallel bar from P_I (same geometry as :func:`_elements`)."""
    if k < 3:
        if k == 0:
            c = -(l3 - lc)
        elif k == 1:
            c = l4 + d1 - lc
        else:
            c = l4 + d1 + lc
        return c * c1, -c * c1, -c * s1, c1, s1, 1.0, 3, 2
    if k == 3:
        return (Hw - lc * s3, -l9 * c2 * dphi2 + lc * s3 * dphi3,
                -l9 * s2 * dphi2 - lc * c3 * dphi3, c3, s3, dphi3, 2, 3)
    return lc * c2, -lc * c2 * dphi2, -lc * s2 * dphi2, c2, s2, dphi2, 3, 2


@njit(cache=True)
def _ab(phi1, p):
    """Diagonal mass matrix entries a(φ1), b(φ1) and gravity sums Σ m w, Σ m w'.

    Scalar re-statement of :func:`_elements` (no allocation: this runs 3x per ``deriv``).
    """
    phi2, phi3, dphi2, dphi3, Hy, Hw = fourbar(phi1, p)
    l3, l4, l9 = _L(p, 3), _L(p, 4), _L(p, 9)
    d1 = p[_P_D1]
    s1, c1 = math.sin(phi1), math.cos(phi1)
    s2, c2, s3, c3 = math.sin(phi2), math.cos(phi2), math.sin(phi3), math.cos(phi3)
    a = 0.0
    b = 0.0
    mw = 0.0
    mdw = 0.0
    for k in range(5):
        m = p[_P_MASS + k]
        w, dy, dw, cp, sp, dpsi, jy, jz = _element_terms(k, p[_P_LCM + k], c1, s1, c2, s2, c3, s3,
                                                         dphi2, dphi3, Hw, l3, l4, l9, d1)
        o = _P_INER + 3 * k
        I1, Iy, Iz = p[o], p[o + jy - 1], p[o + jz - 1]
        a += m * w * w + Iy * cp * cp + Iz * sp * sp
        b += m * (dy * dy + dw * dw) + I1 * dpsi * dpsi
        mw += m * w
        mdw += m * dw
    return a, b, mw, mdw


_FD_H = 1e-5


@njit(cache=True)
def _panto(x, y, xd, yd, p):
    """Pantograph dynamics pieces at q = (x_Tr, y_Tr):
    (a, b, Cθ̇ (2), G_θ (2), A (2x2 tuple), Ȧ (tuple), θ̇ (2))."""
    l3 = _L(p, 3)
    al, ph = theta_of_q(x, y, l3)
    sa, ca, sp, cp = math.sin(al), math.cos(al), math.sin(ph), math.cos(ph)
    # q = (−l3 sα cφ, l3 sφ):  A = ∂q/∂θ
    A = (-l3 * ca * cp, l3 * sa * sp, 0.0, l3 * cp)
    det = A[0] * A[3] - A[1] * A[2]
    thd1 = yd / A[3]
    thd0 = (xd - A[1] * thd1) / A[0]
    Ad = (l3 * (sa * cp * thd0 + ca * sp * thd1), l3 * (ca * sp * thd0 + sa * cp * thd1),
          0.0, -l3 * sp * thd1)
    a, b, mw, mdw = _ab(ph, p)
    ap, bp, _, _ = _ab(ph + _FD_H, p)
    am, bm, _, _ = _ab(ph - _FD_H, p)
    da = (ap - am) / (2.0 * _FD_H)
    db = (bp - bm) / (2.0 * _FD_H)
    g = p[_P_G]
    c0 = da * thd0 * thd1
    c1 = -0.5 * da * thd0 * thd0 + 0.5 * db * thd1 * thd1
    G0 = -g * mw * sa
    G1 = g * mdw * ca
    return a, b, da, db, c0, c1, G0, G1, A, Ad, thd0, thd1, det


@njit(cache=True)
def joint_space_model(s, p):
    """M_q, C_q (2x2) and G_q (2) of the pantograph in q = (x_Tr, y_Tr).

    ``M_q = A⁻ᵀ M A⁻¹``, ``C_q = A⁻ᵀ (C − M A⁻¹ Ȧ) A⁻¹``, ``G_q = A⁻ᵀ G_θ`` with A = ∂q/∂θ.
    """
    a, b, da, db, c0, c1, G0, G1, A, Ad, t0, t1, det = _panto(s[2], s[3], s[6], s[7], p)
    i00, i01, i10, i11 = A[3] / det, -A[1] / det, -A[2] / det, A[0] / det   # A⁻¹
    # E = C − M A⁻¹ Ȧ
    h00 = i00 * Ad[0] + i01 * Ad[2]
    h01 = i00 * Ad[1] + i01 * Ad[3]
    h10 = i10 * Ad[0] + i11 * Ad[2]
    h11 = i10 * Ad[1] + i11 * Ad[3]
    e00 = 0.5 * da * t1 - a * h00
    e01 = 0.5 * da * t0 - a * h01
    e10 = -0.5 * da * t0 - b * h10
    e11 = 0.5 * db * t1 - b * h11
    Mq = np.empty((2, 2))
    Cq = np.empty((2, 2))
    for r in range(2):
        ir0 = i00 if r == 0 else i01     # (A⁻¹)ᵀ row r = column r of A⁻¹
        ir1 = i10 if r == 0 else i11
        for c in range(2):
            ic0 = i00 if c == 0 else i01
            ic1 = i10 if c == 0 else i11
            Mq[r, c] = ir0 * a * ic0 + ir1 * b * ic1
            Cq[r, c] = (ir0 * (e00 * ic0 + e01 * ic1) + ir1 * (e10 * ic0 + e11 * ic1))
    Gq = np.empty(2)
    Gq[0] = i00 * G0 + i10 * G1
    Gq[1] = i01 * G0 + i11 * G1
    return Mq, Cq, Gq


@njit(cache=True)
def gravity_q(x, y, p):
    """G_q alone (for the estimator): A⁻ᵀ G_θ."""
    l3 = _L(p, 3)
    al, ph = theta_of_q(x, y, l3)
    sa, ca, sp, cp = math.sin(al), math.cos(al), math.sin(ph), math.cos(ph)
    a, b, mw, mdw = _ab(ph, p)
    G0 = -p[_P_G] * mw * sa
    G1 = p[_P_G] * mdw * ca
    A0, A1, A3 = -l3 * ca * cp, l3 * sa * sp, l3 * cp
    g1 = G1 / A3
    g0 = G0 / A0
    # A⁻ᵀ G: A = [[A0, A1], [0, A3]] → A⁻ᵀ = [[1/A0, 0], [−A1/(A0 A3), 1/A3]]
    out = np.empty(2)
    out[0] = g0
    out[1] = -A1 / (A0 * A3) * G0 + g1
    return out


@njit(cache=True)
def _pantograph_accel(s, Qq, p):
    """q̈ of the pantograph under generalized force Qq (on q = (x_Tr, y_Tr))."""
    a, b, da, db, c0, c1, G0, G1, A, Ad, t0, t1, det = _panto(s[2], s[3], s[6], s[7], p)
    Qa = A[0] * Qq[0] + A[2] * Qq[1]          # Q_θ = Aᵀ Q_q
    Qp = A[1] * Qq[0] + A[3] * Qq[1]
    tdd0 = (Qa - c0 - G0) / a
    tdd1 = (Qp - c1 - G1) / b
    out = np.empty(2)
    out[0] = A[0] * tdd0 + A[1] * tdd1 + Ad[0] * t0 + Ad[1] * t1
    out[1] = A[2] * tdd0 + A[3] * tdd1 + Ad[2] * t0 + Ad[3] * t1
    return out
