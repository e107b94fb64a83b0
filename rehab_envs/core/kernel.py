"""The 1 kHz inner loop and the kernel ABI every component implements.

Why a fixed ABI: the controller + patient + physics loop runs 1,000 times per simulated
second and dominates training time. Numpy's per-call overhead on 2x2 math (tens of µs per
step) would make it 10x slower than MuJoCo itself, so every hot-path function is a pure
``numba.njit(cache=True)`` function of float64 arrays at module level. The same functions
are ordinary callables from Python, which is how the tests exercise them one by one
(``NUMBA_DISABLE_JIT=1`` turns them into plain Python). Runners do not call the loop
themselves: :class:`rehab_envs.core.simulation.Simulation` owns it.

Conventions (m = interaction dimension, n_s = plant state size, n_u = actuator count).
Every kernel takes its outputs as trailing **optional out-parameters** (named after the
outputs below, e.g. ``deriv(s, u, f_h, p, sdot=None)``), writes every element of them and
returns them; omitted, it allocates them (Python callers, tests). The generated loop lets
the kernels allocate on the first step of each ``run`` and passes those work arrays back on
every later step, so a step allocates nothing. A kernel in the older returning form
(inputs only) runs behind a generated wrapper that copies into the work arrays
(:func:`kernel_abi`); :data:`KERNEL_ABI` lists every slot's inputs and outputs.

Task
    ``desired(t, task_p) -> des`` with ``des = [x_d (m), xdot_d (m), xddot_d (m)]``.

Plant (state ``s`` is the plant's own vector, opaque to controllers)
    ``observe(s, plant_p) -> (x (m), xdot (m))``   true interaction coordinates.
    ``model(s, p) -> (x, xdot, D (m,m), C (m,m), G (m))``   task-space model
        ``D xddot + C xdot + G = F`` evaluated with parameter array ``p``; the loop calls it
        with ``model_p``, which may differ from the true ``plant_p`` (model error, or a part
        of the system left out).
    ``regressor(s, v, a, p) -> Y (m, n_theta)`` with ``Y @ theta(p) = D a + C v + G``
        (``C`` evaluated at the true ``xdot``); plants without one return shape (m, 0).
    ``actuate(s, F_cmd, plant_p) -> (u (n_u), F_eff (m))``   actuator commands after
        limits (saturation, SEA force loop, joint mapping) and the interaction-coordinate
        force they actually produce.
    ``deriv(s, u, f_h, plant_p) -> sdot (n_s)``   forward dynamics with actuator command
        ``u`` and the patient's force ``f_h`` (interaction coordinates) held.
    ``measure(s, f_h, plant_p, noise) -> f_meas (m)``   the interaction force the
        controller sees (sensor model; ``noise`` is a row of standard normals).
    ``human_jacobian(s, plant_p) -> J_h (m, m)``   ``ẋ = J_h q̇_h`` for the patient's own
        joints: the patient's joint torques τ_h act as ``f_h = J_h^{-T} τ_h``. The
        five-bar's arm gives J_3 (peng eq 14); end-point plants and plants whose
        coordinates are the patient's joints return the identity.

Controller (``mem`` is the controller's explicit memory, updated in place)
    ``control(t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt)
        -> (F_cmd (m), diag (n_cd))``   with the model terms evaluated by the loop.
    ``reference(t, x, xd, des, f_meas, assist, ctrl_p, mem, dt) -> (v (m), a (m))``
        optional: where an adaptive controller wants the regressor ``Y = regressor(s, v, a,
        model_p)``; without it Y has shape (m, 0) and is not computed.
    ``assist`` holds the physical assistance parameters chosen by the policy.

Patient (``mem`` likewise)
    ``force(t, x, xdot, des, F_robot, J_h, pat_p, mem, noise, dt) -> (f_h (m), diag (n_pd))``
    ``F_robot`` is the robot's interaction force of the previous step (what the patient
    feels); ``J_h`` the plant's human Jacobian (limits act on the patient's joints);
    ``noise`` is a row of standard normals drawn from the env's seeded generator.

One step (zero-order hold over ``dt``): desired -> patient force -> measured force ->
model (+ regressor) -> controller -> actuator limits -> RK4 of the plant with ``u`` and
``f_h`` held. Each step writes one row of the log (see :class:`LogLayout`), element by
element from the work arrays.

Why the loop is generated: numba cannot disk-cache a function that receives another
kernel as an argument (it becomes a "dynamic global"), and compiling the composed loop
takes 5-15 s — paid by every process (tests, training workers, evaluation). So
:func:`make_runner` writes a tiny module per composition that imports the component
kernels by name and defines the loop with ``cache=True``; its file name hashes the
sources of the kernel modules it imports (transitively, docstrings aside: see
:mod:`rehab_envs.core.cache`), so an edit to one of them yields a fresh module.
"""
from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
from numba import njit

