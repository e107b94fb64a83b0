"""The arithmetic limit of the 1 kHz loop: RK4 of a plant's equations with a PD law, in scalars.

    python benchmarks/bare_rk4.py [--steps 200000]

Per plant, one numba function runs ``n`` steps of classical RK4 (dt = 1 ms) of the plant's
own equations with a task-space PD law held over each step, using scalar locals only: no
arrays, no kernel calls through the ABI, nothing allocated (the parameters come in as a
tuple of floats). It is what the compiled loop would cost if it did nothing but the plant's
physics and the simplest controller, so ``loop / bare`` says how much the loop adds.

What it leaves out (the loop does all of these): the task's desired trajectory (a fixed
target here), the actuator mapping (the five-bar's PD force acts in task space directly:
τ = J_rᵀ F and deriv's J_r^{-T} τ cancel, so J_r is not formed), the patient's force (f_h = 0), the force sensor, the controller's model
(D̂, Ĉ, Ĝ: the CT law's feed-forward), the regressor, torque saturation, the per-step log
row and the finiteness check. The equations are those of the plant's ``deriv`` (five-bar:
:func:`rehab_envs.plants.five_bar.deriv`; RRR: :func:`rehab_envs.plants.rrr.deriv`) and a
test holds each prototype's one step to them (``tests/test_five_bar.py``,
``tests/test_rrr.py``). Plants: the five-bar and the RRR; the UHP (SEA springs, pantograph)
and NTUH-ARM (4-DOF arm) have no prototype yet.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
from numba import njit

from rehab_envs.plants import five_bar as fb
from rehab_envs.plants import rrr as rrr_mod

KP, KD = 500.0, 40.0         # PD gains of the prototypes (N/m, N·s/m)


# ---- five-bar -----------------------------------------------------------------------------

def five_bar_params(p: np.ndarray) -> tuple:
    """The five-bar's ``plant_p`` as the flat float tuple the prototype reads."""
    return tuple(float(v) for v in p)


@njit(cache=True)
def _fb_branch(x, y, bx, by, sign, la, lb):
    dx, dy = x - bx, y - by
    r2 = dx * dx + dy * dy
    r = math.sqrt(r2)
    ir = 1.0 / r
    a = (la * la - lb * lb + r2) * (0.5 * ir)
    h = math.sqrt(la * la - a * a)
    ex = (a * dx + sign * h * dy) * ir
    ey = (a * dy - sign * h * dx) * ir
    return ex / la, ey / la, (dx - ex) / lb, (dy - ey) / lb, dx


@njit(cache=True)
def _fb_accel(x, y, vx, vy, F0, F1, P):
    """(ẍ, ÿ) of the five-bar + arm under the task-space force F = J_r^{-T} τ (the PD law's
    τ = J_rᵀ F), f_h = 0: :func:`rehab_envs.plants.five_bar.deriv` in scalars."""
    D00 = D01 = D11 = cv0 = cv1 = 0.0
    for i in range(3):
        ka = (0, 1, 4)[i]
        kb = (2, 3, 5)[i]
        la, lsa, ma, ia = P[9 + 4 * ka], P[10 + 4 * ka], P[11 + 4 * ka], P[12 + 4 * ka]
        lb, lsb, mb, ib = P[9 + 4 * kb], P[10 + 4 * kb], P[11 + 4 * kb], P[12 + 4 * kb]
        u1x, u1y, u2x, u2y, _ = _fb_branch(x, y, P[2 * i], P[2 * i + 1], P[6 + i], la, lb)
        j00, j01 = -la * u1y - lb * u2y, -lb * u2y
        j10, j11 = la * u1x + lb * u2x, lb * u2x
        r = 1.0 / (j00 * j11 - j01 * j10)
        ja, jb, jc, jd = j11 * r, -j01 * r, -j10 * r, j00 * r
        qd0 = ja * vx + jb * vy
        qd1 = jc * vx + jd * vy
        cphi = u1x * u2x + u1y * u2y
        sphi = u1x * u2y - u1y * u2x
        d00 = ma * lsa * lsa + mb * (la * la + lsb * lsb + 2.0 * la * lsb * cphi) + ia + ib
        d01 = mb * (lsb * lsb + la * lsb * cphi) + ib
        d11 = mb * lsb * lsb + ib
        h = -mb * la * lsb * sphi
        p00, p01 = d00 * ja + d01 * jc, d00 * jb + d01 * jd
        p10, p11 = d01 * ja + d11 * jc, d01 * jb + d11 * jd
        D00 += ja * p00 + jc * p10
        D01 += ja * p01 + jc * p11
        D11 += jb * p01 + jd * p11
        w12 = qd0 + qd1
        e0 = -la * u1x * qd0 * qd0 - lb * u2x * w12 * w12
        e1 = -la * u1y * qd0 * qd0 - lb * u2y * w12 * w12
        z0 = ja * e0 + jb * e1
        z1 = jc * e0 + jd * e1
        w0 = h * qd1 * qd0 + h * w12 * qd1 - (d00 * z0 + d01 * z1)
        w1 = -h * qd0 * qd0 - (d01 * z0 + d11 * z1)
        cv0 += ja * w0 + jc * w1
        cv1 += jb * w0 + jd * w1
    r0 = F0 - cv0
    r1 = F1 - cv1
    rd = 1.0 / (D00 * D11 - D01 * D01)
    return (D11 * r0 - D01 * r1) * rd, (D00 * r1 - D01 * r0) * rd


