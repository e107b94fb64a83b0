"""Reproduce Mancisidor et al. (mancisidor2017) §5 in simulation: the four validation tests.

The paper validates its models on the real UHP against an inclinometer and an ATI MINI40
force sensor. Here the "real robot" is the simulated plant of :mod:`rehab_envs.plants.uhp`
and the sensors are simulated with noise *(ours)*: encoders σ = 0.2 mrad, potentiometers
σ = 0.1 mm, force sensor σ = 0.1 N; the inclinometer (the reference for P_Cn) is taken as
exact. The estimators are the paper's (eqs 5-9, 15, 19, 23, 27, 29, 52) as implemented in
the plant module, run offline on the logged sensor data with velocities/accelerations from
central differences over ±10 ms *(ours)*.

Tests (5 s sinusoids, as in §5; amplitudes, user models and durations are *ours*: the paper
does not give them):

1. motors track ``q_m1 = q_m0 + 0.5 sin(2πt/5)``, ``q_m2 = q_m0 + 0.35 sin(2πt/5)``, no external
   force → P_Cn from q_m, n_SA, n_SB vs the true P_Cn (Fig. 15); the motion amplification.
2. pantograph locked at P_Tr = 0, motors as in test 1 → F_SA, F_SB from the motor torques
   and encoder (eqs 19, 23) vs from the potentiometers (F = k n) (Fig. 16).
3. motors locked, the user moves P_Cn round a 55 mm-radius circle (5 s) with a PD hand
   (1500 N/m, 50 N s/m) → F_Tr from the springs (eq 27) vs from the force sensor and the
   pantograph dynamics (eq 52) (Fig. 17); the force transmission ratio.
4. motors as in test 1 with amplitude 0.3 rad while the user holds the origin (PD hand
   1000 N/m, 40 N s/m) → P_Cn (Fig. 18) and F_Tr both ways (Fig. 19).

The paper's errors are measured on hardware (cable stretch, backlash, sensor offsets,
unmodelled friction); the simulation contains only sensor noise, the estimators' own
approximations (eq 27's geometric directions, quasi-static motor friction at velocity
reversals, differentiated signals) — so the simulated errors are upper-bounded by, and far
below, the printed ones. Those rows use the printed bound as ``paper_value`` with
``abs_tol`` equal to it (status ``reproduced`` = within the paper's error budget).
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from rehab_envs.io import save_figure
from rehab_envs.plants import uhp as U
from rehab_envs.reproduce.common import Row

PAPER = "mancisidor"
PERIOD_S = 5.0
DURATION_S = 10.0
DT_S = 1e-3
FORCE_SIGMA_N = 0.1         # ATI MINI40 reading noise *(ours)*
DIFF_HALF_WINDOW = 10       # samples (±10 ms)


@njit(cache=True)
def _rk4(s, u, fh, p, dt, work):
    """One RK4 step of the UHP in place, its stages in ``work`` (5, 8): the operations of
    ``s + dt/6 (k1 + 2 k2 + 2 k3 + k4)`` element by element, nothing allocated."""
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    h2, h6 = 0.5 * dt, dt / 6.0
    n = s.shape[0]
    U.deriv(s, u, fh, p, k1)
    for j in range(n):
        tmp[j] = s[j] + h2 * k1[j]
    U.deriv(tmp, u, fh, p, k2)
    for j in range(n):
        tmp[j] = s[j] + h2 * k2[j]
    U.deriv(tmp, u, fh, p, k3)
    for j in range(n):
        tmp[j] = s[j] + dt * k3[j]
    U.deriv(tmp, u, fh, p, k4)
    for j in range(n):
        s[j] = s[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@njit(cache=True)
def _simulate(s0, p, n, dt, mode, amp, user_k, user_b, user_r, period):
    """mode 0: motors track sinusoids, no user; 1: motors locked, user follows a circle;
    2: motors track sinusoids, user holds the origin. Returns states, u, f_h (n rows)."""
    S = np.zeros((n, 8))
    Uu = np.zeros((n, 4))
    F = np.zeros((n, 2))
    s = s0.copy()
    work = np.empty((5, 8))
    q0 = s0[0:2].copy()
    w = 2.0 * np.pi / period
    qd = np.empty(2)
    fh = np.zeros(2)
    for k in range(n):
        t = k * dt
        x, xd = U.observe(s, p)
        if mode == 1:
            u = np.zeros(4)
            xd0, xd1 = user_r * (np.cos(w * t) - 1.0), user_r * np.sin(w * t)
            vd0, vd1 = -user_r * w * np.sin(w * t), user_r * w * np.cos(w * t)
            fh[0] = user_k * (xd0 - x[0]) + user_b * (vd0 - xd[0])
            fh[1] = user_k * (xd1 - x[1]) + user_b * (vd1 - xd[1])
        else:
            qd[0] = q0[0] + amp * np.sin(w * t)
            qd[1] = q0[1] + 0.7 * amp * np.sin(w * t)
            u = U.motor_hold(s, qd, p)
            if mode == 2:
                fh[0] = -user_k * x[0] - user_b * xd[0]
                fh[1] = -user_k * x[1] - user_b * xd[1]
            else:
                fh[0] = 0.0
                fh[1] = 0.0
        S[k] = s
        Uu[k] = u
        F[k] = fh
        _rk4(s, u, fh, p, dt, work)
    return S, Uu, F


@njit(cache=True)
def _sea_response(s0, p, n, dt, amp, freq):
    """Contact force F_eff (x) of the SEA loop tracking ``amp sin(2π f t)`` (pantograph locked)."""
    s = s0.copy()
    work = np.empty((5, 8))
    out = np.zeros(n)
    G = U.model(s, p)[4]
    F = np.zeros(2)
    zero = np.zeros(2)
    for k in range(n):
        F[0] = G[0] + amp * np.sin(2.0 * np.pi * freq * k * dt)
        F[1] = G[1]
        u, Fe = U.actuate(s, F, p)
        out[k] = Fe[0] - G[0]
        _rk4(s, u, zero, p, dt, work)
    return out


def sea_frequency_response(freqs_hz, amp_n=10.0, plant=None):
    """Gain |F_eff/F_cmd| of the inner SEA force loop at each frequency (pantograph locked)."""
    plant = plant or U.UHP(lock_pantograph=True)
    p = plant.param_array()
    s0 = plant.initial_state(np.zeros(2), np.zeros(2))
    gains = []
    for f in freqs_hz:
        n = int(round(max(1.0, 6.0 / f) / DT_S))
        y = _sea_response(s0, p, n, DT_S, amp_n, f)
        tt = np.arange(n) * DT_S
        m = tt >= tt[-1] / 2
        c = 2 * np.mean(y[m] * np.exp(-2j * np.pi * f * tt[m]))
        gains.append(abs(c) / amp_n)
    return np.array(gains)


def _diff(y, dt, h=DIFF_HALF_WINDOW):
    """Central difference over ±h samples (one-sided at the ends), along axis 0."""
    out = np.empty_like(y)
    out[h:-h] = (y[2 * h:] - y[:-2 * h]) / (2 * h * dt)
    out[:h] = out[h]
    out[-h:] = out[-h - 1]
    return out


def _sensors(S, p, rng):
    """Encoder and potentiometer readings with the plant's noise σ (UHPParams defaults)."""
    noise = rng.standard_normal((S.shape[0], 4))
    qm = np.zeros((S.shape[0], 2))
    nA = np.zeros(S.shape[0])
    nB = np.zeros(S.shape[0])
    for k in range(S.shape[0]):
        q, a, b = U.sensors(S[k], p, noise[k])
        qm[k], nA[k], nB[k] = q, a, b
    return qm, nA, nB