from rehab_envs.core.cache import GRAPH, LOOP_PREFIX, writable_root
from rehab_envs.core.layout import LogLayout  # noqa: F401  (re-exported)
from rehab_envs.io import atomic_write_text


# LogLayout lives with the other layouts (core/layout.py); re-exported here


# ---- the composed loop --------------------------------------------------------------------

def rk4_step(deriv, s, u, f_h, p, dt):
    """The loop's classical RK4 step with ``u`` and ``f_h`` held, in plain Python.

    For tests and scripts that step one plant kernel by hand; the generated loop inlines
    the same four stages.
    """
    k1 = deriv(s, u, f_h, p)
    k2 = deriv(s + 0.5 * dt * k1, u, f_h, p)
    k3 = deriv(s + 0.5 * dt * k2, u, f_h, p)
    k4 = deriv(s + dt * k3, u, f_h, p)
    return s + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True)
def no_reference(t, x, xd, des, f_meas, assist, ctrl_p, mem, dt, v=None, a=None):
    """Reference of a controller that needs no regressor (v = a = 0)."""
    if v is None:
        v = np.empty(x.shape[0])
    if a is None:
        a = np.empty(x.shape[0])
    v[:] = 0.0
    a[:] = 0.0
    return v, a


@njit(cache=True)
def no_regressor(s, v, a, p, Y=None):
    """Regressor of a plant (or a controller) without one: shape (m, 0)."""
    if Y is None:
        Y = np.empty((v.shape[0], 0))
    return Y


#: the kernel slots in the order of :func:`make_runner`'s imports: (slot, inputs, outputs).
#: A kernel takes its inputs, then its outputs as optional out-parameters.
KERNEL_ABI = (
    ("task_desired", "t, task_p", "des"),
    ("plant_observe", "s, plant_p", "x, xd"),
    ("plant_model", "s, model_p", "x, xd, D, C, G"),
    ("plant_regressor", "s, v, a, model_p", "Y"),
    ("plant_actuate", "s, F_cmd, plant_p", "u, F_eff"),
    ("plant_deriv", "s, u, f_h, plant_p", "sdot"),
    ("plant_measure", "s, f_h, plant_p, noise", "f_meas"),
    ("ctrl_reference", "t, x, xd, des, f_meas, assist, ctrl_p, mem, dt", "v, a"),
    ("ctrl_control", "t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt",
     "F_cmd, diag"),
    ("patient_force", "t, x, xdot, des, F_robot, J_h, pat_p, mem, noise, dt", "f_h, diag"),
    ("plant_human_jacobian", "s, plant_p", "J_h"),
)
_SLOTS = tuple(slot for slot, _, _ in KERNEL_ABI)
_ABI = {slot: (tuple(i.split(", ")), tuple(o.split(", "))) for slot, i, o in KERNEL_ABI}

