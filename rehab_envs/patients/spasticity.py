"""Spasticity: velocity-dependent stretch-reflex resistance above a threshold, with a catch.

Clinical definition (Lance 1980): a velocity-dependent increase in tonic stretch reflexes;
the Tardieu scale grades the *catch* — an abrupt resistance at some speed of passive
stretch, followed by release. Per coordinate i (interaction coordinates stand in for the
stretched muscle group; both directions stretch one antagonist) *(ours)*::

    excess_i = max(|ẋ_i| − v_th, 0)
    reflex:  r_i ← r_i + dt/τ_r · (−sign(ẋ_i) k_i excess_i − r_i)        first-order reflex
    catch:   on the step where excess_i becomes > 0:  c_i = −sign(ẋ_i) C_i
             while excess_i > 0:  c_i ← c_i e^{−dt/τ_c}  (release);  excess_i = 0 ⇒ c_i = 0
    f_sp,i = r_i + c_i

``k_i = spastic_gain × capacity_healthy,i / pu`` (force per coordinate unit of velocity),
``C_i = catch_frac × capacity_healthy,i``, ``v_th = spastic_threshold × pu``. The force
opposes the velocity, so it only dissipates energy, and it is exactly zero for a patient
who never exceeds the threshold.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def spastic_1d(v, reflex, catch, above, gain, threshold, a_r, a_c, catch_force):
    """One coordinate; ``a_r = min(dt/τ_r, 1)``, ``a_c = e^{−dt/τ_c}``.
    Returns (reflex, catch, above, force)."""
    excess = abs(v) - threshold
    sgn = 1.0 if v > 0.0 else -1.0
    if excess > 0.0:
        if above == 0.0:
            catch = -sgn * catch_force
        else:
            catch *= a_c
        above = 1.0
        target = -sgn * gain * excess
    else:
        catch = 0.0
        above = 0.0
        target = 0.0
    reflex += a_r * (target - reflex)
    return reflex, catch, above, reflex + catch


@njit(cache=True)
def spastic_factors(tau_s, catch_tau_s, dt):
    return min(dt / tau_s, 1.0), np.exp(-dt / catch_tau_s)


@njit(cache=True)
def spastic_force(xdot, reflex, catch, above, gain, threshold, tau_s, catch_force,
                  catch_tau_s, dt):
    """Update the reflex/catch states (in place) and return the spastic force."""
    m = xdot.shape[0]
    out = np.empty(m)
    a_r, a_c = spastic_factors(tau_s, catch_tau_s, dt)
    for i in range(m):
        reflex[i], catch[i], above[i], out[i] = spastic_1d(
            xdot[i], reflex[i], catch[i], above[i], gain[i], threshold, a_r, a_c, catch_force[i])
    return out
