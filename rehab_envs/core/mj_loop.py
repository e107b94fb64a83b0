"""The MuJoCo backend's loop compiled: controller, patient and ``mj_step`` in one call.

The MuJoCo backend used to run its 1 kHz loop in Python: per step a call of the compiled
``control_step``, the plant's ``mujoco_apply``, ``mujoco.mj_step`` and ``mujoco_state`` —
about 20 µs of interpreter and binding overhead around a 7-20 µs RK4 step. Here the same
sequence runs in one numba function per action period, calling MuJoCo's C API through
ctypes function pointers (``mj_step``, ``mj_applyFT``, ``mj_jacSite`` of the ``libmujoco``
the ``mujoco`` package ships) on the model and data the Python bindings own.

A plant opts in by providing two kernels (``Plant.mujoco_kernels``)::

    mj_apply(fns, mp, dp, mj, u, f_h, plant_p)     # writes data.ctrl / data.qfrc_applied
    mj_state(fns, mp, dp, mj, plant_p) -> s        # the plant state from data

``fns`` is :data:`MJ_FUNCTIONS` (ctypes pointers, passed as arguments so the compiled code
can be disk-cached: a pointer baked in as a constant could not), ``mp``/``dp`` the
addresses of ``mjModel``/``mjData``, and ``mj`` the tuple of views into ``mjData`` and the
plant's integer ids built by :func:`mj_views`:
``(qpos, qvel, ctrl, qfrc_applied, site_xpos, ids, jac)`` — ``ids`` an int64 array the plant
fills (``Plant.mujoco_ids(model)``: site, body, joint addresses), ``jac`` a (3, nv) scratch
array. The kernels do what the Python methods ``mujoco_apply``/``mujoco_state`` do, with
the same MuJoCo calls, so the trajectories agree with the Python path to rounding
(``tests/test_mj_loop.py``).
"""
from __future__ import annotations

import ctypes
import importlib.util
import sys
from pathlib import Path

import numpy as np
from numba import njit

from rehab_envs.core.kernel import _SLOTS, _WORK, kernel_import_path, step_into_source
from rehab_envs.io import atomic_write_text

_LIB = None


def _library():
    global _LIB
    if _LIB is None:
        import mujoco
        libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
        if not libs:
            raise RuntimeError(f"no libmujoco.so* next to {mujoco.__file__}: the compiled "
                               f"MuJoCo loop needs the library the mujoco package ships")
        _LIB = ctypes.CDLL(str(libs[-1]))
    return _LIB


def mj_functions():
    """``(mj_step, mj_applyFT, mj_jacSite)`` as ctypes pointers with pointer arguments
    declared as 64-bit integers (the addresses numba passes)."""
    lib = _library()
    u64, c_int = ctypes.c_uint64, ctypes.c_int
    step = lib.mj_step
    step.argtypes, step.restype = [u64, u64], None
    apply_ft = lib.mj_applyFT
    # (m, d, force[3], torque[3], point[3], body, qfrc_target[nv])
    apply_ft.argtypes, apply_ft.restype = [u64, u64, u64, u64, u64, c_int, u64], None
    jac_site = lib.mj_jacSite
    # (m, d, jacp[3*nv] or NULL, jacr[3*nv] or NULL, site)
    jac_site.argtypes, jac_site.restype = [u64, u64, u64, u64, c_int], None
    return step, apply_ft, jac_site


def mj_views(model, data, ids) -> tuple:
    """The ``mj`` tuple of the kernels: views into ``data`` (they stay valid as long as
    ``data`` lives), the plant's ids and a (3, nv) scratch Jacobian."""
    return (data.qpos, data.qvel, data.ctrl, data.qfrc_applied, data.site_xpos,
            np.ascontiguousarray(ids, dtype=np.int64), np.zeros((3, model.nv)))


# ---- helpers for the plants' kernels --------------------------------------------------------

