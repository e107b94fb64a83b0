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
def spastic_force(xdot, reflex, catch, above, gain, threshold, tau_s, catch_force,
                  catch_tau_s, dt):
    """Update the reflex/catch states (in place) and return the spastic force."""
    m = xdot.shape[0]
    out = np.empty(m)
    a_r = dt / tau_s
    if a_r > 1.0:
        a_r = 1.0
    a_c = np.exp(-dt / catch_tau_s)
    for i in range(m):
        v = xdot[i]
        excess = abs(v) - threshold
        sgn = 1.0 if v > 0.0 else -1.0
        if excess > 0.0:
            if above[i] == 0.0:
                catch[i] = -sgn * catch_force[i]
            else:
                catch[i] *= a_c
            above[i] = 1.0
            target = -sgn * gain[i] * excess
        else:
            catch[i] = 0.0
            above[i] = 0.0
            target = 0.0
        reflex[i] += a_r * (target - reflex[i])
        out[i] = reflex[i] + catch[i]
    return out
