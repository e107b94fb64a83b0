"""Cubic-spline via-point joint trajectories (Chen et al., chen §III-E, eqs 12–18).

Between via points j and j+1 (elapsed time T = t_{j+1}), each joint follows
``θ(τ) = a₀ + a₁τ + a₂τ² + a₃τ³`` (eq 12) with eqs 15–18 fixing position and velocity at
both ends; solving them:
``a₀ = θ_j, a₁ = θ̇_j, a₂ = 3(θ_{j+1} − θ_j)/T² − (2θ̇_j + θ̇_{j+1})/T,
a₃ = −2(θ_{j+1} − θ_j)/T³ + (θ̇_j + θ̇_{j+1})/T²``. Position and velocity are continuous;
acceleration jumps at via points. Via-point velocities are given, zero, or the usual
heuristic (mean of the neighbouring slopes, 0 where the slope changes sign; Craig,
*Introduction to Robotics*, §7.3). Like the paper's therapist interface (§II-B), a
trajectory faster than the speed limit anywhere is rejected with a ``ValueError``.

Before the first via point the task holds the start; after the last it holds the end.

Tasks (4-D, joint order of the NTUH-ARM plant: sh, sv, sr, e; *ours* where the paper is
silent, as noted):
- :class:`WindowCleaning` — §V-B: clockwise spiral from the outer edge to the centre in
  40 s using shoulder horizontal ab/adduction and flexion/extension, over the angle ranges
  of Fig. 14 (θ_sh ∈ [−35°, 0°], θ_sv ∈ [−30°, 0°]); starts at the far right (θ_sh = −35°,
  the patient's right) and turns clockwise as the patient sees it (right → down → left).
  Three turns and 12 via points per turn are *ours*.
- :class:`ClinicalShoulder` — §V-D: shoulder 0° → −45° and back, 20 times (400 s: 20 s
  per repetition, from the 400 s the paper reports for session 9).
- :class:`ClinicalElbow` — §V-D: elbow 90° → 10° and back, 12 times (period *ours*: 10 s).
- :class:`ElbowShoulderRotation` — §V-A/C (Figs 12, 16, 17): elbow flexion/extension with
  shoulder internal/external rotation at the same time (ranges and period *ours*: elbow
  10°–90°, rotation 0°–40°, 8 s per repetition).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Task
from rehab_envs.core.layout import Entry, Layout, affine_index

DEG = np.pi / 180.0

#: ``task_p`` (declared once, core/layout.py): n_seg segments between n_seg + 1 via points
SPLINE_PARAMS = (
    Entry("m", 1, "1", "joints"),
    Entry("n_seg", 1, "1", "segments"),
    Entry("times", "n_knots", "s", "t_0 … t_n (n_knots = n_seg + 1)"),
    Entry("coeffs", "n_coeffs", "rad/sⁱ", "(a₀, a₁, a₂, a₃) per segment and joint, (n_seg, m, 4)"),
)
# entry e starts at _S.e + _SK.e·n_knots (namedtuples of ints, frozen by numba)
_S, _SK = affine_index(SPLINE_PARAMS, "n_knots", "SplineParams")


def cubic_coefficients(th0, th1, v0, v1, T):
    """Eqs 15–18 solved for (a₀, a₁, a₂, a₃); arrays broadcast over joints."""
    th0, th1, v0, v1 = (np.asarray(a, float) for a in (th0, th1, v0, v1))
    d = th1 - th0
    a2 = 3.0 * d / T ** 2 - (2.0 * v0 + v1) / T
    a3 = -2.0 * d / T ** 3 + (v0 + v1) / T ** 2
    return np.stack([th0, v0, a2, a3], axis=-1)


def heuristic_velocities(points: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Zero at the ends; inside, the mean of adjacent slopes (0 if they differ in sign)."""
    v = np.zeros_like(points)
    slopes = np.diff(points, axis=0) / np.diff(times)[:, None]
    for j in range(1, len(points) - 1):
        a, b = slopes[j - 1], slopes[j]
        v[j] = np.where(np.sign(a) == np.sign(b), 0.5 * (a + b), 0.0)
    return v


@njit(cache=True)
def spline_desired(t, p, out=None):
    """``p`` as :data:`SPLINE_PARAMS` (m, n_seg, t_0..t_n, coeffs (n_seg, m, 4)) →
    [θ_d (m), θ̇_d (m), θ̈_d (m)]."""
    m = int(p[_S.m])
    n = int(p[_S.n_seg])
    o_t = _S.times + _SK.times * (n + 1)
    tk = p[o_t:o_t + n + 1]
    co = _S.coeffs + _SK.coeffs * (n + 1)
    if out is None:
        out = np.empty(3 * m)
    out[:] = 0.0
    if t <= tk[0]:
        j, tau = 0, 0.0
        hold = True
    elif t >= tk[n]:
        j, tau = n - 1, tk[n] - tk[n - 1]
        hold = True
    else:
        lo, hi = 0, n
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if tk[mid] <= t:
                lo = mid
            else:
                hi = mid
        j, tau = lo, t - tk[lo]
        hold = False
    for i in range(m):
        o = co + (j * m + i) * 4
        a0, a1, a2, a3 = p[o], p[o + 1], p[o + 2], p[o + 3]
        out[i] = a0 + tau * (a1 + tau * (a2 + tau * a3))            # eq 12
        if not hold:
            out[m + i] = a1 + tau * (2.0 * a2 + 3.0 * a3 * tau)      # eq 13
            out[2 * m + i] = 2.0 * a2 + 6.0 * a3 * tau               # eq 14
    return out