@njit(cache=True)
def five_bar_rk4(n, x, y, vx, vy, xt, yt, P, dt):
    """``n`` RK4 steps of the five-bar under F = K_p (x_t − x) + K_d (0 − ẋ), held per step;
    returns the final (x, y, ẋ, ẏ)."""
    h2, h6 = 0.5 * dt, dt / 6.0
    for _ in range(n):
        F0 = KP * (xt - x) - KD * vx
        F1 = KP * (yt - y) - KD * vy
        a0, a1 = _fb_accel(x, y, vx, vy, F0, F1, P)
        k2x, k2y = vx + h2 * a0, vy + h2 * a1
        b0, b1 = _fb_accel(x + h2 * vx, y + h2 * vy, k2x, k2y, F0, F1, P)
        k3x, k3y = vx + h2 * b0, vy + h2 * b1
        c0, c1 = _fb_accel(x + h2 * k2x, y + h2 * k2y, k3x, k3y, F0, F1, P)
        k4x, k4y = vx + dt * c0, vy + dt * c1
        d0, d1 = _fb_accel(x + dt * k3x, y + dt * k3y, k4x, k4y, F0, F1, P)
        x, y = x + h6 * (vx + 2.0 * k2x + 2.0 * k3x + k4x), y + h6 * (vy + 2.0 * k2y + 2.0 * k3y + k4y)
        vx = vx + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        vy = vy + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    return x, y, vx, vy


# ---- RRR ----------------------------------------------------------------------------------

@njit(cache=True)
def _rrr_fk(q0, q1, q2, P):
    """(x, J) of the RRR in scalars: position (3) and the 3×3 Jacobian row by row."""
    l1, l2, l3 = P[0], P[1], P[2]
    c1, s1 = math.cos(q0), math.sin(q0)
    c2, s2 = math.cos(q1), math.sin(q1)
    c23, s23 = math.cos(q1 + q2), math.sin(q1 + q2)
    rho = l2 * c2 + l3 * c23
    r2 = -l2 * s2 - l3 * s23
    r3 = -l3 * s23
    return (rho * c1, l1 + l2 * s2 + l3 * s23, -rho * s1,
            -rho * s1, c1 * r2, c1 * r3, rho, l3 * c23, -rho * c1, -s1 * r2, -s1 * r3)


@njit(cache=True)
def _rrr_qdd(q0, q1, q2, qd0, qd1, qd2, t0, t1, t2, P):
    """q̈ of :func:`rehab_envs.plants.rrr.deriv` (f_h = 0) in scalars."""
    l2, grav = P[1], P[3]
    I1, h2, k2, I2 = P[7], P[9], P[10], P[11]
    m3, h3, k3, I3 = P[12], P[13], P[14], P[15]
    c2, s2 = math.cos(q1), math.sin(q1)
    c3, s3 = math.cos(q2), math.sin(q2)
    c23, s23 = math.cos(q1 + q2), math.sin(q1 + q2)
    b = l2 * h3
    kk = k2 + m3 * l2 * l2
    M11 = I1 + I2 + I3 + kk * c2 * c2 + 2.0 * b * c2 * c23 + k3 * c23 * c23
    M22 = I2 + I3 + kk + k3 + 2.0 * b * c3
    M23 = I3 + k3 + b * c3
    M33 = I3 + k3
    f2 = -2.0 * kk * c2 * s2 - 2.0 * b * (s2 * c23 + c2 * s23) - 2.0 * k3 * c23 * s23
    f3 = -2.0 * b * c2 * s23 - 2.0 * k3 * c23 * s23
    bs3 = b * s3
    g2 = grav * (h2 * c2 + m3 * l2 * c2 + h3 * c23)
    g3 = grav * h3 * c23
    h0 = 0.5 * (f2 * qd1 + f3 * qd2) * qd0 + 0.5 * qd0 * (f2 * qd1 + f3 * qd2)
    hh1 = -0.5 * f2 * qd0 * qd0 - bs3 * qd2 * qd1 - bs3 * (qd1 + qd2) * qd2 + g2
    hh2 = -0.5 * f3 * qd0 * qd0 + bs3 * qd1 * qd1 + g3
    r0, r1, r2 = t0 - h0, t1 - hh1, t2 - hh2
    det = M22 * M33 - M23 * M23
    return r0 / M11, (M33 * r1 - M23 * r2) / det, (M22 * r2 - M23 * r1) / det