# One control step, as (outputs, kernel call) in the loop's order. The loop runs it in two
# forms generated from this one list: `_first_step`, where the kernels allocate their
# outputs (run's first step, which so sizes the work arrays, and `control_step`), and the
# statements of `step_into_source`, written into run's loop body, which pass the work
# arrays as out-parameters and allocate nothing. (A `_step(..., w)` function taking the 19
# work arrays as a tuple cost ~1.1 µs per step in packing and reference counts: measured
# on FiveBarCT, 3.0 µs against 1.9 µs for its kernels.)
_STEP_CALLS = (
    ("des", "task_desired(t, task_p"),
    ("x, xd", "plant_observe(s, plant_p"),
    ("J_h", "plant_human_jacobian(s, plant_p"),
    ("f_h, pdiag", "patient_force(t, x, xd, des, F_prev, J_h, pat_p, pat_mem, "
                   "noise_row[:n_pat_noise], dt"),
    ("f_meas", "plant_measure(s, f_h, plant_p, noise_row[n_pat_noise:]"),
    ("xm, xdm, D, C, G", "plant_model(s, model_p"),
    ("v, a", "ctrl_reference(t, xm, xdm, des, f_meas, assist, ctrl_p, ctrl_mem, dt"),
    ("Y", "plant_regressor(s, v, a, model_p"),
    ("F_cmd, cdiag", "ctrl_control(t, xm, xdm, D, C, G, Y, des, f_meas, assist, ctrl_p, "
                     "ctrl_mem, dt"),
    ("u, F_eff", "plant_actuate(s, F_cmd, plant_p"),
)
_WORK = ", ".join(outs for outs, _ in _STEP_CALLS)
# log row: t | x | xdot | des (3m) | f_h | f_meas | F_cmd | F_eff | G_model | u | cdiag | pdiag
# (core/layout.py LOG_ENTRIES; G_model: the controller model's gravity term, to tell gravity
# support from assistance in the metrics)
_LOG_BLOCKS = ("x", "xd", "des", "f_h", "f_meas", "F_cmd", "F_eff", "G", "u", "cdiag", "pdiag")
_STEP_ARGS = ("t, s, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p, pat_mem, "
              "noise_row, n_pat_noise, F_prev, dt, log_row")


def _log_source(ind: str) -> str:
    return (ind + "log_row[0] = t" + ind + "o = 1" + "".join(
        f"{ind}for j in range({b}.shape[0]):{ind}    log_row[o + j] = {b}[j]{ind}o += {b}.shape[0]"
        for b in _LOG_BLOCKS))


def step_into_source(indent: int, f_prev: str = "F_prev") -> str:
    """The control step with the work arrays as out-parameters, as statements at ``indent``
    spaces (no function around them: a loop writes them into its body, so the work arrays
    are its locals and nothing is packed or unpacked per step). It reads ``t``, ``s``,
    ``noise_row``, ``log_row``, the parameter arrays, the memories and ``f_prev`` (the
    previous step's F_eff)."""
    ind = "\n" + " " * indent
    calls = [f"{call}, {outs})" for outs, call in _STEP_CALLS]
    calls = [c.replace("F_prev", f_prev) for c in calls]
    return ind + ind.join(calls) + _log_source(ind)


def _first_step_source() -> str:
    ind = "\n    "
    first = ind.join(f"{outs} = {call})" for outs, call in _STEP_CALLS)
    return (f"\n\n@njit(cache=True)\ndef _first_step({_STEP_ARGS}):{ind}{first}"
            f"{_log_source(ind)}{ind}return ({_WORK})\n")


