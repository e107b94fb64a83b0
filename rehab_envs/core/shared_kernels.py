"""Kernels several components share (kernel ABI of :mod:`rehab_envs.core.kernel`).

Module-level ``@njit(cache=True)`` functions, so a plant can use them directly in its
:class:`~rehab_envs.core.components.PlantKernels` and the generated loop imports them by
name.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def ideal_measure(s, f_h, p, noise, f_meas=None):
    """``measure`` of a plant with an ideal force sensor: the patient's force itself."""
    if f_meas is None:
        f_meas = np.empty(f_h.shape[0])
    f_meas[:] = f_h
    return f_meas


@njit(cache=True)
def cross3(a, b):
    """a × b of two 3-vectors."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out