def _contact_estimates(S, p, qm, nA, nB):
    """(true P_Cn (n, 2), estimated P_Cn (n, 2), estimated P_Tr (n, 3))."""
    n = S.shape[0]
    true = np.zeros((n, 2))
    est = np.zeros((n, 2))
    ptr = np.zeros((n, 3))
    for k in range(n):
        true[k] = U.observe(S[k], p)[0]
        P = U.estimate_ptr(qm[k], nA[k], nB[k], p)
        ptr[k] = P
        est[k] = U.contact_point(P, p)[:2]
    return true, est, ptr


def _ftr_two_ways(S, p, qm, nA, nB, ptr, f_meas):
    """Generalized transmission force on (x_Tr, y_Tr): from the springs (eq 27, estimated
    P_Tr) and from the force sensor + pantograph dynamics (eq 52, inclinometer kinematics)."""
    n = S.shape[0]
    k_a = U.amplification(p)
    q = S[:, 2:4]
    qd = _diff(q, DT_S)
    qdd = _diff(qd, DT_S)
    spring = np.zeros((n, 2))
    dyn = np.zeros((n, 2))
    for k in range(n):
        F = U.estimate_ftr(ptr[k], qm[k], nA[k], nB[k], p)
        J = U._jtr(ptr[k, 0], ptr[k, 1], p)
        spring[k] = J.T @ F
        s = np.zeros(8)
        s[2:4] = q[k]
        s[6:8] = qd[k]
        Mq, Cq, Gq = U.joint_space_model(s, p)
        dyn[k] = Mq @ qdd[k] + Cq @ qd[k] + Gq + k_a * f_meas[k]
    return spring, dyn


