"""Zhang & Cheah's two desired trajectories (zhang2015 §V).

- :class:`ZhangCircle` (§V-A): ``x_des(t) = c + r cos(2πξ(t)) a + r sin(2πξ(t)) b`` with
  c = [0.5, 0.5, 0.5] m, a = [1, 1, 1]/√3, b = [1, −2, 1]/√6, r = 0.3 m and the speed profile
  ``ξ(t) = 2t²/T²`` (t ≤ T/2), ``1 − 2(T − t)²/T²`` (T/2 < t ≤ T), T = 15 s: one lap with
  zero start and end velocity (ξ is held at 0 before 0 and at 1 after T). ξ̇ is continuous,
  ξ̈ jumps from +4/T² to −4/T² at T/2 (so does ẍ_des's tangential part).
  On the RRR arm (shoulder at (0, 0.5, 0) m, reach 1 m) the circle's farthest point is
  1.0071 m from the shoulder (at ξ ≈ 0.098, t ≈ 3.3 s): about 8 % of the lap is out of
  reach, so :meth:`check_workspace` fails for the paper's circle; the arm can still stay
  within a_h = 0.05 m of it. ``radius_m = 0.25`` keeps the whole lap 2 cm inside reach.
- :class:`ZhangLine` (§V-B): quintic ``x_1 = x_0 + Δ(10τ³ − 15τ⁴ + 6τ⁵)``, τ = t/50 s, from
  [0.4, 0.3] to [−0.1, 0.3] m; its coefficients are the printed
  ``0.4 − 4e−5 Δt³ + 1.2e−6 Δt⁴ − 9.6e−9 Δt⁵`` (checked in the tests).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Task
from rehab_envs.core.layout import Entry, Layout, affine_index, affine_size

# ---- task_p (declared once, core/layout.py) ----------------------------------------------
CIRCLE3D_PARAMS = Layout((
    Entry("period", 1, "s", "T"),
    Entry("radius", 1, "m", "r"),
    Entry("centre", 3, "m", "c"),
    Entry("axis_a", 3, "1", "a, unit"),
    Entry("axis_b", 3, "1", "b, unit, ⟂ a"),
))
_C = CIRCLE3D_PARAMS.index("Circle3DParams")     # offsets (ints, frozen by numba)
LINE_PARAMS = (
    Entry("duration", 1, "s"),
    Entry("start", "m", "m", "x0"),
    Entry("end", "m", "m", "x1"),
)
# entry e starts at _L.e + _LM.e·m; the array has _L_N + _L_NM·m values
_L, _LM = affine_index(LINE_PARAMS, "m", "LineParams")
_L_N, _L_NM = affine_size(LINE_PARAMS, "m")


@njit(cache=True)
def circle3d_desired(t, p, out=None):
    """``p`` as :data:`CIRCLE3D_PARAMS` (T, r, c (3), a (3), b (3)) → [x_des (3), ẋ_des (3),
    ẍ_des (3)]."""
    T, r = p[_C.period], p[_C.radius]
    if t <= 0.0:
        xi, xid, xidd = 0.0, 0.0, 0.0
    elif t <= 0.5 * T:
        xi, xid, xidd = 2.0 * t * t / (T * T), 4.0 * t / (T * T), 4.0 / (T * T)
    elif t <= T:
        xi, xid, xidd = 1.0 - 2.0 * (T - t) ** 2 / (T * T), 4.0 * (T - t) / (T * T), -4.0 / (T * T)
    else:
        xi, xid, xidd = 1.0, 0.0, 0.0
    ph = 2.0 * np.pi * xi
    phd = 2.0 * np.pi * xid
    phdd = 2.0 * np.pi * xidd
    c, s = np.cos(ph), np.sin(ph)
    if out is None:
        out = np.empty(9)
    for i in range(3):
        ai, bi = p[_C.axis_a + i], p[_C.axis_b + i]
        rad = c * ai + s * bi
        tan = -s * ai + c * bi
        out[i] = p[_C.centre + i] + r * rad
        out[3 + i] = r * phd * tan
        out[6 + i] = r * phdd * tan - r * phd * phd * rad
    return out


@njit(cache=True)
def quintic_line_desired(t, p, out=None):
    """``p`` as :data:`LINE_PARAMS` (duration, x0 (m), x1 (m)) → rest-to-rest quintic from x0
    to x1 (m = (len − 1)/2)."""
    m = (p.shape[0] - _L_N) // _L_NM
    o_x0, o_x1 = _L.start + _LM.start * m, _L.end + _LM.end * m
    Tf = p[_L.duration]
    tau = min(max(t / Tf, 0.0), 1.0)
    inside = 1.0 if 0.0 < t < Tf else 0.0
    sh = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    shd = inside * (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / Tf
    shdd = inside * (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / (Tf * Tf)
    if out is None:
        out = np.empty(3 * m)
    for i in range(m):
        d = p[o_x1 + i] - p[o_x0 + i]
        out[i] = p[o_x0 + i] + d * sh
        out[m + i] = d * shd
        out[2 * m + i] = d * shdd
    return out


def _check(task, plant, pts):
    if plant.dim != task.dim:
        raise ValueError(f"task {task.name} has m = {task.dim}, plant '{plant.name}' has m = {plant.dim}")
    bad = [pt for pt in pts if not plant.contains(pt)]
    if bad:
        raise ValueError(f"task {task.name}: {len(bad)} of {len(pts)} path points outside plant "
                         f"'{plant.name}' workspace, e.g. {np.round(bad[0], 4).tolist()} m")


class ZhangCircle(Task):
    """The 3-D circle of §V-A (one lap in ``period_s``; see module doc).

    ``start``: "on_path" (at rest at x_des(0), the natural episode start), "paper" (the
    paper's x0 = FK(q0 = [2.3, 2.7, 1.2] rad) of the RRR arm, 0.3366 m from x_des(0), in the
    safety-stop region), or an explicit position.
    """

    name = "zhang_circle"
    dim = 3
    desired = staticmethod(circle3d_desired)

    def __init__(self, period_s: float = 15.0, radius_m: float = 0.3,
                 centre_m=(0.5, 0.5, 0.5), start="on_path", hold_s: float = 0.0):
        if not (period_s > 0 and radius_m > 0 and hold_s >= 0):
            raise ValueError(f"ZhangCircle: need period_s > 0, radius_m > 0, hold_s >= 0; got "
                             f"{period_s}, {radius_m}, {hold_s}")
        c = np.asarray(centre_m, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"ZhangCircle: centre_m needs 3 finite values, got {centre_m}")
        if isinstance(start, str) and start not in ("on_path", "paper"):
            raise ValueError(f"ZhangCircle: start must be 'on_path', 'paper' or a position, got {start!r}")
        self.period_s = float(period_s)
        self.radius_m = float(radius_m)
        self.centre_m = c
        self.axis_a = np.ones(3) / np.sqrt(3.0)
        self.axis_b = np.array([1.0, -2.0, 1.0]) / np.sqrt(6.0)
        self.start_mode = start
        self.duration_s = self.period_s + float(hold_s)

    def param_array(self) -> np.ndarray:
        return CIRCLE3D_PARAMS.pack(dict(period=self.period_s, radius=self.radius_m,
                                         centre=self.centre_m, axis_a=self.axis_a,
                                         axis_b=self.axis_b))

    def start(self):
        if isinstance(self.start_mode, str):
            if self.start_mode == "on_path":
                return circle3d_desired(0.0, self.param_array())[:3], np.zeros(3)
            from rehab_envs.plants.rrr import RRR, forward_kinematics
            plant = RRR()
            return forward_kinematics(np.array(RRR.paper_q0_rad), plant.param_array()), np.zeros(3)
        x0 = np.asarray(self.start_mode, float)
        if x0.shape != (3,):
            raise ValueError(f"ZhangCircle: start position needs 3 values, got {x0.shape}")
        return x0, np.zeros(3)

    def path(self, n: int = 400) -> np.ndarray:
        p = self.param_array()
        return np.array([circle3d_desired(t, p)[:3] for t in np.linspace(0, self.period_s, n)])

    def check_workspace(self, plant) -> None:
        """Raise ValueError if the path or the start leaves ``plant``'s workspace."""
        _check(self, plant, np.vstack([self.path(), self.start()[0][None]]))