@njit(cache=True)
def mj_point_force(fns, mp, dp, mj, f, site, body):
    """Add the force ``f`` (2 or 3 components, z = 0 if 2) at site ``site`` of ``body`` to
    ``qfrc_applied``: ``mj_applyFT(m, d, f, 0, site_xpos[site], body, qfrc_applied)``, what
    the plants' Python ``mujoco_apply`` calls."""
    f3 = np.zeros(3)
    for i in range(f.shape[0]):
        f3[i] = f[i]
    torque = np.zeros(3)
    point = mj[4][site].copy()
    fns[1](mp, dp, f3.ctypes.data, torque.ctypes.data, point.ctypes.data, body,
           mj[3].ctypes.data)


@njit(cache=True)
def mj_site_velocity(fns, mp, dp, mj, site):
    """Linear velocity of site ``site``: ``mj_jacSite`` into the scratch Jacobian, times
    ``qvel``."""
    jac, qvel = mj[6], mj[1]
    fns[2](mp, dp, jac.ctypes.data, 0, site)
    v = np.zeros(3)
    for r in range(3):
        acc = 0.0
        for c in range(qvel.shape[0]):
            acc += jac[r, c] * qvel[c]
        v[r] = acc
    return v


_SOURCE = """
import numpy as np
from numba import njit

from {loop} import _first_step, {slots}
from {apply_mod} import {apply_name} as plant_mj_apply
from {state_mod} import {state_name} as plant_mj_state


@njit(cache=True)
def run_mujoco(s, t0, dt, n_sub, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p,
               pat_mem, noise, n_pat_noise, F_prev, log, fns, mp, dp, mj):
    # the Python path of Simulation.run (MuJoCo backend), compiled: (s, F_prev, n_done);
    # the control step's work arrays allocated by its first step, as in the loop's run
    F_last = F_prev.copy()
    if n_sub <= 0:
        return s, F_last, 0
    ({work}) = _first_step(t0, s, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p,
                          pat_mem, noise[0], n_pat_noise, F_last, dt, log[0])
    for k in range(n_sub):
        if k > 0:
            t = t0 + k * dt
            noise_row = noise[k]
            log_row = log[k]{step}
        plant_mj_apply(fns, mp, dp, mj, u, f_h, plant_p)
        fns[0](mp, dp)
        s_new = plant_mj_state(fns, mp, dp, mj, plant_p)
        if not np.all(np.isfinite(s_new)):
            return s, F_last, k
        s = s_new
        for j in range(F_last.shape[0]):
            F_last[j] = F_eff[j]
    return s, F_last, n_sub
"""

_MODULES: dict = {}


def make_mujoco_runner(loop_module, apply_kernel, state_kernel):
    """The module with ``run_mujoco`` for a loop module and a plant's two MuJoCo kernels."""
    (am, an), (sm, sn) = (kernel_import_path(apply_kernel, "mj_apply"),
                          kernel_import_path(state_kernel, "mj_state"))
    key = (loop_module.__name__, am, an, sm, sn)
    if key in _MODULES:
        return _MODULES[key]
    import hashlib
    text = ("# Generated by rehab_envs.core.mj_loop.make_mujoco_runner: do not edit.\n"
            + _SOURCE.format(loop=loop_module.__name__, apply_mod=am, apply_name=an,
                             state_mod=sm, state_name=sn, slots=", ".join(_SLOTS),
                             work=_WORK, step=step_into_source(12, "F_last")))
    tag = hashlib.sha256(text.encode()).hexdigest()[:8]
    stem = loop_module.__name__.replace("rehab_loop_", "rehab_mjloop_", 1) + f"_{tag}"
    path = Path(loop_module.__file__).with_name(stem + ".py")
    if not path.exists() or path.read_text() != text:
        atomic_write_text(path, text)
    spec = importlib.util.spec_from_file_location(stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[stem] = module
    spec.loader.exec_module(module)
    _MODULES[key] = module
    return module