_LOOP_SOURCE = """
import numpy as np
from numba import njit
""" + _first_step_source() + f"""
# the positions of u, f_h and F_eff in the work tuple
_U, _F_H, _F_EFF = {", ".join(str(_WORK.split(", ").index(n)) for n in ("u", "f_h", "F_eff"))}
""" + """


@njit(cache=True)
def control_step(t, s, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p, pat_mem,
                 noise_row, n_pat_noise, F_prev, dt, log_row):
    # one step with freshly allocated outputs (the MuJoCo backend's Python path)
    w = _first_step(t, s, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p, pat_mem,
                    noise_row, n_pat_noise, F_prev, dt, log_row)
    return w[_U], w[_F_H], w[_F_EFF]


@njit(cache=True)
def run(s, t0, dt, n_sub, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p, pat_mem,
        noise, n_pat_noise, F_prev, log):
    # Returns (s, F_prev, n_done); stops early (n_done < n_sub) on a non-finite state and
    # returns the last finite one, so the env can terminate instead of propagating NaN.
    # Work arrays are allocated once per call: the kernels' outputs by the first step, the
    # RK4 stages here; every later step (written out in the loop body, so the work arrays
    # are locals) writes into them. RK4 is written element by element:
    # the same operations in the same order as s + 0.5*dt*k1 … s + (dt/6)*(k1 + 2 k2 + 2 k3
    # + k4).
    n_s = s.shape[0]
    s = s.copy()
    F_last = F_prev.copy()
    if n_sub <= 0:
        return s, F_last, 0
    (""" + _WORK + """) = _first_step(t0, s, assist, task_p, plant_p, model_p, ctrl_p,
                                      ctrl_mem, pat_p, pat_mem, noise[0], n_pat_noise, F_last,
                                      dt, log[0])
    k1 = np.empty(n_s)
    k2 = np.empty(n_s)
    k3 = np.empty(n_s)
    k4 = np.empty(n_s)
    tmp = np.empty(n_s)
    s_new = np.empty(n_s)
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for k in range(n_sub):
        if k > 0:
            t = t0 + k * dt
            noise_row = noise[k]
            log_row = log[k]""" + step_into_source(12, "F_last") + """
        plant_deriv(s, u, f_h, plant_p, k1)
        for j in range(n_s):
            tmp[j] = s[j] + h2 * k1[j]
        plant_deriv(tmp, u, f_h, plant_p, k2)
        for j in range(n_s):
            tmp[j] = s[j] + h2 * k2[j]
        plant_deriv(tmp, u, f_h, plant_p, k3)
        for j in range(n_s):
            tmp[j] = s[j] + dt * k3[j]
        plant_deriv(tmp, u, f_h, plant_p, k4)
        finite = True
        for j in range(n_s):
            sj = s[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            s_new[j] = sj
            if not np.isfinite(sj):
                finite = False
        if not finite:
            return s, F_last, k
        for j in range(n_s):
            s[j] = s_new[j]
        for j in range(F_last.shape[0]):
            F_last[j] = F_eff[j]
    return s, F_last, n_sub
"""

_RETURNING = "_returning"


def _adapter_source(slot: str) -> str:
    """An out-parameter wrapper of a kernel in the older returning form (``kernel(inputs)
    -> outputs``): it is imported as ``<slot>_returning`` and copies into the outputs."""
    ins, outs = _ABI[slot]
    ind = "\n    "
    res = ", ".join(f"r{i}" for i in range(len(outs)))
    body = "".join(f"{ind}if {o} is None:{ind}    {o} = r{i}.copy(){ind}else:{ind}    {o}[:] = r{i}"
                   for i, o in enumerate(outs))
    return (f"\n\n@njit(cache=True)\ndef {slot}({', '.join(ins)}, "
            f"{', '.join(o + '=None' for o in outs)}):{ind}{res} = {slot}{_RETURNING}("
            f"{', '.join(ins)}){body}{ind}return {', '.join(outs)}\n")


def kernel_abi(fn, slot: str) -> bool:
    """Whether ``fn`` takes the slot's outputs as out-parameters (True) or returns them
    (False, the older form the loop wraps); a clear error for any other signature."""
    import inspect
    ins, outs = _ABI[slot]
    py = getattr(fn, "py_func", fn)
    try:
        n = len(inspect.signature(py).parameters)
    except (TypeError, ValueError):
        raise ValueError(f"{slot}: cannot read the signature of {fn!r}") from None
    if n == len(ins) + len(outs):
        return True
    if n == len(ins):
        return False
    raise ValueError(f"{slot}: kernel {getattr(py, '__qualname__', fn)!r} takes {n} arguments; "
                     f"the kernel ABI wants ({', '.join(ins)}, "
                     f"{', '.join(o + '=None' for o in outs)}) (outputs as out-parameters) or "
                     f"the returning form ({', '.join(ins)}) -> ({', '.join(outs)})")


_RUNNERS: dict = {}


def kernel_import_path(fn, slot: str) -> tuple[str, str]:
    """(module, name) under which a kernel can be imported; clear error otherwise."""
    py = getattr(fn, "py_func", None)
    if py is None:
        raise ValueError(f"{slot}: {fn!r} is not a numba.njit function")
    mod, name = py.__module__, py.__name__
    module = sys.modules.get(mod)
    if mod == "__main__" or module is None or getattr(module, name, None) is not fn:
        raise ValueError(f"{slot}: kernel {py.__qualname__!r} must be a module-level "
                         f"@njit function of an importable module (found in {mod!r})")
    return mod, name