def _spring_forces_two_ways(S, Uu, p, qm, nA, nB):
    """Test 2: F_SA, F_SB from the potentiometers (k n) and from the motors (eqs 19, 23)."""
    k = p[U._P_K]
    r1 = p[U._P_RP1]
    l0 = p[U._P_L0:U._P_L0 + 4]
    pot = np.c_[k * nA, k * nB]
    w = _diff(qm, DT_S)
    a = _diff(w, DT_S)
    mot = np.zeros_like(pot)
    for j in range(2):
        I, B, Fc, beta = (p[U._P_IM + j], p[U._P_BM + j], p[U._P_FC + j], p[U._P_BETA + j])
        tau = Uu[:, j]
        tau_s = tau - I * a[:, j] - B * w[:, j] - Fc * np.tanh(beta * w[:, j])   # eq 19
        # eq 23 (sign-corrected) with P_Tr locked at 0: τ_S = r k (l0_up − l0_low + 2 n_up)
        # (the sqrt factor of eq 23 is 1 at β = δ = 0)
        lo_up, lo_low = (l0[0], l0[2]) if j == 0 else (l0[1], l0[3])
        mot[:, j] = k * 0.5 * (tau_s / (r1 * k) - lo_up + lo_low)
    return pot, mot


def _err_stats(a, b, skip):
    e = np.linalg.norm(a[skip:] - b[skip:], axis=1)
    return float(e.mean()), float(e.max())


def _check_duration(duration_s: float, where: str) -> None:
    if not (np.isfinite(duration_s) and duration_s >= 1.0):
        raise ValueError(f"mancisidor.{where}: duration_s must be >= 1 s, got {duration_s}")


# ---- simulate ---------------------------------------------------------------------------

class MotorsOnly(NamedTuple):
    """Test 1 (Fig. 15): motors sinusoidal, no external force; P_Cn true and from eqs 5-9, 29."""

    states: np.ndarray          # (n, 8) plant state
    pcn_true_m: np.ndarray      # (n, 2) inclinometer (exact)
    pcn_est_m: np.ndarray       # (n, 2) from q_m, n_SA, n_SB


class LockedPantograph(NamedTuple):
    """Test 2 (Fig. 16): P_Tr locked at 0, motors sinusoidal; F_SA, F_SB two ways."""

    states: np.ndarray          # (n, 8)
    f_pot_n: np.ndarray         # (n, 2) k n from the potentiometers
    f_motor_n: np.ndarray       # (n, 2) from the motor torques and encoders (eqs 19, 23)


class LockedMotors(NamedTuple):
    """Test 3 (Fig. 17): motors locked, the user's PD hand moves P_Cn round a circle."""

    states: np.ndarray          # (n, 8)
    f_user_n: np.ndarray        # (n, 2) the user's force on P_Cn (exact)
    ftr_spring_n: np.ndarray    # (n, 2) F_Tr from the springs (eq 27)
    ftr_dyn_n: np.ndarray       # (n, 2) F_Tr from the force sensor + dynamics (eq 52)
    spring_ext_m: np.ndarray    # (n, 4) spring extensions n_i


