"""The 1 kHz inner loop and the kernel ABI every component implements.

Why a fixed ABI: the controller + patient + physics loop runs 1,000 times per simulated
second and dominates training time. Numpy's per-call overhead on 2x2 math (tens of µs per
step) would make it 10x slower than MuJoCo itself, so every hot-path function is a pure
``numba.njit`` function of float64 arrays, passed as a first-class function to
:func:`run_substeps`. The same functions are ordinary callables from Python, which is how
the tests exercise them one by one (``NUMBA_DISABLE_JIT=1`` turns them into plain Python).

Conventions (m = interaction dimension, n_s = plant state size, n_u = actuator count):

Task
    ``desired(t, task_p) -> des`` with ``des = [x_d (m), xdot_d (m), xddot_d (m)]``.

Plant (state ``s`` is the plant's own vector, opaque to controllers)
    ``observe(s, plant_p) -> (x (m), xdot (m))``   true interaction coordinates.
    ``model(s, p) -> (x, xdot, D (m,m), C (m,m), G (m))``   task-space model
        ``D xddot + C xdot + G = F`` evaluated with parameter array ``p``; controllers call
        it with ``model_p``, which may differ from the true ``plant_p`` (model error, or a
        part of the system left out).
    ``regressor(s, v, a, p) -> Y (m, n_theta)`` with ``Y @ theta(p) = D a + C v + G``
        (``C`` evaluated at the true ``xdot``); plants without one return shape (m, 0).
    ``actuate(s, F_cmd, plant_p) -> (u (n_u), F_eff (m))``   actuator commands after
        limits (saturation, SEA force loop, joint mapping) and the interaction-coordinate
        force they actually produce.
    ``deriv(s, u, f_h, plant_p) -> sdot (n_s)``   forward dynamics with actuator command
        ``u`` and the patient's force ``f_h`` (interaction coordinates) held.
    ``measure(s, f_h, plant_p, noise) -> f_meas (m)``   the interaction force the
        controller sees (sensor model; ``noise`` is a row of standard normals).

Controller (``mem`` is the controller's explicit memory, updated in place)
    ``control(t, s, des, f_meas, assist, ctrl_p, mem, dt, model, regressor, model_p)
        -> (F_cmd (m), diag (n_cd))``
    ``assist`` holds the physical assistance parameters chosen by the policy.

Patient (``mem`` likewise)
    ``force(t, x, xdot, des, F_robot, pat_p, mem, noise, dt) -> (f_h (m), diag (n_pd))``
    ``F_robot`` is the robot's interaction force of the previous step (what the patient
    feels); ``noise`` is a row of standard normals drawn from the env's seeded generator.

Caching: functions that take other kernels as arguments (``rk4``, ``control_step``,
``run_substeps`` and every controller's ``control``) must be plain ``@njit`` — numba's disk
cache cannot pickle a specialisation on a function type ("underlying object has vanished").
Leaf kernels use ``@njit(cache=True)``.

One step of :func:`run_substeps` (zero-order hold over ``dt``): desired -> patient force ->
measured force -> controller -> actuator limits -> RK4 of the plant with ``u`` and ``f_h``
held. Each step writes one row of the log (see :class:`LogLayout`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@njit
def rk4(deriv, s, u, f_h, p, dt):
    """Classical 4th-order Runge-Kutta step of ``sdot = deriv(s, u, f_h, p)``."""
    k1 = deriv(s, u, f_h, p)
    k2 = deriv(s + 0.5 * dt * k1, u, f_h, p)
    k3 = deriv(s + 0.5 * dt * k2, u, f_h, p)
    k4 = deriv(s + dt * k3, u, f_h, p)
    return s + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit
def control_step(t, s, assist, desired, task_p, observe, model, regressor, actuate, measure,
                 plant_p, model_p, control, ctrl_p, ctrl_mem, force, pat_p, pat_mem,
                 noise_row, n_pat_noise, F_prev, dt, log_row):
    """Everything of one step except the physics: returns ``(u, f_h, F_eff)``.

    Shared by the analytic loop below and the MuJoCo backend's Python loop, so both
    backends run the identical controller and patient.
    """
    m = F_prev.shape[0]
    des = desired(t, task_p)
    x, xd = observe(s, plant_p)
    f_h, pdiag = force(t, x, xd, des, F_prev, pat_p, pat_mem, noise_row[:n_pat_noise], dt)
    f_meas = measure(s, f_h, plant_p, noise_row[n_pat_noise:])
    F_cmd, cdiag = control(t, s, des, f_meas, assist, ctrl_p, ctrl_mem, dt, model, regressor,
                           model_p)
    u, F_eff = actuate(s, F_cmd, plant_p)
    # log row: t | x | xdot | des (3m) | f_h | f_meas | F_cmd | F_eff | u | cdiag | pdiag
    o = 0
    log_row[o] = t
    o += 1
    log_row[o:o + m] = x
    o += m
    log_row[o:o + m] = xd
    o += m
    log_row[o:o + 3 * m] = des
    o += 3 * m
    log_row[o:o + m] = f_h
    o += m
    log_row[o:o + m] = f_meas
    o += m
    log_row[o:o + m] = F_cmd
    o += m
    log_row[o:o + m] = F_eff
    o += m
    nu = u.shape[0]
    log_row[o:o + nu] = u
    o += nu
    log_row[o:o + cdiag.shape[0]] = cdiag
    o += cdiag.shape[0]
    log_row[o:o + pdiag.shape[0]] = pdiag
    return u, f_h, F_eff


@njit
def run_substeps(s, t0, dt, n_sub, assist, desired, task_p, observe, model, regressor, actuate,
                 deriv, measure, plant_p, model_p, control, ctrl_p, ctrl_mem, force, pat_p,
                 pat_mem, noise, n_pat_noise, F_prev, log):
    """Run ``n_sub`` steps of the analytic plant; returns ``(s, F_prev, n_done)``.

    Stops early (``n_done < n_sub``) if the state becomes non-finite, returning the last
    finite state so the env can terminate cleanly instead of propagating NaN.
    """
    for k in range(n_sub):
        t = t0 + k * dt
        u, f_h, F_eff = control_step(t, s, assist, desired, task_p, observe, model, regressor,
                                     actuate, measure, plant_p, model_p, control, ctrl_p,
                                     ctrl_mem, force, pat_p, pat_mem, noise[k], n_pat_noise,
                                     F_prev, dt, log[k])
        s_new = rk4(deriv, s, u, f_h, plant_p, dt)
        if not np.all(np.isfinite(s_new)):
            return s, F_prev, k
        s = s_new
        F_prev = F_eff
    return s, F_prev, n_sub


@dataclass(frozen=True)
class LogLayout:
    """Column slices of the per-step log written by :func:`control_step`."""

    m: int
    n_u: int
    n_cdiag: int
    n_pdiag: int

    def _off(self):
        m = self.m
        names = [("t", 1), ("x", m), ("xdot", m), ("x_des", m), ("xdot_des", m),
                 ("xddot_des", m), ("f_h", m), ("f_meas", m), ("F_cmd", m), ("F_eff", m),
                 ("u", self.n_u), ("cdiag", self.n_cdiag), ("pdiag", self.n_pdiag)]
        out, o = {}, 0
        for name, n in names:
            out[name] = slice(o, o + n)
            o += n
        return out, o

    @property
    def width(self) -> int:
        return self._off()[1]

    def slices(self) -> dict[str, slice]:
        return self._off()[0]

    def split(self, log: np.ndarray) -> dict[str, np.ndarray]:
        """Named views of a log block (rows = steps); ``t`` is 1-D."""
        out = {k: log[:, sl] for k, sl in self.slices().items()}
        out["t"] = out["t"][:, 0]
        return out


_RUNNERS: dict = {}


def make_runner(desired, observe, model, regressor, actuate, deriv, measure, control, force):
    """``run(s, t0, dt, n_sub, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p,
    pat_mem, noise, n_pat_noise, F_prev, log)``: :func:`run_substeps` with the component
    kernels bound.

    Why: numba type-checks a function-typed argument on every call (≈6 µs each, ≈100 µs per
    call for the nine kernels); a closure that captures them passes only arrays. Memoised
    per composition, so each (plant, controller, patient, task) compiles once per process.
    """
    key = (desired, observe, model, regressor, actuate, deriv, measure, control, force)
    run = _RUNNERS.get(key)
    if run is None:
        @njit
        def run(s, t0, dt, n_sub, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p,
                pat_mem, noise, n_pat_noise, F_prev, log):
            return run_substeps(s, t0, dt, n_sub, assist, desired, task_p, observe, model,
                                regressor, actuate, deriv, measure, plant_p, model_p, control,
                                ctrl_p, ctrl_mem, force, pat_p, pat_mem, noise, n_pat_noise,
                                F_prev, log)
        _RUNNERS[key] = run
    return run