class ZhangLine(Task):
    """The straight rest-to-rest quintic of the 2-DOF experiments (§V-B)."""

    name = "zhang_line"
    dim = 2
    desired = staticmethod(quintic_line_desired)

    def __init__(self, start_m=(0.4, 0.3), end_m=(-0.1, 0.3), duration_s: float = 50.0):
        a, b = np.asarray(start_m, float), np.asarray(end_m, float)
        if a.shape != (2,) or b.shape != (2,) or not np.all(np.isfinite(np.r_[a, b])):
            raise ValueError(f"ZhangLine: start_m and end_m need 2 finite values, got {start_m}, {end_m}")
        if not duration_s > 0:
            raise ValueError(f"ZhangLine: duration_s must be > 0, got {duration_s}")
        self.start_m, self.end_m = a, b
        self.duration_s = float(duration_s)

    def param_array(self) -> np.ndarray:
        return Layout(LINE_PARAMS, m=self.dim).pack(dict(duration=self.duration_s,
                                                         start=self.start_m, end=self.end_m))

    def start(self):
        return self.start_m.copy(), np.zeros(2)

    def path(self, n: int = 200) -> np.ndarray:
        p = self.param_array()
        return np.array([quintic_line_desired(t, p)[:2] for t in np.linspace(0, self.duration_s, n)])

    def check_workspace(self, plant) -> None:
        _check(self, plant, self.path())