def _module_files(modules) -> list[Path]:
    """Source files of the kernel modules a loop imports (imported or not)."""
    out = []
    for mod in sorted(set(modules)):
        f = GRAPH.module_file(mod)
        if f is None:
            f = getattr(sys.modules.get(mod), "__file__", None)
        if f is None:
            try:
                spec = importlib.util.find_spec(mod)
            except (ImportError, ValueError):
                spec = None
            f = spec.origin if spec is not None and spec.has_location else None
        if f is None:
            raise LookupError(f"imports module {mod!r}, which is not found from here")
        out.append(Path(f))
    return out


def _source_digest(modules) -> str:
    """Digest of the loop source, numba's version and the kernel modules (their ASTs
    without docstrings, and the package modules they import, transitively)."""
    import numba
    return GRAPH.stamp(_module_files(modules), extra=numba.__version__ + _LOOP_SOURCE)


_LOOP_HEADER = "# Generated by rehab_envs.core.kernel.make_runner: do not edit."
_LOOP_IMPORT = re.compile(r"from (\S+) import (\S+) as (\S+)")


def loop_module(where) -> tuple[str, str]:
    """(module name, source) of the loop importing the kernels ``where`` = [(module, name)]
    in slot order; an entry (module, name, "returning") is a kernel of the older returning
    form, imported as ``<slot>_returning`` behind an out-parameter wrapper. The name hashes
    the kernels' names and :func:`_source_digest`, so every source version has its own file."""
    where = [tuple(w) for w in where]
    digest = _source_digest(w[0] for w in where)
    names = hashlib.sha256(repr(where).encode()).hexdigest()[:12]
    lines = [_LOOP_HEADER,
             *(f"from {w[0]} import {w[1]} as {slot}{_RETURNING if len(w) > 2 else ''}"
               for w, slot in zip(where, _SLOTS))]
    adapters = "".join(_adapter_source(slot) for w, slot in zip(where, _SLOTS) if len(w) > 2)
    return (f"{LOOP_PREFIX}{names}_{digest}",
            "\n".join(lines) + "\n" + _LOOP_SOURCE + adapters)


def parse_loop_imports(text: str) -> list[tuple]:
    """The kernels a generated loop module imports, in slot order, as :func:`loop_module`
    takes them."""
    head = text.split("\n\n", 1)[0].splitlines()
    if not head or head[0] != _LOOP_HEADER:
        return []
    return [m.group(1, 2) + (("returning",) if m.group(3).endswith(_RETURNING) else ())
            for m in map(_LOOP_IMPORT.fullmatch, head[1:]) if m]


def cache_dir() -> Path:
    """Where generated loops live: ``<root>/kernels`` (see :mod:`rehab_envs.core.cache`)."""
    return writable_root() / "kernels"


def make_runner(desired, observe, model, regressor, actuate, deriv, measure, control, force,
                reference=None, *, human_jacobian):
    """The composed loop for one (task, plant, controller, patient): a module with
    ``run(s, t0, dt, n_sub, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p,
    pat_mem, noise, n_pat_noise, F_prev, log) -> (s, F_prev, n_done)`` and
    ``control_step(t, s, assist, task_p, plant_p, model_p, ctrl_p, ctrl_mem, pat_p, pat_mem,
    noise_row, n_pat_noise, F_prev, dt, log_row) -> (u, f_h, F_eff)`` (the MuJoCo backend
    uses the latter, so both backends run the identical controller and patient).
    """
    if reference is None:
        reference, regressor = no_reference, no_regressor
    fns = (desired, observe, model, regressor, actuate, deriv, measure, reference, control, force,
           human_jacobian)
    key = fns
    if key in _RUNNERS:
        return _RUNNERS[key]
    where = [kernel_import_path(fn, slot) + (() if kernel_abi(fn, slot) else ("returning",))
             for fn, slot in zip(fns, _SLOTS)]
    modname, text = loop_module(where)
    path = cache_dir() / f"{modname}.py"
    if not path.exists() or path.read_text() != text:
        atomic_write_text(path, text)    # other versions stay: `python -m rehab_envs.cache prune`
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    spec.loader.exec_module(module)
    _RUNNERS[key] = module
    return module
