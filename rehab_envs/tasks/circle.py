"""Peng et al.'s circular passive-training path (peng eq 26).

``x_d(t) = c_x + R cos(2πt/T_d)``, ``y_d(t) = c_y + R sin(2πt/T_d)`` with R = 0.15 m,
T_d = 8 s and centre (0, 0.4) m. The paper's run starts at rest at the centre, so the
initial error is R: the first second is a saturated approach, and tracking is judged
once it has settled (t ≥ 2 s).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Task
from rehab_envs.core.layout import Entry, Layout

#: ``task_p`` (declared once, core/layout.py)
CIRCLE_PARAMS = Layout((
    Entry("radius", 1, "m", "R"),
    Entry("period", 1, "s", "T_d"),
    Entry("centre", 2, "m", "(c_x, c_y)"),
))
_P = CIRCLE_PARAMS.index("CircleParams")    # offsets (ints, frozen by numba)


@njit(cache=True)
def circle_desired(t, p, out=None):
    """``p`` as :data:`CIRCLE_PARAMS` (R, T_d, c_x, c_y) → [x_d, y_d, ẋ_d, ẏ_d, ẍ_d, ÿ_d]."""
    R, T, cx, cy = p[_P.radius], p[_P.period], p[_P.centre], p[_P.centre + 1]
    w = 2.0 * np.pi / T
    c, s = np.cos(w * t), np.sin(w * t)
    if out is None:
        out = np.empty(6)
    out[0] = cx + R * c
    out[1] = cy + R * s
    out[2] = -R * w * s
    out[3] = R * w * c
    out[4] = -R * w * w * c
    out[5] = -R * w * w * s
    return out


class PengCircle(Task):
    """The circle of eq 26, ``n_periods`` times round, starting at rest at ``start``.

    ``start="centre"`` is the paper's experiment; ``start="on_path"`` starts on the circle
    at x_d(0), which is the natural start for a rehabilitation episode.
    """

    name = "peng_circle"
    dim = 2
    desired = staticmethod(circle_desired)

    def __init__(self, radius_m: float = 0.15, period_s: float = 8.0,
                 centre_m: tuple[float, float] = (0.0, 0.4), n_periods: float = 2.0,
                 start: str = "centre"):
        checks = {"radius_m": radius_m > 0, "period_s": period_s > 0, "n_periods": n_periods > 0}
        for k, ok in checks.items():
            if not ok:
                raise ValueError(f"PengCircle: {k} must be > 0, got {locals()[k]}")
        if start not in ("centre", "on_path"):
            raise ValueError(f"PengCircle: start must be 'centre' or 'on_path', got {start!r}")
        self.radius_m = float(radius_m)
        self.period_s = float(period_s)
        self.centre_m = (float(centre_m[0]), float(centre_m[1]))
        self.n_periods = float(n_periods)
        self.start_mode = start
        self.duration_s = self.n_periods * self.period_s

    def param_array(self) -> np.ndarray:
        return CIRCLE_PARAMS.pack(dict(radius=self.radius_m, period=self.period_s,
                                       centre=self.centre_m))

    def start(self):
        if self.start_mode == "centre":
            return np.array(self.centre_m), np.zeros(2)
        return circle_desired(0.0, self.param_array())[:2], np.zeros(2)

    def path(self, n: int = 200) -> np.ndarray:
        """Points along one period, shape (n, 2)."""
        p = self.param_array()
        return np.array([circle_desired(t, p)[:2] for t in np.linspace(0, self.period_s, n)])

    def check_workspace(self, plant) -> None:
        """Raise if any point of the path (or the start) is outside the plant's workspace."""
        pts = np.vstack([self.path(), self.start()[0][None]])
        bad = [pt for pt in pts if not plant.contains(pt)]
        if bad:
            raise ValueError(f"task {self.name}: {len(bad)} path points outside plant "
                             f"'{plant.name}' workspace, e.g. {np.round(bad[0], 4).tolist()} m")