class WholeSystem(NamedTuple):
    """Test 4 (Figs. 18-19): motors sinusoidal (0.3 rad) while the user holds the origin."""

    states: np.ndarray          # (n, 8)
    f_user_n: np.ndarray        # (n, 2)
    pcn_true_m: np.ndarray      # (n, 2)
    pcn_est_m: np.ndarray       # (n, 2)
    ftr_spring_n: np.ndarray    # (n, 2) eq 27
    ftr_dyn_n: np.ndarray       # (n, 2) eq 52


class Validation(NamedTuple):
    """Everything :func:`simulate_validation` produces: the inner SEA loop's frequency
    response and the four tests of §5, sampled at :data:`DT_S` from ``t_s = 0``."""

    t_s: np.ndarray             # (n,)
    sea_freqs_hz: np.ndarray
    sea_gains: np.ndarray       # |F_eff/F_cmd| at each frequency
    test1: MotorsOnly
    test2: LockedPantograph
    test3: LockedMotors
    test4: WholeSystem


#: frequencies of the SEA loop's response (Hz)
SEA_FREQS_HZ = (1.0, 5.0, 8.0, 10.0, 12.0, 14.0, 16.0, 20.0, 30.0)


def _simulate_test1(plant, n, rng) -> MotorsOnly:
    p = plant.param_array()
    S, _, _ = _simulate(plant.initial_state(np.zeros(2), np.zeros(2)), p, n, DT_S, 0, 0.5,
                        0.0, 0.0, 0.0, PERIOD_S)
    true, est, _ = _contact_estimates(S, p, *_sensors(S, p, rng))
    return MotorsOnly(S, true, est)


def _simulate_test2(plant, n, rng) -> LockedPantograph:
    p = U.UHP(lock_pantograph=True).param_array()
    s0 = np.zeros(8)
    s0[0:2] = plant.equilibrium_motor_angles(np.zeros(2))
    S, Uu, _ = _simulate(s0, p, n, DT_S, 0, 0.5, 0.0, 0.0, 0.0, PERIOD_S)
    pot, mot = _spring_forces_two_ways(S, Uu, p, *_sensors(S, p, rng))
    return LockedPantograph(S, pot, mot)


def _simulate_test3(plant, n, rng) -> LockedMotors:
    p = U.UHP(lock_motors=True).param_array()
    S, _, F = _simulate(plant.initial_state(np.zeros(2), np.zeros(2)), p, n, DT_S, 1, 0.0,
                        1500.0, 50.0, 0.055, PERIOD_S)
    qm, nA, nB = _sensors(S, p, rng)
    _, _, ptr = _contact_estimates(S, p, qm, nA, nB)
    f_meas = F + FORCE_SIGMA_N * rng.standard_normal(F.shape)
    spr, dyn = _ftr_two_ways(S, p, qm, nA, nB, ptr, f_meas)
    ext = np.array([U.spring_forces(s, p)[0] for s in S])
    return LockedMotors(S, F, spr, dyn, ext)


def _simulate_test4(plant, n, rng) -> WholeSystem:
    p = plant.param_array()
    S, _, F = _simulate(plant.initial_state(np.zeros(2), np.zeros(2)), p, n, DT_S, 2, 0.3,
                        1000.0, 40.0, 0.0, PERIOD_S)
    qm, nA, nB = _sensors(S, p, rng)
    true, est, ptr = _contact_estimates(S, p, qm, nA, nB)
    f_meas = F + FORCE_SIGMA_N * rng.standard_normal(F.shape)
    spr, dyn = _ftr_two_ways(S, p, qm, nA, nB, ptr, f_meas)
    return WholeSystem(S, F, true, est, spr, dyn)


def simulate_validation(duration_s: float = DURATION_S, seed: int = 2017) -> Validation:
    """The SEA loop's frequency response and §5's four tests, each ``duration_s`` long, with
    the sensor noise drawn from one generator seeded ``seed`` (tests 1-4 in order)."""
    _check_duration(duration_s, "simulate_validation")
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / DT_S))
    plant = U.UHP()
    freqs = np.array(SEA_FREQS_HZ)
    return Validation(np.arange(n) * DT_S, freqs, sea_frequency_response(freqs),
                      _simulate_test1(plant, n, rng), _simulate_test2(plant, n, rng),
                      _simulate_test3(plant, n, rng), _simulate_test4(plant, n, rng))


# ---- compare ----------------------------------------------------------------------------