@njit(cache=True)
def rrr_rk4(n, q0, q1, q2, qd0, qd1, qd2, xt0, xt1, xt2, P, dt):
    """``n`` RK4 steps of the RRR under τ = Jᵀ (K_p (x_t − x) − K_d ẋ), held per step."""
    h2, h6 = 0.5 * dt, dt / 6.0
    for _ in range(n):
        x0, x1, x2, j00, j01, j02, j11, j12, j20, j21, j22 = _rrr_fk(q0, q1, q2, P)
        v0 = j00 * qd0 + j01 * qd1 + j02 * qd2
        v1 = j11 * qd1 + j12 * qd2
        v2 = j20 * qd0 + j21 * qd1 + j22 * qd2
        F0, F1, F2 = KP * (xt0 - x0) - KD * v0, KP * (xt1 - x1) - KD * v1, KP * (xt2 - x2) - KD * v2
        t0 = j00 * F0 + j20 * F2
        t1 = j01 * F0 + j11 * F1 + j21 * F2
        t2 = j02 * F0 + j12 * F1 + j22 * F2
        a0, a1, a2 = _rrr_qdd(q0, q1, q2, qd0, qd1, qd2, t0, t1, t2, P)
        w0, w1, w2 = qd0 + h2 * a0, qd1 + h2 * a1, qd2 + h2 * a2
        b0, b1, b2 = _rrr_qdd(q0 + h2 * qd0, q1 + h2 * qd1, q2 + h2 * qd2, w0, w1, w2, t0, t1, t2, P)
        y0, y1, y2 = qd0 + h2 * b0, qd1 + h2 * b1, qd2 + h2 * b2
        c0, c1, c2 = _rrr_qdd(q0 + h2 * w0, q1 + h2 * w1, q2 + h2 * w2, y0, y1, y2, t0, t1, t2, P)
        z0, z1, z2 = qd0 + dt * c0, qd1 + dt * c1, qd2 + dt * c2
        d0, d1, d2 = _rrr_qdd(q0 + dt * y0, q1 + dt * y1, q2 + dt * y2, z0, z1, z2, t0, t1, t2, P)
        q0 += h6 * (qd0 + 2.0 * w0 + 2.0 * y0 + z0)
        q1 += h6 * (qd1 + 2.0 * w1 + 2.0 * y1 + z1)
        q2 += h6 * (qd2 + 2.0 * w2 + 2.0 * y2 + z2)
        qd0 += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        qd1 += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        qd2 += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    return q0, q1, q2, qd0, qd1, qd2


def rrr_params(p: np.ndarray) -> tuple:
    """(l1, l2, l3, g, θ (12)) of the RRR's ``plant_p`` as the prototype reads them."""
    o = rrr_mod._P_LEN_
    return (float(p[o]), float(p[o + 1]), float(p[o + 2]), float(p[rrr_mod._P_G]),
            *(float(v) for v in p[rrr_mod._P_TH:rrr_mod._P_TH + rrr_mod.N_THETA]))


# ---- timing -------------------------------------------------------------------------------

def _time(fn, steps: int, repeats: int = 5) -> float:
    fn(100)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def bare_us(plant_name: str, steps: int = 200_000) -> float | None:
    """Best-of-5 µs per step of the plant's prototype (None: no prototype)."""
    if plant_name == "five_bar":
        P = five_bar_params(fb.FiveBar().param_array())
        return 1e6 * _time(lambda n: five_bar_rk4(n, 0.0, 0.45, 0.0, 0.0, 0.05, 0.5, P, 1e-3),
                           steps)
    if plant_name == "rrr":
        plant = rrr_mod.RRR()
        P = rrr_params(plant.param_array())
        q = plant.initial_state(*_rrr_start(plant))[:3]
        xt = rrr_mod.forward_kinematics(q, plant.param_array()) + 0.02
        return 1e6 * _time(lambda n: rrr_rk4(n, q[0], q[1], q[2], 0.0, 0.0, 0.0,
                                             xt[0], xt[1], xt[2], P, 1e-3), steps)
    return None


def _rrr_start(plant):
    q0 = np.array(rrr_mod.RRR.paper_q0_rad)
    return rrr_mod.forward_kinematics(q0, plant.param_array()), np.zeros(3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    args = ap.parse_args(argv)
    print("| plant | bare RK4 + PD µs per step |")
    print("|---|---|")
    for name in ("five_bar", "rrr", "uhp", "ntuh_arm"):
        us = bare_us(name, args.steps)
        print(f"| {name} | {'(no prototype)' if us is None else f'{us:.3f}'} |")


if __name__ == "__main__":
    main()
