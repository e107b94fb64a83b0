"""Slacking: effort adapts as a greedy error–effort trade-off with forgetting.

Emken, Benitez, Sideris, Bobrow & Reinkensmeyer (2007, J Neurophysiol 97:3997) model
trial-to-trial motor adaptation as the CNS greedily minimising, on every trial, a cost
``J = λ_e e² + λ_u u²`` of kinematic error and effort; the minimiser is the linear update

    u_{i+1} = f u_i + g e_i          (f < 1: forgetting, from the effort weight)

so that effort decays when the error is small (e.g. because a robot removes it) and grows
back when the error returns — slacking, the phenomenon assist-as-needed exists for.

Here ``u`` is the patient's *effort gain* γ ∈ [γ_min, 1], which multiplies the whole
voluntary intent. With the normalised perceived error ``ê = ‖e(t−τ)‖ / e_full`` and
``g = 1 − f`` the steady state is ``γ* = clip(ê, γ_min, 1)``: full effort is worth it once
the error reaches ``e_full`` (``slack_error_full``, in cm | deg).

Continuous form (what the kernel integrates, rate ``k = slack_rate_per_s``)::

    dγ/dt = −k (γ − γ*(ê(t)))

discretised exactly for ê held over the step: ``γ ← a γ + (1 − a) γ*``, ``a = e^{−k dt}``.

Per-trial form: over a trial of duration T with constant ê this is exactly Emken's update
``γ_{i+1} = f γ_i + (1 − f) γ*`` with forgetting factor ``f = e^{−k T}``; a per-trial
(f, T) pair converts to ``k = −ln f / T``. The update runs online, every control step,
because a policy acts within an episode and must see the effort respond to its
assistance.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def effort_update(effort, err_norm, err_full, rate, effort_min, dt):
    """One step of ``dγ/dt = −k (γ − clip(‖e‖/e_full, γ_min, 1))`` (exact for held ‖e‖)."""
    target = err_norm / err_full
    if target > 1.0:
        target = 1.0
    if target < effort_min:
        target = effort_min
    a = np.exp(-rate * dt)
    return a * effort + (1.0 - a) * target


def forgetting_factor(rate_per_s: float, trial_s: float) -> float:
    """Emken's per-trial forgetting factor f equivalent to ``rate_per_s`` over ``trial_s``."""
    return float(np.exp(-rate_per_s * trial_s))
