"""Tremor: a band-limited involuntary oscillation at 4–12 Hz *(ours)*.

Per coordinate, a sinusoid whose phase drifts as a Wiener process::

    f_tr,i = A_i sin φ_i,     φ_i ← φ_i + 2π f_0 dt + √(2 D dt) ξ_i

A phase-diffusing oscillator has a Lorentzian power spectrum centred exactly at f_0 with
half width at half maximum D rad/s, i.e. a full width ``B = D/π`` Hz; the kernel uses
``D = π B`` with ``B = tremor_bandwidth_hz``. Initial phases are drawn at reset from the
env's generator (coordinates independent, so the hand traces a wandering ellipse).
``A_i = tremor_amplitude_frac × plant.human_capacity_i``: tremor is involuntary and does not
scale with strength or effort.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def tremor_1d(phase, xi, amp, dphase, sigma):
    """One coordinate: ``φ ← φ + 2π f_0 dt + σ ξ`` (σ = √(2 D dt)); returns (φ, A sin φ)."""
    phase = phase + dphase + sigma * xi
    if phase > 2.0 * np.pi:
        phase -= 2.0 * np.pi
    return phase, amp * np.sin(phase)


@njit(cache=True)
def tremor_force(phase, xi, amp, freq_hz, diffusion, dt):
    """Advance the phases (in place) and return the tremor force."""
    m = phase.shape[0]
    out = np.empty(m)
    s = np.sqrt(2.0 * diffusion * dt)
    for i in range(m):
        phase[i], out[i] = tremor_1d(phase[i], xi[i], amp[i], 2.0 * np.pi * freq_hz * dt, s)
    return out
