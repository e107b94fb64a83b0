"""Voluntary intent: what the patient tries to do before impairment limits it *(ours)*.

The patient follows the task's desired motion with an internal controller in interaction
coordinates (per coordinate i, ``e = x_target − x``, ``ė = ẋ_d − ẋ``)::

    f_int = ff·D0 ẍ_d                               feed-forward (internal model)
          + D0 (ω_i² e(t)   + 2ζω_i ė(t))            intrinsic impedance, no delay
          + D0 (ω_v² e(t−τ) + 2ζω_v ė(t−τ))          voluntary PD on the perceived error

- *Internal model* ``D0``: the diagonal of the plant's task-space inertia at the task's
  start posture (``plant.kernels.model``). Gains are set as natural frequencies on it, so
  one parameter set means the same on a 2-kg hand plant and a 0.1-kg·m² joint. Gravity is
  not in the internal model (every controller of the suite compensates it).
- *Why two loops*: a double integrator under a delayed PD (``K_p = D0 ω²``, ζ = 1) has
  gain crossover at 2.06 ω and phase margin 76.3° − 2.06 ωτ (rad → deg), so it drops
  below 30° at ω ≈ 0.39/τ and is unstable beyond ω ≈ 0.65/τ — 2 and 3.2 rad/s for
  τ = 0.2 s, far below human tracking bandwidth. Humans are stable because muscle visco-elasticity about the
  commanded (equilibrium) trajectory acts without delay (equilibrium-point control,
  Flash 1987; Shadmehr & Mussa-Ivaldi); the delayed loop only corrects. With ω_i = 2π·1 Hz,
  ω_v = 2π·0.5 Hz is stable for τ up to 0.3 s (checked by simulation in the tests).
- *Reaction delay* τ: a ring buffer of the perceived (e, ė) in the patient memory; the
  delay is ``round(τ/dt)`` steps, resolved exactly for dt ≥ :data:`DT_MIN_S`
  (longer delays saturate at the buffer length).
- *Motor noise*: signal-dependent (Harris & Wolpert 1998), ``f ← f (1 + σ n)`` with ``n`` an
  Ornstein–Uhlenbeck process of unit variance and correlation time τ_n, discretised
  exactly (``n ← a n + √(1−a²) ξ``, ``a = e^{−dt/τ_n}``) so its effect does not depend on dt.
- *Capacity*: the intent is mapped to the patient's joints, ``τ = J_hᵀ f`` (the plant's
  ``human_jacobian``: the arm's J_3 on the five-bar, the identity on end-point plants and on
  NTUH-ARM, whose coordinates are the joints), clipped per joint to
  ``±capacity_j · (1 − M_F,j)`` with ``capacity = plant.human_joint_capacity × strength``
  (``plant.human_capacity`` where the plant has no arm model) and ``1 − M_F`` the fatigue
  model's residual capacity, and mapped back, ``f = J_h^{-T} τ``. So the hand force a
  five-bar patient can produce depends on the arm's posture. Strength 0 ⇒ no voluntary
  force at all.
"""
from __future__ import annotations

import numpy as np
from numba import njit

#: smallest control step at which the reaction delay is resolved exactly
DT_MIN_S = 2.5e-4


def buffer_length(delay_s: float) -> int:
    return int(np.ceil(delay_s / DT_MIN_S)) + 2


@njit(cache=True)
def delay_index(head, buf_len, delay_s, dt):
    """Ring-buffer row written ``round(τ/dt)`` steps ago (capped at buf_len − 1) and the
    next write row."""
    n_d = int(delay_s / dt + 0.5)
    if n_d > buf_len - 1:
        n_d = buf_len - 1
    r = head - n_d
    if r < 0:
        r += buf_len
    nxt = head + 1
    if nxt >= buf_len:
        nxt = 0
    return r, nxt


@njit(cache=True)
def perceive_delayed(e, ed, buf, head, buf_len, delay_s, dt):
    """Write (e, ė) into the ring buffer at ``head``; return the values ``round(τ/dt)``
    steps old and the next head. ``buf`` is a flat view of ``buf_len × 2m`` floats (row
    = [e (m), ė (m)]); the kernel does the same per coordinate without temporaries."""
    m = e.shape[0]
    r, nxt = delay_index(head, buf_len, delay_s, dt)
    e_d, ed_d = np.empty(m), np.empty(m)
    for i in range(m):
        buf[head * 2 * m + i] = e[i]
        buf[head * 2 * m + m + i] = ed[i]
    for i in range(m):
        e_d[i] = buf[r * 2 * m + i]
        ed_d[i] = buf[r * 2 * m + m + i]
    return e_d, ed_d, nxt


@njit(cache=True)
def intent_1d(e, ed, e_del, ed_del, xdd_d, mass, w_i, w_v, zeta, ff_gain):
    """Feed-forward + undelayed intrinsic impedance + delayed voluntary PD, one coordinate."""
    return mass * (ff_gain * xdd_d + w_i * w_i * e + 2.0 * zeta * w_i * ed
                   + w_v * w_v * e_del + 2.0 * zeta * w_v * ed_del)


@njit(cache=True)
def intent_force(e, ed, e_del, ed_del, xdd_d, mass, w_i, w_v, zeta, ff_gain):
    """:func:`intent_1d` for every coordinate."""
    m = e.shape[0]
    f = np.empty(m)
    for i in range(m):
        f[i] = intent_1d(e[i], ed[i], e_del[i], ed_del[i], xdd_d[i], mass[i], w_i, w_v, zeta,
                         ff_gain)
    return f


@njit(cache=True)
def ou_factors(tau_s, dt):
    """Exact OU discretisation ``n ← a n + b ξ`` with unit stationary variance."""
    a = np.exp(-dt / tau_s)
    return a, np.sqrt(1.0 - a * a)


@njit(cache=True)
def motor_noise(f, state, xi, frac, tau_s, dt):
    """Signal-dependent OU noise ``f (1 + σ n)``; updates ``state`` in place."""
    a, b = ou_factors(tau_s, dt)
    m = f.shape[0]
    out = np.empty(m)
    for i in range(m):
        state[i] = a * state[i] + b * xi[i]
        out[i] = f[i] * (1.0 + frac * state[i])
    return out


@njit(cache=True)
def clip_1d(f, limit):
    return min(max(f, -limit), limit)
