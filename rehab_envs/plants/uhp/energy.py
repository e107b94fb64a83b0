"""Plain-numpy reference quantities (tests, MuJoCo mapping): element kinematics and energies."""
from __future__ import annotations

import numpy as np

from rehab_envs.plants.uhp.params import _P_G, _P_IM, _P_K, _P_L, _P_L0, _P_MASS
from rehab_envs.plants.uhp.sea import spring_kinematics, transmission_point
from rehab_envs.plants.uhp.pantograph import theta_of_q, _elements, _panto


# ---- plain-numpy reference quantities (tests, MuJoCo mapping) ----------------------------

def element_kinematics(s, p):
    """World COM positions (5, 3), velocities (5, 3), body-frame ω (5, 3), Ib (5, 3)."""
    s = np.asarray(s, float)
    l3 = p[_P_L + 2]
    al, ph = theta_of_q(s[2], s[3], l3)
    a_, b_, da, db, c0, c1, G0, G1, A, Ad, t0, t1, det = _panto(s[2], s[3], s[6], s[7], p)
    rho, drho, psi, dpsi, Ib = _elements(ph, p)
    sa, ca = np.sin(al), np.cos(al)
    pos = np.zeros((5, 3))
    vel = np.zeros((5, 3))
    wb = np.zeros((5, 3))
    for k in range(5):
        y, w = rho[k]
        pos[k] = (w * sa, y, l3 + w * ca)
        dy, dw = drho[k] * t1
        vel[k] = (dw * sa + w * ca * t0, dy, dw * ca - w * sa * t0)
        wb[k] = (dpsi[k] * t1, t0 * np.cos(psi[k]), -t0 * np.sin(psi[k]))
    return pos, vel, wb, Ib


def kinetic_energy_elements(s, p) -> float:
    """Σ ½ m v² + ½ ωᵀ I ω over E1..E5 and the motors (eq 43)."""
    pos, vel, wb, Ib = element_kinematics(s, p)
    m = p[_P_MASS:_P_MASS + 5]
    ke = 0.5 * float(np.sum(m * np.sum(vel ** 2, axis=1)) + np.sum(Ib * wb ** 2))
    ke += 0.5 * float(p[_P_IM] * s[4] ** 2 + p[_P_IM + 1] * s[5] ** 2)
    return ke


def potential_energy(s, p) -> float:
    """Gravity (eq 44) plus spring energy ½ k max(l_0 + n, 0)² (minus the preload energy)."""
    pos, _, _, _ = element_kinematics(s, p)
    m = p[_P_MASS:_P_MASS + 5]
    ug = float(np.sum(m * p[_P_G] * pos[:, 2]))
    n, _, _, _ = spring_kinematics(transmission_point(s[2], s[3], p), np.asarray(s[0:2], float), p)
    e = np.maximum(p[_P_L0:_P_L0 + 4] + n, 0.0)
    return ug + 0.5 * p[_P_K] * float(np.sum(e ** 2))
