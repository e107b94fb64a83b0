"""The papers' own human-force profiles, kept verbatim for reproduction.

- :class:`PengDisturbance`: peng eqs 27-28, a hand force perpendicular to the circle's
  desired velocity, ``F_h = A(t) [cos(2πt/T_d), sin(2πt/T_d)]`` with
  ``A(t) = 5 sin(4πt/T_d)`` N (so ``F_hᵀ Ẋ_d = 0``; maximum 5 N, period T_d/2 = 4 s).
- :class:`ConstantForce`: zhang2015 §V-A, a constant force ``f_h``;
  :class:`ZhangConstantForce` is the paper's ``0.08·[10, 10, 10] = [0.8, 0.8, 0.8]`` N.
- :class:`NoForce`: a passive patient (the arm's inertia is in the plant, its force is 0).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Patient
from rehab_envs.core.layout import Entry, Layout

#: ``pat_p`` of :func:`peng_force` (declared once, core/layout.py)
PENG_PARAMS = Layout((Entry("amplitude", 1, "N", "peak of A(t)"), Entry("period", 1, "s", "T_d")))
_P = PENG_PARAMS.index("PengParams")      # offsets (ints, frozen by numba)


@njit(cache=True)
def peng_force(t, x, xd, des, F_robot, J_h, pat_p, mem, noise, dt, f=None, diag=None):
    """peng eqs 27-28; ``pat_p`` as :data:`PENG_PARAMS` (amplitude N, period T_d s)."""
    w = 2.0 * np.pi / pat_p[_P.period]
    a = pat_p[_P.amplitude] * np.sin(2.0 * w * t)
    if f is None:
        f = np.empty(2)
    if diag is None:
        diag = np.empty(0)
    f[0] = a * np.cos(w * t)
    f[1] = a * np.sin(w * t)
    return f, diag


@njit(cache=True)
def constant_force(t, x, xd, des, F_robot, J_h, pat_p, mem, noise, dt, f=None, diag=None):
    """``pat_p`` is the force itself (interaction coordinates)."""
    if f is None:
        f = np.empty(pat_p.shape[0])
    if diag is None:
        diag = np.empty(0)
    f[:] = pat_p
    return f, diag


class PengDisturbance(Patient):
    """Peng et al.'s perpendicular sinusoidal disturbance (peng eqs 27-28)."""

    name = "peng"
    force = staticmethod(peng_force)
    n_noise = 0
    diag_names: tuple[str, ...] = ()

    def __init__(self, amplitude_n: float = 5.0, period_s: float = 8.0):
        self.amplitude_n = float(amplitude_n)
        self.period_s = float(period_s)

    def reset(self, rng, plant, task):
        if plant.dim != 2:
            raise ValueError(f"patient 'peng' is a planar hand force (m = 2); plant "
                             f"'{plant.name}' has m = {plant.dim}")
        p = PENG_PARAMS.pack(dict(amplitude=self.amplitude_n, period=self.period_s))
        return p, np.zeros(0), {"profile": "peng", "amplitude_n": self.amplitude_n,
                                "period_s": self.period_s}


class ConstantForce(Patient):
    """A constant interaction force (Zhang & Cheah, zhang2015 §V-A)."""

    name = "constant"
    force = staticmethod(constant_force)
    n_noise = 0
    diag_names: tuple[str, ...] = ()

    def __init__(self, force):
        self.f = np.asarray(force, dtype=float)
        if self.f.ndim != 1 or not np.all(np.isfinite(self.f)):
            raise ValueError(f"patient 'constant': force must be a finite vector, got {force!r}")

    def reset(self, rng, plant, task):
        if self.f.shape[0] != plant.dim:
            raise ValueError(f"patient 'constant': force has {self.f.shape[0]} components, "
                             f"plant '{plant.name}' has m = {plant.dim}")
        return self.f.copy(), np.zeros(0), {"profile": "constant", "force": self.f.tolist()}


class NoForce(ConstantForce):
    name = "none"

    def __init__(self):
        self.f = None

    def reset(self, rng, plant, task):
        return np.zeros(plant.dim), np.zeros(0), {"profile": "none"}


class ZhangConstantForce(ConstantForce):
    """Zhang & Cheah's §V-A interference, ``f_h = 0.08·[10, 10, 10]`` N on the 3-D RRR."""

    name = "zhang"

    def __init__(self, force=(0.8, 0.8, 0.8)):
        super().__init__(force)