SKIP = int(0.5 / DT_S)           # samples: start-up transient of the motor tracking


def locked_stiffness(plant, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """(K_springs, K_gravity) (2×2, N/m on q = (x_Tr, y_Tr)) at P_Tr = 0 with the motors
    locked, by central differences of the springs' generalized force and of gravity."""
    p = plant.param_array()
    s_lock = plant.initial_state(np.zeros(2), np.zeros(2))
    Ks = np.zeros((2, 2))       # springs (incl. pretension's transverse stiffness)
    Kg = np.zeros((2, 2))       # gravity (inverted pendulum: negative)
    for c in range(2):
        sp, sm = s_lock.copy(), s_lock.copy()
        sp[2 + c] += h
        sm[2 + c] -= h
        Ks[:, c] = -(U.spring_forces(sp, p)[2] - U.spring_forces(sm, p)[2]) / (2 * h)
        Kg[:, c] = (U.gravity_q(sp[2], sp[3], p) - U.gravity_q(sm[2], sm[3], p)) / (2 * h)
    return Ks, Kg


def geometry_rows(plant) -> list[Row]:
    """Consequences of the printed geometry and parameters (eq 29, springs, 400 N/m limit)."""
    pp = plant.params
    k_a = pp.amplification
    rows = [
        Row(PAPER, "amplification (l4+d1+l7)/l3 at d1=0 (eq 29)", 3.2, k_a, "1",
            rel_tol=0.01, note="0.58/0.18 = 3.222; the paper rounds to 3.2."),
        Row(PAPER, "spring force range k * travel", 120.0,
            pp.spring_k_n_per_m * pp.spring_travel_m, "N", rel_tol=1e-9),
        Row(PAPER, "contact force limit = 400 N/m * 150 mm", 60.0,
            U.CONTACT_IMPEDANCE_LIMIT_N_PER_M * U.WORKSPACE_RADIUS_M, "N", rel_tol=1e-9),
        Row(PAPER, "F_Tr range = k_a * 60 N", 192.0, k_a * 60.0, "N", rel_tol=0.01,
            note="With the unrounded k_a = 3.222 the range is ±193.3 N."),
        Row(PAPER, "spring extension for 60 N at P_Cn (both antagonists taut)", None,
            k_a * 60.0 / (2 * pp.spring_k_n_per_m) * 1e3, "mm",
            note="k_a·60 N shared by two 4000 N/m springs: 24.2 mm, inside the ±30 mm "
                 "travel, and below every pretension l_0i (31-38 mm), so no cable slackens "
                 "in the safe force range — consistent with reading l_0i as pretension."),
    ]
    Ks, Kg = locked_stiffness(plant)
    Kq = Ks + Kg
    K_contact = np.linalg.eigvalsh(0.5 * (Kq + Kq.T)) / k_a ** 2
    rows.append(Row(PAPER, "contact stiffness, motors locked (min eig)", 400.0,
                    float(K_contact.min()), "N/m", rel_tol=0.05,
                    note=f"At P_Tr: springs {Ks[0, 0]:.0f} N/m in x (2 × 4000 N/m along the "
                         f"cable plus the pretensioned transverse cables' T/l, mostly the short "
                         f"lower ones), gravity {Kg[0, 0]:.0f} N/m (the top-heavy bar is an "
                         f"inverted pendulum); divided by k_a² = {k_a ** 2:.2f}. The paper's "
                         "400 N/m is a safety limit on the impedance the controller renders, not "
                         f"a hardware property: with the motors locked the UHP is "
                         f"{K_contact.min() / 400:.1f}x stiffer, so a safe controller must soften it."))
    return rows


def _sea_row(v: Validation, pp) -> Row:
    """Inner SEA force loop (ours; the paper gives no controller): its -3 dB bandwidth."""
    freqs, gains = v.sea_freqs_hz, v.sea_gains
    below = np.flatnonzero(gains < 1 / np.sqrt(2))
    f_bw = float("nan")
    if below.size and below[0] > 0:
        i = below[0]
        f_bw = float(np.interp(1 / np.sqrt(2), [gains[i], gains[i - 1]], [freqs[i], freqs[i - 1]]))
    return Row(PAPER, "SEA force loop -3 dB bandwidth at P_Cn (10 N, locked pantograph)", None,
               f_bw, "Hz",
               note=f"Ours: {pp.sea_bandwidth_hz:g} Hz critically damped motor-angle loop with "
                    "spring-torque feed-forward and eq-19 friction compensation; a linear "
                    "critically damped loop would give 0.64·f_n. Gains at "
                    + ", ".join(f"{f:g} Hz: {g:.2f}" for f, g in zip(freqs, gains)))


def _test1_rows(r: MotorsOnly) -> list[Row]:
    mean1, max1 = _err_stats(r.pcn_true_m, r.pcn_est_m, SKIP)
    amp_sim = float(np.ptp(r.pcn_true_m[SKIP:, 0]) / np.ptp(r.states[SKIP:, 2]))
    return [
        Row(PAPER, "test 1: motion amplification ptp(x_Cn)/ptp(x_Tr)", 3.2, amp_sim, "1",
            rel_tol=0.01, note="From the simulated trajectory; equals k_a exactly "
                               "because eq 29 is linear in (x_Tr, y_Tr)."),
        Row(PAPER, "test 1: mean P_Cn estimation error", 3.0, mean1 * 1e3, "mm",
            rel_tol=0.0, abs_tol=3.0,
            note="Paper: < 3 mm on hardware (bound). Simulation: sensor noise only."),
        Row(PAPER, "test 1: max P_Cn estimation error", 6.0, max1 * 1e3, "mm",
            rel_tol=0.0, abs_tol=6.0),
        Row(PAPER, "test 1: P_Cn motion range (max |P_Cn|)", None,
            float(np.linalg.norm(r.pcn_true_m, axis=1).max() * 1e3), "mm"),
    ]


def _test2_rows(r: LockedPantograph) -> list[Row]:
    e2 = np.abs(r.f_pot_n[SKIP:] - r.f_motor_n[SKIP:])
    return [
        Row(PAPER, "test 2: mean |F_S| error (motor model vs potentiometer)", 2.0,
            float(e2.mean()), "N", rel_tol=0.0, abs_tol=2.0,
            note="Errors concentrate at velocity reversals, where eq 19's tanh friction "
                 "(β ≈ 4200 s/rad) is evaluated at a differentiated, noisy encoder rate "
                 "while the motor is momentarily stuck (static friction)."),
        Row(PAPER, "test 2: spring force amplitude max |F_SA|", None,
            float(np.abs(r.f_pot_n[:, 0]).max()), "N"),
    ]


def _test3_rows(r: LockedMotors) -> list[Row]:
    mean3, max3 = _err_stats(r.ftr_spring_n, r.ftr_dyn_n, SKIP)
    ratio3 = float(np.ptp(r.ftr_spring_n[SKIP:, 0]) / np.ptp(r.f_user_n[SKIP:, 0]))
    return [
        Row(PAPER, "test 3: F_Tr/F_Cn range ratio (x)", 3.2, ratio3, "1", rel_tol=0.05,
            note="Range of the springs' generalized force on P_Tr over the range of the "
                 "user's force. Statically Q_s = G_q + k_a F_Cn: the spring force also "
                 "carries the inverted-pendulum gravity load G_q, which grows with the "
                 "displacement and so widens the F_Tr range beyond k_a (3.22) — the "
                 "printed 3.2 is the kinematic ratio, not what the springs see."),
        Row(PAPER, "test 3: mean F_Tr error (springs vs sensor+dynamics)", 5.0, mean3, "N",
            rel_tol=0.0, abs_tol=5.0),
        Row(PAPER, "test 3: max F_Tr error / 192 N", 10.0, max3 / 192.0 * 100, "%",
            rel_tol=0.0, abs_tol=10.0),
        Row(PAPER, "test 3: peak contact force |F_Cn|", None,
            float(np.linalg.norm(r.f_user_n, axis=1).max()), "N"),
        Row(PAPER, "test 3: max |spring extension|", None,
            float(np.abs(r.spring_ext_m).max() * 1e3), "mm",
            note="Must stay within the ±30 mm travel."),
    ]


def _test4_rows(r: WholeSystem) -> list[Row]:
    mean4, max4 = _err_stats(r.pcn_true_m, r.pcn_est_m, SKIP)
    fmean4, _ = _err_stats(r.ftr_spring_n, r.ftr_dyn_n, SKIP)
    return [
        Row(PAPER, "test 4: mean P_Cn estimation error", 3.0, mean4 * 1e3, "mm",
            rel_tol=0.0, abs_tol=3.0),
        Row(PAPER, "test 4: max P_Cn estimation error", 10.0, max4 * 1e3, "mm",
            rel_tol=0.0, abs_tol=10.0),
        Row(PAPER, "test 4: mean F_Tr error / 192 N", 10.0, fmean4 / 192.0 * 100, "%",
            rel_tol=0.0, abs_tol=10.0),
        Row(PAPER, "test 4: peak contact force |F_Cn|", None,
            float(np.linalg.norm(r.f_user_n, axis=1).max()), "N"),
    ]


def compare(v: Validation, plant=None) -> list[Row]:
    """All rows: geometry, the SEA loop, then tests 1-4 (bounds as in the module docstring)."""
    plant = plant or U.UHP()
    return (geometry_rows(plant) + [_sea_row(v, plant.params)] + _test1_rows(v.test1)
            + _test2_rows(v.test2) + _test3_rows(v.test3) + _test4_rows(v.test4))


# ---- figures ----------------------------------------------------------------------------

def _fig_series(path: Path, t, series, ylabel: str) -> None:
    """One panel per ``(title, [(y, label, style), ...])``, stacked, sharing ``t``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f, axs = plt.subplots(len(series), 1, figsize=(7, 2.4 * len(series)), sharex=True)
    for ax, (title, curves) in zip(np.atleast_1d(axs), series):
        for y, lab, st in curves:
            ax.plot(t[::4], y[::4], st, label=lab, lw=1.0)   # 250 Hz is plenty to plot
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axs)[-1].set_xlabel("t [s]")
    f.tight_layout()
    save_figure(f, path, dpi=90)
    plt.close(f)


def figures(v: Validation, out_dir: Path) -> None:
    """Figs. 15-19: each test's two estimates of the same quantity, per axis."""
    t, r1, r2, r3, r4 = v.t_s, v.test1, v.test2, v.test3, v.test4
    _fig_series(out_dir / "fig15_kinematics.png", t,
                [(f"test 1: {c}_Cn", [(r1.pcn_true_m[:, i] * 1e3, "true", "k-"),
                                      (r1.pcn_est_m[:, i] * 1e3, "estimated", "r--")])
                 for i, c in enumerate("xy")], "mm")
    _fig_series(out_dir / "fig16_sea_forces.png", t,
                [(f"test 2: F_S{c}", [(r2.f_pot_n[:, i], "k n (potentiometer)", "k-"),
                                      (r2.f_motor_n[:, i], "motor model eqs 19/23", "r--")])
                 for i, c in enumerate("AB")], "N")
    _fig_series(out_dir / "fig17_pantograph_forces.png", t,
                [(f"test 3: F_Tr,{c}", [(r3.ftr_spring_n[:, i], "springs eq 27", "k-"),
                                        (r3.ftr_dyn_n[:, i], "sensor + eq 52", "r--")])
                 for i, c in enumerate("xy")], "N")
    _fig_series(out_dir / "fig18_whole_kinematics.png", t,
                [(f"test 4: {c}_Cn", [(r4.pcn_true_m[:, i] * 1e3, "true", "k-"),
                                      (r4.pcn_est_m[:, i] * 1e3, "estimated", "r--")])
                 for i, c in enumerate("xy")], "mm")
    _fig_series(out_dir / "fig19_whole_forces.png", t,
                [(f"test 4: F_Tr,{c}", [(r4.ftr_spring_n[:, i], "springs eq 27", "k-"),
                                        (r4.ftr_dyn_n[:, i], "sensor + eq 52", "r--")])
                 for i, c in enumerate("xy")], "N")


def run(out_dir: Path, duration_s: float = DURATION_S) -> list[Row]:
    """All rows and Figs. 15-19; ``duration_s`` (default two 5 s periods) shortens the
    four tests for smoke tests."""
    _check_duration(duration_s, "run")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    v = simulate_validation(duration_s)
    rows = compare(v)
    figures(v, out_dir)
    return rows