class ViaPointTrajectory(Task):
    """A cubic-spline joint trajectory through via points (eqs 12–18) as a Task.

    ``points`` (n × m, rad), ``times_s`` (n, strictly increasing, starting at 0),
    ``velocities``: ``"heuristic"``, ``"zero"`` or an (n × m) array in rad/s.
    ``speed_limit_rad_s`` (scalar or per joint): the largest |θ̇_d| allowed.
    """

    name = "via_points"
    desired = staticmethod(spline_desired)

    def __init__(self, points, times_s, velocities="heuristic",
                 speed_limit_rad_s: float | list = 1.5, name: str | None = None):
        P = np.asarray(points, float)
        t = np.asarray(times_s, float)
        if P.ndim != 2 or P.shape[0] < 2:
            raise ValueError(f"{type(self).__name__}: points must be (n >= 2, m), got shape {P.shape}")
        if t.shape != (P.shape[0],) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(P)):
            raise ValueError(f"{type(self).__name__}: times_s must be {P.shape[0]} finite values "
                             f"(one per via point), got {t.shape}")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError(f"{type(self).__name__}: times_s must start at 0 and strictly "
                             f"increase, got {t.tolist()}")
        if isinstance(velocities, str):
            if velocities == "heuristic":
                V = heuristic_velocities(P, t)
            elif velocities == "zero":
                V = np.zeros_like(P)
            else:
                raise ValueError(f"{type(self).__name__}: velocities must be 'heuristic', "
                                 f"'zero' or an array, got {velocities!r}")
        else:
            V = np.asarray(velocities, float)
            if V.shape != P.shape or not np.all(np.isfinite(V)):
                raise ValueError(f"{type(self).__name__}: velocities must have shape {P.shape}")
        lim = np.broadcast_to(np.asarray(speed_limit_rad_s, float), (P.shape[1],))
        if np.any(~np.isfinite(lim)) or np.any(lim <= 0):
            raise ValueError(f"{type(self).__name__}: speed_limit_rad_s must be > 0, got "
                             f"{speed_limit_rad_s}")
        if name is not None:
            self.name = name
        self.points, self.times_s, self.velocities = P, t, V
        self.dim = P.shape[1]
        self.duration_s = float(t[-1])
        dT = np.diff(t)
        self.coeffs = cubic_coefficients(P[:-1], P[1:], V[:-1], V[1:], dT[:, None])
        self.max_speed = self._max_speed(dT)
        for i in range(self.dim):
            if self.max_speed[i] > lim[i] * (1 + 1e-12):
                raise ValueError(
                    f"{type(self).__name__}: trajectory exceeds the speed limit on joint {i}: "
                    f"max |θ̇| = {self.max_speed[i]:.4g} rad/s > {lim[i]:.4g} rad/s; slow it "
                    f"down (longer times_s) or raise speed_limit_rad_s")
        self._p = Layout(SPLINE_PARAMS, n_knots=len(t), n_coeffs=self.coeffs.size).pack(dict(
            m=self.dim, n_seg=len(dT), times=t, coeffs=self.coeffs.ravel()))

    def _max_speed(self, dT):
        """max |θ̇| per joint: segment ends and the interior extremum of the quadratic."""
        out = np.abs(self.velocities).max(axis=0)
        a1, a2, a3 = self.coeffs[..., 1], self.coeffs[..., 2], self.coeffs[..., 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = np.where(a3 != 0, -a2 / (3 * a3), -1.0)
        inside = (ts > 0) & (ts < dT[:, None])
        vs = np.where(inside, np.abs(a1 + 2 * a2 * ts + 3 * a3 * ts ** 2), 0.0)
        return np.maximum(out, vs.max(axis=0))

    def param_array(self) -> np.ndarray:
        return self._p.copy()

    def start(self):
        return self.points[0].copy(), self.velocities[0].copy()

    def sample(self, t) -> np.ndarray:
        """``desired`` at the times ``t``, shape (len(t), 3m)."""
        return np.array([spline_desired(float(ti), self._p) for ti in np.atleast_1d(t)])

    def check_workspace(self, plant) -> None:
        ts = np.linspace(0.0, self.duration_s, 400)
        X = self.sample(ts)[:, :self.dim]
        bad = [x for x in X if not plant.contains(x)]
        if bad:
            raise ValueError(f"task {self.name}: {len(bad)} of 400 samples outside plant "
                             f"'{plant.name}' range, e.g. {np.round(np.asarray(bad[0]) / DEG, 2).tolist()}°")


def _posture(sh=0.0, sv=0.0, sr=0.0, e=10.0):
    return np.array([sh, sv, sr, e]) * DEG


class WindowCleaning(ViaPointTrajectory):
    """The window-cleaning game (§V-B, [21]): a clockwise spiral in (θ_sh, θ_sv)."""

    name = "chen_window"

    def __init__(self, duration_s: float = 40.0, n_turns: float = 3.0, vias_per_turn: int = 12,
                 sh_range_deg=(-35.0, 0.0), sv_range_deg=(-30.0, 0.0), elbow_deg: float = 10.0,
                 speed_limit_rad_s: float = 1.5):
        if not (duration_s > 0 and n_turns > 0 and vias_per_turn >= 4):
            raise ValueError("WindowCleaning: duration_s > 0, n_turns > 0 and vias_per_turn >= 4 "
                             f"required, got {duration_s}, {n_turns}, {vias_per_turn}")
        for nm, r in (("sh_range_deg", sh_range_deg), ("sv_range_deg", sv_range_deg)):
            if not r[0] < r[1]:
                raise ValueError(f"WindowCleaning: {nm} must be (low < high), got {r}")
        n = int(round(n_turns * vias_per_turn))
        phi_end = 2 * np.pi * n_turns
        phi = np.linspace(0.0, phi_end, n + 1)
        t = np.linspace(0.0, duration_s, n + 1)
        w = phi_end / duration_s
        c_sh, a_sh = np.mean(sh_range_deg) * DEG, 0.5 * np.ptp(sh_range_deg) * DEG
        c_sv, a_sv = np.mean(sv_range_deg) * DEG, 0.5 * np.ptp(sv_range_deg) * DEG
        r = 1.0 - phi / phi_end
        dr = -1.0 / phi_end
        P = np.tile(_posture(e=elbow_deg), (n + 1, 1))
        V = np.zeros_like(P)
        P[:, 0] = c_sh - a_sh * r * np.cos(phi)
        P[:, 1] = c_sv - a_sv * r * np.sin(phi)
        V[:, 0] = -a_sh * (dr * np.cos(phi) - r * np.sin(phi)) * w
        V[:, 1] = -a_sv * (dr * np.sin(phi) + r * np.cos(phi)) * w
        V[0] = 0.0
        V[-1] = 0.0
        super().__init__(P, t, V, speed_limit_rad_s)


def _back_and_forth(joint, a_deg, b_deg, n_reps, period_s, posture, speed_limit):
    if not (n_reps >= 1 and int(n_reps) == n_reps and period_s > 0):
        raise ValueError(f"n_reps must be a positive integer and period_s > 0, got {n_reps}, "
                         f"{period_s}")
    n = 2 * int(n_reps) + 1
    P = np.tile(posture, (n, 1))
    P[:, joint] = np.where(np.arange(n) % 2 == 0, a_deg, b_deg) * DEG
    t = np.arange(n) * (period_s / 2.0)
    return P, t


class ClinicalShoulder(ViaPointTrajectory):
    """§V-D: shoulder flexion/extension 0° → −45° → 0°, ``n_reps`` times."""

    name = "chen_shoulder"

    def __init__(self, n_reps: int = 20, period_s: float = 20.0, speed_limit_rad_s: float = 1.5):
        P, t = _back_and_forth(1, 0.0, -45.0, n_reps, period_s, _posture(), speed_limit_rad_s)
        super().__init__(P, t, "zero", speed_limit_rad_s)


class ClinicalElbow(ViaPointTrajectory):
    """§V-D: elbow flexion/extension 90° → 10° → 90°, ``n_reps`` times."""

    name = "chen_elbow"

    def __init__(self, n_reps: int = 12, period_s: float = 10.0, speed_limit_rad_s: float = 1.5):
        P, t = _back_and_forth(3, 90.0, 10.0, n_reps, period_s, _posture(sv=-30.0),
                               speed_limit_rad_s)
        super().__init__(P, t, "zero", speed_limit_rad_s)


class ElbowShoulderRotation(ViaPointTrajectory):
    """Figs 12, 16, 17: elbow 10° ↔ 90° together with shoulder rotation 0° ↔ 40°."""

    name = "chen_elbow_rotation"

    def __init__(self, n_reps: int = 3, period_s: float = 8.0, speed_limit_rad_s: float = 1.5):
        P, t = _back_and_forth(3, 10.0, 90.0, n_reps, period_s, _posture(sv=-30.0),
                               speed_limit_rad_s)
        P[:, 2] = np.where(np.arange(len(t)) % 2 == 0, 0.0, 40.0) * DEG
        super().__init__(P, t, "zero", speed_limit_rad_s)
