"""Wrong intent: episodes in which the patient pushes toward a target off the path *(ours)*.

A two-state Markov process in continuous time: episodes start with hazard ``λ``
(``wrong_intent_rate_per_s``) and end with hazard ``1/T_w`` (mean duration
``wrong_intent_duration_s``, exponentially distributed). Each step uses one standard
normal ξ turned into a uniform ``u = Φ(ξ)`` and switches when ``u < rate·dt``. At onset the
offset direction is a random normal vector with its component along the desired velocity
removed (so the wrong target lies *beside* the path, which is what the region
controller's projecting and canceling regions exist for), scaled to
``wrong_intent_offset`` (pu = cm | deg). The patient's target becomes ``x_d + offset``
for the whole episode, in both the intrinsic and the delayed voluntary loop.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def wrong_intent_update(on, offset, xi_u, xi_dir, xd_des, rate, duration_s, dist, dt):
    """Switch the episode state; at onset write a new ``offset`` (in place). Returns on."""
    u = 0.5 * (1.0 + math.erf(xi_u / math.sqrt(2.0)))
    m = offset.shape[0]
    if on == 0.0:
        if u < rate * dt:
            on = 1.0
            vn2 = 0.0
            for i in range(m):
                vn2 += xd_des[i] * xd_des[i]
            d = xi_dir.copy()
            if vn2 > 1e-12:
                proj = 0.0
                for i in range(m):
                    proj += d[i] * xd_des[i]
                for i in range(m):
                    d[i] -= proj / vn2 * xd_des[i]
            n = np.sqrt(np.sum(d * d))
            if n < 1e-9:          # degenerate draw: fall back to the raw direction
                d = xi_dir.copy()
                n = np.sqrt(np.sum(d * d)) + 1e-300
            for i in range(m):
                offset[i] = dist * d[i] / n
    else:
        if u < dt / duration_s:
            on = 0.0
            for i in range(m):
                offset[i] = 0.0
    return on
