"""Spatial 3-link RRR arm of Zhang & Cheah's simulation (zhang2015 §V-A).

Paper data: l_1 = l_2 = l_3 = 0.5 m, l_c1 = l_c2 = l_c3 = 0.25 m (joint to COM), m_i = 2 kg,
I_i = 𝕀₃ kg·m² (isotropic about the COM), with gravity. Interaction coordinates are the
end-effector position x = (x, y, z) in metres.

Kinematic convention (the paper states none; found by search, see
``tests/test_rrr.py::test_paper_initial_position``): the *y axis is vertical*.

- joint 1 at the origin rotates about the vertical y axis; link 1 runs up y (length l_1);
- joints 2 and 3 rotate about the same horizontal axis ``R_y(q_1) ẑ``; links 2 and 3 lie
  along their body's x axis; q_2 is link 2's elevation, q_3 is relative to link 2.

So ``R_i = R_y(q_1) R_z(q_2) … R_z(q_i)`` and, with ρ = l_2 cos q_2 + l_3 cos(q_2 + q_3),

    x = ρ cos q_1,   y = l_1 + l_2 sin q_2 + l_3 sin(q_2 + q_3),   z = −ρ sin q_1.

Of the 46,656 conventions searched (joint axis and link direction of each link along a
signed x, y or z body axis, R_i = R_{i−1} R_axis(±q_i)) this is the only one within 0.04 m
of the printed point (the next best misses by 0.043 m); it maps q0 = [2.3, 2.7, 1.2] rad to
[0.54302, 0.36981, 0.60775] m (printed [0.5430, 0.3698, 0.6078]: equal to the printed
4 digits) and ‖x0 − x_des(0)‖ = 0.33658 m (printed 0.3366). Gravity therefore acts along −y (g = 9.81 m/s²,
*ours*: the paper gives no value).

Dynamics (eq 1 of the paper): ``M q̈ + C(q, q̇) q̇ + g(q) = τ + Jᵀ f_h`` in closed form
(joint 1 vertical, joints 2-3 parallel: M is block diagonal, see the comment above
:func:`forward_kinematics`) with the Christoffel C, for which ``Ṁ − 2C`` is skew-symmetric,
i.e. ``C = ½Ṁ + S`` with S skew as the paper writes it. A general per-link serial-chain
version (Newton–Euler C, ``joint_dynamics_ne``) is kept as the tests' reference. The
dynamics are linear in 4 parameters per link, θ_i = [m_i, m_i l_ci, m_i l_ci², I_i]
(θ ∈ ℝ¹²; the paper's adaptive simulation uses L = 0_{4×4}, i.e. some 4-parameter lumping it
does not give; with L = 0 the choice does not matter). The kernels read θ from the
parameter array, so a model-error ``model_p`` is just a different θ.

Actuators (*ours*, the paper gives none): τ = Jᵀ F at the three joints, saturated at
±150 N·m per joint. Why 150: it is the rated torque of the shoulder/elbow joints of a
UR5-class arm of similar size (0.85 m reach, 5 kg payload) and ~7.5× the largest static
gravity torque of this arm (19.6 N·m at the shoulder with links 2-3 horizontal), so the
limit does not bind while the arm follows the paper's circle but does bound the very
large forces the paper's k_1 = 5e4 N/m can command (tens of kN at ‖δx‖ ≈ a_i).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rehab_envs.core.components import Plant, PlantKernels, resolve_params
from rehab_envs.core.layout import Entry, Layout
from rehab_envs.core.shared_kernels import cross3 as _cross, ideal_measure
from rehab_envs.core.linalg import mm, mtm, mtv, mv
from rehab_envs.core.mj_loop import mj_point_force


@dataclass(frozen=True)
class RRRParams:
    """Parameters of the RRR arm (SI units). Defaults: zhang2015 §V-A unless marked."""

    lengths_m: tuple[float, float, float] = (0.5, 0.5, 0.5)
    com_m: tuple[float, float, float] = (0.25, 0.25, 0.25)        # joint → COM
    masses_kg: tuple[float, float, float] = (2.0, 2.0, 2.0)
    inertias_kgm2: tuple[float, float, float] = (1.0, 1.0, 1.0)   # isotropic, about COM
    gravity_m_s2: float = 9.81                                   # *ours*: along −y
    torque_limit_nm: float = 150.0                               # *ours*, see module doc
    workspace_margin_m: float = 0.02          # *ours*: distance kept from singular poses
    hand_capacity_n: float = 40.0             # *ours*: healthy hand force per axis
    rho_sign: float = -1.0    # IK branch: sign of ρ (the paper's q0 has ρ < 0)
    elbow_sign: float = 1.0   # IK branch: sign of sin q_3 (the paper's q0 has q_3 = 1.2)

    def __post_init__(self):
        for name in ("lengths_m", "com_m", "masses_kg", "inertias_kgm2"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"RRRParams.{name} needs 3 finite values, got {getattr(self, name)}")
        if np.any(np.asarray(self.lengths_m) <= 0):
            raise ValueError(f"RRRParams.lengths_m must be > 0, got {self.lengths_m}")
        if np.any(np.asarray(self.masses_kg) < 0) or np.any(np.asarray(self.inertias_kgm2) < 0):
            raise ValueError("RRRParams.masses_kg and inertias_kgm2 must be >= 0, got "
                             f"{self.masses_kg}, {self.inertias_kgm2}")
        if not (self.gravity_m_s2 >= 0 and np.isfinite(self.gravity_m_s2)):
            raise ValueError(f"RRRParams.gravity_m_s2 must be finite and >= 0, got {self.gravity_m_s2}")
        if not (self.torque_limit_nm > 0):
            raise ValueError(f"RRRParams.torque_limit_nm must be > 0, got {self.torque_limit_nm}")
        if self.rho_sign not in (-1.0, 1.0) or self.elbow_sign not in (-1.0, 1.0):
            raise ValueError("RRRParams.rho_sign and elbow_sign must be ±1, got "
                             f"{self.rho_sign}, {self.elbow_sign}")
        if not (0 <= self.workspace_margin_m < 0.5 * min(self.lengths_m)):
            raise ValueError("RRRParams.workspace_margin_m must be in [0, min(l)/2), got "
                             f"{self.workspace_margin_m}")


# ---- parameter array layout (declared once, core/layout.py) -----------------------------
N_THETA = 12
RRR_PARAMS = Layout((
    Entry("lengths", 3, "m", "l_1, l_2, l_3"),
    Entry("com", 3, "m", "COM distance of each link from its joint"),
    Entry("gravity", 1, "m/s²", "along −y"),
    Entry("torque_limit", 1, "N·m", "per joint"),
    Entry("theta", N_THETA, "SI", "θ: per link (m, m·l_c, m·l_c², I)"),
))
_o = RRR_PARAMS.offset
# module-level ints: numba freezes them as constants in the kernels
_P_LEN_, _P_COM, _P_G, _P_TLIM, _P_TH = (_o("lengths"), _o("com"), _o("gravity"),
                                         _o("torque_limit"), _o("theta"))
_P_N = RRR_PARAMS.size


def theta(params: RRRParams) -> np.ndarray:
    """The 12 dynamic parameters θ = [m_i, m_i l_ci, m_i l_ci², I_i]_{i=1..3}."""
    out = []
    for m, c, inertia in zip(params.masses_kg, params.com_m, params.inertias_kgm2):
        out += [m, m * c, m * c * c, inertia]
    return np.array(out, float)


def param_array(params: RRRParams, theta_override: np.ndarray | None = None) -> np.ndarray:
    th = theta(params) if theta_override is None else np.asarray(theta_override, float)
    if th.shape != (N_THETA,) or not np.all(np.isfinite(th)):
        raise ValueError(f"RRR: theta must be {N_THETA} finite values, got shape {th.shape}")
    return RRR_PARAMS.pack(dict(lengths=params.lengths_m, com=params.com_m,
                                gravity=params.gravity_m_s2,
                                torque_limit=params.torque_limit_nm, theta=th))


# ---- kinematics -----------------------------------------------------------------------

@njit(cache=True)
def frames(q, p):
    """Reference geometry: joint points P[i], joint axes Z[i], link directions E[i] (rows, world frame), and x."""
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    P = np.zeros((3, 3))
    Z = np.zeros((3, 3))
    E = np.zeros((3, 3))
    Z[0, 1] = 1.0
    E[0, 1] = 1.0
    P[1, 1] = p[_P_LEN_]
    Z[1, 0] = s1
    Z[1, 2] = c1
    Z[2, 0] = s1
    Z[2, 2] = c1
    a2 = q[1]
    a3 = q[1] + q[2]
    E[1, 0] = c1 * np.cos(a2)
    E[1, 1] = np.sin(a2)
    E[1, 2] = -s1 * np.cos(a2)
    E[2, 0] = c1 * np.cos(a3)
    E[2, 1] = np.sin(a3)
    E[2, 2] = -s1 * np.cos(a3)
    for k in range(3):
        P[2, k] = P[1, k] + p[_P_LEN_ + 1] * E[1, k]
    x = np.empty(3)
    for k in range(3):
        x[k] = P[2, k] + p[_P_LEN_ + 2] * E[2, k]
    return P, Z, E, x


@njit(cache=True)
def _jacobians(q, qd, p):
    """Reference (general serial chain, slow): per-link Jacobians and their time derivatives (columns = joints).

    Jo[i]: velocity of link i's origin (joint i), Je[i]: d(e_i)/dt = ω_i × e_i,
    Jw[i]: angular velocity; Jod, Jed, Jwd their time derivatives; J, Jd the end effector's;
    W[i] = ω_i. Uses ∂(point)/∂q_j = z_j × (point − p_j), ż_j = ω_{j−1} × z_j.
    """
    P, Z, E, x = frames(q, p)
    W = np.zeros((3, 3))          # ω_i
    Zd = np.zeros((3, 3))         # ż_j
    acc = np.zeros(3)
    for i in range(3):
        Zd[i] = _cross(acc, Z[i])
        acc = acc + Z[i] * qd[i]
        W[i] = acc
    Jo = np.zeros((3, 3, 3))
    Je = np.zeros((3, 3, 3))
    Jw = np.zeros((3, 3, 3))
    Jod = np.zeros((3, 3, 3))
    Jed = np.zeros((3, 3, 3))
    Jwd = np.zeros((3, 3, 3))
    # point velocities: joint points and the end effector
    Pv = np.zeros((3, 3))
    for i in range(3):
        for j in range(i):
            Pv[i] += _cross(Z[j], P[i] - P[j]) * qd[j]
    xv = np.zeros(3)
    for j in range(3):
        xv += _cross(Z[j], x - P[j]) * qd[j]
    for i in range(3):
        ed = _cross(W[i], E[i])
        for j in range(i + 1):
            Jw[i, :, j] = Z[j]
            Jwd[i, :, j] = Zd[j]
            Je[i, :, j] = _cross(Z[j], E[i])
            Jed[i, :, j] = _cross(Zd[j], E[i]) + _cross(Z[j], ed)
            if j < i:
                r = P[i] - P[j]
                Jo[i, :, j] = _cross(Z[j], r)
                Jod[i, :, j] = _cross(Zd[j], r) + _cross(Z[j], Pv[i] - Pv[j])
    J = np.zeros((3, 3))
    Jd = np.zeros((3, 3))
    for j in range(3):
        r = x - P[j]
        J[:, j] = _cross(Z[j], r)
        Jd[:, j] = _cross(Zd[j], r) + _cross(Z[j], xv - Pv[j])
    return Jo, Je, Jw, Jod, Jed, Jwd, J, Jd, W, x, xv




@njit(cache=True)
def _skewmul(w, A):
    """[w]× A (A 3×n)."""
    out = np.empty_like(A)
    for j in range(A.shape[1]):
        out[:, j] = _cross(w, A[:, j])
    return out


# ---- reference joint-space dynamics (general serial chain; tests cross-check) ----------

@njit(cache=True)
def joint_dynamics_ne(q, qd, p):
    """(M, C, g) from per-link Jacobians with the Newton–Euler C (reference for the tests)."""
    Jo, Je, Jw, Jod, Jed, Jwd, J, Jd, W, x, xv = _jacobians(q, qd, p)
    M = np.zeros((3, 3))
    C = np.zeros((3, 3))
    g = np.zeros(3)
    grav = p[_P_G]
    for i in range(3):
        o = _P_TH + 4 * i
        m, h, k, I = p[o], p[o + 1], p[o + 2], p[o + 3]
        Joi, Jei, Jwi = Jo[i], Je[i], Jw[i]
        oe = mtm(Joi, Jei)
        M += m * mtm(Joi, Joi) + h * (oe + oe.T) + k * mtm(Jei, Jei) + I * mtm(Jwi, Jwi)
        C += (m * mtm(Joi, Jod[i]) + h * (mtm(Joi, Jed[i]) + mtm(Jei, Jod[i]))
              + k * mtm(Jei, Jed[i]) + I * (mtm(Jwi, Jwd[i]) + mtm(Jwi, _skewmul(W[i], Jwi))))
        for j in range(3):
            g[j] += grav * (m * Joi[1, j] + h * Jei[1, j])
    return M, C, g


@njit(cache=True)
def joint_regressor_ne(q, qd, qr_d, qr_dd, p):
    """Y_d of :func:`joint_dynamics_ne` (reference for the tests)."""
    Jo, Je, Jw, Jod, Jed, Jwd, J, Jd, W, x, xv = _jacobians(q, qd, p)
    Y = np.zeros((3, N_THETA))
    grav = p[_P_G]
    for i in range(3):
        ao = mv(Jo[i], qr_dd) + mv(Jod[i], qr_d)
        ae = mv(Je[i], qr_dd) + mv(Jed[i], qr_d)
        aw = mv(Jw[i], qr_dd) + mv(Jwd[i], qr_d) + _cross(W[i], mv(Jw[i], qr_d))
        cm = mtv(Jo[i], ao)
        ch = mtv(Jo[i], ae) + mtv(Je[i], ao)
        ck = mtv(Je[i], ae)
        ci = mtv(Jw[i], aw)
        for j in range(3):
            Y[j, 4 * i] = cm[j] + grav * Jo[i][1, j]
            Y[j, 4 * i + 1] = ch[j] + grav * Je[i][1, j]
            Y[j, 4 * i + 2] = ck[j]
            Y[j, 4 * i + 3] = ci[j]
    return Y


# ---- closed-form kinematics and dynamics (the hot path) --------------------------------
# With joint 1 vertical and joints 2, 3 parallel and horizontal, the arm is a planar 2-link
# arm (q2, q3) turning about y. With ρ = l2 c2 + l3 c23 and θ_i = (m_i, h_i = m_i l_ci,
# k_i = m_i l_ci², I_i) the kinetic energy is
#   T = ½ M11 q̇1² + ½ [q̇2 q̇3] M_planar [q̇2 q̇3]ᵀ,
#   M11 = I1 + I2 + I3 + k2 c2² + m3 l2² c2² + 2 l2 h3 c2 c23 + k3 c23²,
#   M22 = I2 + I3 + k2 + m3 l2² + k3 + 2 l2 h3 c3,  M23 = I3 + k3 + l2 h3 c3,  M33 = I3 + k3,
# (M12 = M13 = 0), C is the Christoffel form (Ṁ − 2C skew) and, y up,
#   g = g_acc [0, h2 c2 + m3 l2 c2 + h3 c23, h3 c23].
# Link 1's m, h, k do no work (its COM is on the joint-1 axis): their regressor columns are 0.

@njit(cache=True)
def forward_kinematics(q, p):
    """End-effector position x(q) in metres (closed form of the module doc)."""
    l1, l2, l3 = p[_P_LEN_], p[_P_LEN_ + 1], p[_P_LEN_ + 2]
    rho = l2 * np.cos(q[1]) + l3 * np.cos(q[1] + q[2])
    x = np.empty(3)
    x[0] = rho * np.cos(q[0])
    x[1] = l1 + l2 * np.sin(q[1]) + l3 * np.sin(q[1] + q[2])
    x[2] = -rho * np.sin(q[0])
    return x


@njit(cache=True)
def jacobian_and_rate(q, qd, p):
    """(J, J̇) with ẋ = J q̇."""
    l2, l3 = p[_P_LEN_ + 1], p[_P_LEN_ + 2]
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
    w23 = qd[1] + qd[2]
    rho = l2 * c2 + l3 * c23
    r2 = -l2 * s2 - l3 * s23
    r3 = -l3 * s23
    y3 = l3 * c23
    rhod = r2 * qd[1] + r3 * qd[2]
    r2d = -l2 * c2 * qd[1] - l3 * c23 * w23
    r3d = -l3 * c23 * w23
    y3d = -l3 * s23 * w23
    J = np.empty((3, 3))
    Jd = np.empty((3, 3))
    J[0, 0] = -rho * s1
    J[0, 1] = c1 * r2
    J[0, 2] = c1 * r3
    J[1, 0] = 0.0
    J[1, 1] = rho
    J[1, 2] = y3
    J[2, 0] = -rho * c1
    J[2, 1] = -s1 * r2
    J[2, 2] = -s1 * r3
    Jd[0, 0] = -rhod * s1 - rho * c1 * qd[0]
    Jd[0, 1] = -s1 * qd[0] * r2 + c1 * r2d
    Jd[0, 2] = -s1 * qd[0] * r3 + c1 * r3d
    Jd[1, 0] = 0.0
    Jd[1, 1] = rhod
    Jd[1, 2] = y3d
    Jd[2, 0] = -rhod * c1 + rho * s1 * qd[0]
    Jd[2, 1] = -c1 * qd[0] * r2 - s1 * r2d
    Jd[2, 2] = -c1 * qd[0] * r3 - s1 * r3d
    return J, Jd


@njit(cache=True)
def jacobian(q, p):
    """ẋ = J(q) q̇."""
    return jacobian_and_rate(q, np.zeros(3), p)[0]


@njit(cache=True)
def _inv3(A):
    """Inverse of a 3×3 matrix by cofactors (inf/NaN if singular)."""
    out = np.empty((3, 3))
    out[0, 0] = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    out[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    out[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    out[1, 0] = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    out[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    out[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    out[2, 0] = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    out[2, 1] = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    out[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    det = A[0, 0] * out[0, 0] + A[0, 1] * out[1, 0] + A[0, 2] * out[2, 0]
    return out / det


@njit(cache=True)
def _mcg(q, qd, th, p):
    """Scalars of M, C (Christoffel) and g for parameters ``th`` (12 values)."""
    return _mcg_cs(np.cos(q[1]), np.sin(q[1]), np.cos(q[2]), np.sin(q[2]),
                   np.cos(q[1] + q[2]), np.sin(q[1] + q[2]), th, p)


@njit(cache=True)
def _mcg_cs(c2, s2, c3, s3, c23, s23, th, p):
    """:func:`_mcg` from the cosines and sines of q2, q3 and q2 + q3."""
    l2 = p[_P_LEN_ + 1]
    grav = p[_P_G]
    I1 = th[3]
    h2, k2, I2 = th[5], th[6], th[7]
    m3, h3, k3, I3 = th[8], th[9], th[10], th[11]
    b = l2 * h3
    kk = k2 + m3 * l2 * l2
    M11 = I1 + I2 + I3 + kk * c2 * c2 + 2.0 * b * c2 * c23 + k3 * c23 * c23
    M22 = I2 + I3 + kk + k3 + 2.0 * b * c3
    M23 = I3 + k3 + b * c3
    M33 = I3 + k3
    # ∂M11/∂q2, ∂M11/∂q3
    f2 = -2.0 * kk * c2 * s2 - 2.0 * b * (s2 * c23 + c2 * s23) - 2.0 * k3 * c23 * s23
    f3 = -2.0 * b * c2 * s23 - 2.0 * k3 * c23 * s23
    g2 = grav * (h2 * c2 + m3 * l2 * c2 + h3 * c23)
    g3 = grav * h3 * c23
    return M11, M22, M23, M33, f2, f3, b * s3, g2, g3


@njit(cache=True)
def _dyn(q, qd, vr, ar, th, p):
    """M(q) ar + C(q, q̇) vr + g(q) for parameters ``th`` (linear in th)."""
    out = np.empty(3)
    out[0], out[1], out[2] = _dyn_cs(np.cos(q[1]), np.sin(q[1]), np.cos(q[2]), np.sin(q[2]),
                                     np.cos(q[1] + q[2]), np.sin(q[1] + q[2]), qd, vr, ar, th, p)
    return out


@njit(cache=True)
def _dyn_cs(c2, s2, c3, s3, c23, s23, qd, vr, ar, th, p):
    """:func:`_dyn` as three scalars from the cosines and sines of q2, q3 and q2 + q3 (the
    regressor evaluates it for 8 unit θ at one posture)."""
    M11, M22, M23, M33, f2, f3, bs3, g2, g3 = _mcg_cs(c2, s2, c3, s3, c23, s23, th, p)
    # C = [[½(f2 q̇2 + f3 q̇3), ½ f2 q̇1, ½ f3 q̇1], [−½ f2 q̇1, −b s3 q̇3, −b s3 (q̇2 + q̇3)],
    #      [−½ f3 q̇1, b s3 q̇2, 0]]
    o0 = (M11 * ar[0] + 0.5 * (f2 * qd[1] + f3 * qd[2]) * vr[0]
          + 0.5 * qd[0] * (f2 * vr[1] + f3 * vr[2]))
    o1 = (M22 * ar[1] + M23 * ar[2] - 0.5 * f2 * qd[0] * vr[0]
          - bs3 * qd[2] * vr[1] - bs3 * (qd[1] + qd[2]) * vr[2] + g2)
    o2 = M23 * ar[1] + M33 * ar[2] - 0.5 * f3 * qd[0] * vr[0] + bs3 * qd[1] * vr[1] + g3
    return o0, o1, o2


@njit(cache=True)
def joint_dynamics(q, qd, p):
    """(M, C, g) of ``M q̈ + C q̇ + g = τ + Jᵀ f_h`` (closed form, θ read from ``p``)."""
    th = p[_P_TH:_P_TH + N_THETA]
    M11, M22, M23, M33, f2, f3, bs3, g2, g3 = _mcg(q, qd, th, p)
    M = np.zeros((3, 3))
    M[0, 0] = M11
    M[1, 1] = M22
    M[1, 2] = M23
    M[2, 1] = M23
    M[2, 2] = M33
    C = np.zeros((3, 3))
    C[0, 0] = 0.5 * (f2 * qd[1] + f3 * qd[2])
    C[0, 1] = 0.5 * f2 * qd[0]
    C[0, 2] = 0.5 * f3 * qd[0]
    C[1, 0] = -0.5 * f2 * qd[0]
    C[1, 1] = -bs3 * qd[2]
    C[1, 2] = -bs3 * (qd[1] + qd[2])
    C[2, 0] = -0.5 * f3 * qd[0]
    C[2, 1] = bs3 * qd[1]
    g = np.zeros(3)
    g[1] = g2
    g[2] = g3
    return M, C, g


@njit(cache=True)
def joint_regressor(q, qd, qr_d, qr_dd, p):
    """Y_d (3×12) with ``Y_d θ = M q̈_r + (½Ṁ + S) q̇_r + g`` (eq 9's regressor): column j is
    the dynamics evaluated with θ = e_j, since they are linear in θ."""
    Y = np.zeros((3, N_THETA))
    e = np.zeros(N_THETA)
    c2, s2, c3, s3 = np.cos(q[1]), np.sin(q[1]), np.cos(q[2]), np.sin(q[2])
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])       # once for the 8 columns
    for j in (3, 5, 6, 7, 8, 9, 10, 11):   # columns 0, 1, 2, 4 (m1, h1, k1, m2) are zero
        e[j] = 1.0
        Y[0, j], Y[1, j], Y[2, j] = _dyn_cs(c2, s2, c3, s3, c23, s23, qd, qr_d, qr_dd, e, p)
        e[j] = 0.0
    return Y


# ---- 3×3 matrices as row-major 9-tuples: the task-space model without temporaries ------

@njit(cache=True)
def _mm3(A, B):
    """A @ B of 3×3 row-major 9-tuples (the sums of core.linalg.mm, in its order)."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
            A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
            A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@njit(cache=True)
def _mtm3(A, B):
    """Aᵀ @ B of 3×3 row-major 9-tuples (core.linalg.mtm's sums, in its order)."""
    return (A[0] * B[0] + A[3] * B[3] + A[6] * B[6],
            A[0] * B[1] + A[3] * B[4] + A[6] * B[7],
            A[0] * B[2] + A[3] * B[5] + A[6] * B[8],
            A[1] * B[0] + A[4] * B[3] + A[7] * B[6],
            A[1] * B[1] + A[4] * B[4] + A[7] * B[7],
            A[1] * B[2] + A[4] * B[5] + A[7] * B[8],
            A[2] * B[0] + A[5] * B[3] + A[8] * B[6],
            A[2] * B[1] + A[5] * B[4] + A[8] * B[7],
            A[2] * B[2] + A[5] * B[5] + A[8] * B[8])


@njit(cache=True)
def _sub3(A, B):
    return (A[0] - B[0], A[1] - B[1], A[2] - B[2], A[3] - B[3], A[4] - B[4], A[5] - B[5],
            A[6] - B[6], A[7] - B[7], A[8] - B[8])


@njit(cache=True)
def _inv3t(A):
    """:func:`_inv3` of a 9-tuple (cofactors over the determinant, the same operations)."""
    o00 = A[4] * A[8] - A[5] * A[7]
    o01 = A[2] * A[7] - A[1] * A[8]
    o02 = A[1] * A[5] - A[2] * A[4]
    o10 = A[5] * A[6] - A[3] * A[8]
    o11 = A[0] * A[8] - A[2] * A[6]
    o12 = A[2] * A[3] - A[0] * A[5]
    o20 = A[3] * A[7] - A[4] * A[6]
    o21 = A[1] * A[6] - A[0] * A[7]
    o22 = A[0] * A[4] - A[1] * A[3]
    det = A[0] * o00 + A[1] * o10 + A[2] * o20
    return (o00 / det, o01 / det, o02 / det, o10 / det, o11 / det, o12 / det,
            o20 / det, o21 / det, o22 / det)


@njit(cache=True)
def _put3(A, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[3 * i + j]
    return out


@njit(cache=True)
def _jac_rate_t(s, p):
    """(J, J̇) of :func:`jacobian_and_rate` as 9-tuples (the same expressions)."""
    l2, l3 = p[_P_LEN_ + 1], p[_P_LEN_ + 2]
    qd0, qd1, qd2 = s[3], s[4], s[5]
    c1, s1 = np.cos(s[0]), np.sin(s[0])
    c2, s2 = np.cos(s[1]), np.sin(s[1])
    c23, s23 = np.cos(s[1] + s[2]), np.sin(s[1] + s[2])
    w23 = qd1 + qd2
    rho = l2 * c2 + l3 * c23
    r2 = -l2 * s2 - l3 * s23
    r3 = -l3 * s23
    y3 = l3 * c23
    rhod = r2 * qd1 + r3 * qd2
    r2d = -l2 * c2 * qd1 - l3 * c23 * w23
    r3d = -l3 * c23 * w23
    y3d = -l3 * s23 * w23
    J = (-rho * s1, c1 * r2, c1 * r3, 0.0, rho, y3, -rho * c1, -s1 * r2, -s1 * r3)
    Jd = (-rhod * s1 - rho * c1 * qd0, -s1 * qd0 * r2 + c1 * r2d, -s1 * qd0 * r3 + c1 * r3d,
          0.0, rhod, y3d,
          -rhod * c1 + rho * s1 * qd0, -c1 * qd0 * r2 - s1 * r2d, -c1 * qd0 * r3 - s1 * r3d)
    return J, Jd


# ---- the kernel ABI ---------------------------------------------------------------------

@njit(cache=True)
def observe(s, p, x=None, xd=None):
    if x is None:
        x = np.empty(3)
    if xd is None:
        xd = np.empty(3)
    l1, l2, l3 = p[_P_LEN_], p[_P_LEN_ + 1], p[_P_LEN_ + 2]
    c1, s1 = np.cos(s[0]), np.sin(s[0])
    c2, s2 = np.cos(s[1]), np.sin(s[1])
    c23, s23 = np.cos(s[1] + s[2]), np.sin(s[1] + s[2])
    # forward_kinematics and J q̇ (jacobian_and_rate's J), each term once
    rho = l2 * c2 + l3 * c23
    r2 = -l2 * s2 - l3 * s23
    r3 = -l3 * s23
    x[0] = rho * c1
    x[1] = l1 + l2 * s2 + l3 * s23
    x[2] = -rho * s1
    qd0, qd1, qd2 = s[3], s[4], s[5]
    xd[0] = (-rho * s1) * qd0 + (c1 * r2) * qd1 + (c1 * r3) * qd2
    xd[1] = 0.0 * qd0 + rho * qd1 + (l3 * c23) * qd2
    xd[2] = (-rho * c1) * qd0 + (-s1 * r2) * qd1 + (-s1 * r3) * qd2
    return x, xd


@njit(cache=True)
def task_model(s, p, x=None, xd=None, D_out=None, C_out=None, G_out=None):
    """(x, ẋ, D̂, Ĉ, Ĝ): D̂ = J⁻ᵀMJ⁻¹, Ĉ = J⁻ᵀ(C − M J⁻¹ J̇)J⁻¹, Ĝ = J⁻ᵀ g.

    The products of :func:`joint_dynamics`' M, C, g and J⁻¹ in 9-tuples (no temporaries),
    the same sums in the same order as the array form.
    """
    if D_out is None:
        D_out = np.empty((3, 3))
    if C_out is None:
        C_out = np.empty((3, 3))
    if G_out is None:
        G_out = np.empty(3)
    qd0, qd1, qd2 = s[3], s[4], s[5]
    M11, M22, M23, M33, f2, f3, bs3, g2, g3 = _mcg(s[:3], s[3:6], p[_P_TH:_P_TH + N_THETA], p)
    M = (M11, 0.0, 0.0, 0.0, M22, M23, 0.0, M23, M33)
    C = (0.5 * (f2 * qd1 + f3 * qd2), 0.5 * f2 * qd0, 0.5 * f3 * qd0,
         -0.5 * f2 * qd0, -bs3 * qd2, -bs3 * (qd1 + qd2),
         -0.5 * f3 * qd0, bs3 * qd1, 0.0)
    J, Jd = _jac_rate_t(s, p)
    Ji = _inv3t(J)
    _put3(_mtm3(Ji, _mm3(M, Ji)), D_out)
    _put3(_mtm3(Ji, _mm3(_sub3(C, _mm3(M, _mm3(Ji, Jd))), Ji)), C_out)
    for i in range(3):      # Ĝ = J⁻ᵀ g with g = (0, g2, g3)
        G_out[i] = Ji[i] * 0.0 + Ji[3 + i] * g2 + Ji[6 + i] * g3
    x, xd = observe(s, p, x, xd)
    return x, xd, D_out, C_out, G_out


model = task_model


@njit(cache=True)
def regressor(s, v, a, p, Y=None):
    """Task-space Y (3×12) with ``Y θ = D̂ a + Ĉ(s) v + Ĝ`` (= J⁻ᵀ Y_d(q, q̇, J⁻¹v, J⁻¹(a − J̇J⁻¹v)))."""
    q = s[:3]
    qd = s[3:6]
    J, Jd = jacobian_and_rate(q, qd, p)
    Ji = _inv3(J)
    qv = mv(Ji, v)
    qa = mv(Ji, a - mv(Jd, qv))
    return mtm(Ji, joint_regressor(q, qd, qv, qa, p), Y)


@njit(cache=True)
def actuate(s, F_cmd, p, tau=None, F_eff=None):
    """Joint torques τ = Jᵀ F saturated at ±limit, and the force F_eff = J⁻ᵀ τ they make."""
    J = jacobian(s[:3], p)
    tau = mtv(J, F_cmd, tau)
    if F_eff is None:
        F_eff = np.empty(3)
    lim = p[_P_TLIM]
    sat = False
    for i in range(3):
        if tau[i] > lim or tau[i] < -lim:
            sat = True
            tau[i] = min(max(tau[i], -lim), lim)
    if not sat:
        F_eff[:] = F_cmd
        return tau, F_eff
    return tau, mtv(_inv3(J), tau, F_eff)


@njit(cache=True)
def deriv(s, u, f_h, p, out=None):
    """ṡ for s = [q, q̇]: q̈ = M⁻¹(τ + Jᵀ f_h − C q̇ − g) (M is block diagonal: 1 + 2×2).

    :func:`_mcg` and the C q̇ + g of :func:`_dyn` (a = 0, v = q̇) and J of
    :func:`jacobian_and_rate`, each trigonometric term evaluated once, in scalars.
    """
    if out is None:
        out = np.empty(6)
    l2, l3 = p[_P_LEN_ + 1], p[_P_LEN_ + 2]
    q0, q1, q2, qd0, qd1, qd2 = s[0], s[1], s[2], s[3], s[4], s[5]
    c1, s1 = np.cos(q0), np.sin(q0)
    c2, s2 = np.cos(q1), np.sin(q1)
    c3, s3 = np.cos(q2), np.sin(q2)
    c23, s23 = np.cos(q1 + q2), np.sin(q1 + q2)
    rho = l2 * c2 + l3 * c23
    r2 = -l2 * s2 - l3 * s23
    r3 = -l3 * s23
    M11, M22, M23, M33, f2, f3, bs3, g2, g3 = _mcg_cs(c2, s2, c3, s3, c23, s23,
                                                      p[_P_TH:_P_TH + N_THETA], p)
    # C q̇ + g
    h0 = 0.5 * (f2 * qd1 + f3 * qd2) * qd0 + 0.5 * qd0 * (f2 * qd1 + f3 * qd2)
    h1 = -0.5 * f2 * qd0 * qd0 - bs3 * qd2 * qd1 - bs3 * (qd1 + qd2) * qd2 + g2
    h2_ = -0.5 * f3 * qd0 * qd0 + bs3 * qd1 * qd1 + g3
    r0 = u[0] + (-rho * s1) * f_h[0] + (-rho * c1) * f_h[2] - h0
    r1 = u[1] + (c1 * r2) * f_h[0] + rho * f_h[1] + (-s1 * r2) * f_h[2] - h1
    r2_ = u[2] + (c1 * r3) * f_h[0] + (l3 * c23) * f_h[1] + (-s1 * r3) * f_h[2] - h2_
    det = M22 * M33 - M23 * M23
    out[0] = qd0
    out[1] = qd1
    out[2] = qd2
    out[3] = r0 / M11
    out[4] = (M33 * r1 - M23 * r2_) / det
    out[5] = (M22 * r2_ - M23 * r1) / det
    return out


@njit(cache=True)
def human_jacobian(s, p, J=None):
    """Identity: the patient acts at the end effector (an end-point plant)."""
    if J is None:
        J = np.empty((3, 3))
    J[:] = 0.0
    for i in range(3):
        J[i, i] = 1.0
    return J


measure = ideal_measure   # an ideal end-effector force sensor


# ---- plain-numpy helpers (tests, reset, rendering) --------------------------------------

def inverse_kinematics(x, params: RRRParams) -> np.ndarray:
    """Joint angles reaching x on the configured branch (rho_sign, elbow_sign); ValueError if out of reach."""
    x = np.asarray(x, float)
    l1, l2, l3 = params.lengths_m
    rho = params.rho_sign * np.hypot(x[0], x[2])
    h = x[1] - l1
    c3 = (rho * rho + h * h - l2 * l2 - l3 * l3) / (2 * l2 * l3)
    if not -1.0 <= c3 <= 1.0:
        raise ValueError(f"RRR: x = {x.tolist()} m is out of reach (|x − shoulder| must be in "
                         f"[{abs(l2 - l3)}, {l2 + l3}] m)")
    q3 = params.elbow_sign * np.arccos(c3)
    q2 = np.arctan2(h, rho) - np.arctan2(l3 * np.sin(q3), l2 + l3 * np.cos(q3))
    q1 = np.arctan2(-x[2] / rho, x[0] / rho) if rho != 0 else 0.0
    return np.angle(np.exp(1j * np.array([q1, q2, q3])))     # wrapped to (−π, π]


def link_kinetic_energy(q, qd, params: RRRParams) -> float:
    """Σ ½ m |v_COM|² + ½ I |ω|², straight from the COM velocities (independent of θ)."""
    p = param_array(params)
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    h = 1e-7
    P, Z, E, x = frames(q, p)
    ke = 0.0
    w = np.zeros(3)
    for i in range(3):
        w = w + Z[i] * qd[i]
        com = lambda qq: frames(qq, p)[0][i] + params.com_m[i] * frames(qq, p)[2][i]  # noqa: E731
        v = (com(q + h * qd) - com(q - h * qd)) / (2 * h)
        ke += 0.5 * params.masses_kg[i] * v @ v + 0.5 * params.inertias_kgm2[i] * w @ w
    return float(ke)


class RRR(Plant):
    """The RRR arm behind the :class:`~rehab_envs.core.components.Plant` API."""

    name = "rrr"
    dim = 3
    n_state = 6
    n_u = 3
    n_sensor_noise = 0
    coord_names = ("x", "y", "z")
    coord_unit = "m"
    force_unit = "N"
    kernels = PlantKernels(observe=observe, model=model, regressor=regressor, actuate=actuate,
                           deriv=deriv, measure=measure, human_jacobian=human_jacobian)
    paper_q0_rad = (2.3, 2.7, 1.2)   # zhang2015 §V-A

    def __init__(self, params: RRRParams | None = None, **overrides):
        self.params = resolve_params("RRR", RRRParams, params, overrides)
        self.human_capacity = np.full(3, self.params.hand_capacity_n)
        self._p = param_array(self.params)

    # -- Plant API --
    def param_array(self) -> np.ndarray:
        return self._p.copy()

    def model_param_array(self, theta: np.ndarray | None = None, **variant) -> np.ndarray:
        """``model_p``: the true parameters, or with the dynamic parameters replaced by ``theta``."""
        self._check_variant(variant, "theta")
        return param_array(self.params, theta)

    def theta(self) -> np.ndarray:
        return theta(self.params)

    def state_from_joints(self, q, qd=(0.0, 0.0, 0.0)) -> np.ndarray:
        return np.concatenate([np.asarray(q, float), np.asarray(qd, float)])

    def initial_state(self, x0, xdot0) -> np.ndarray:
        x0 = np.asarray(x0, float)
        if x0.shape != (3,) or not self.contains(x0):
            raise ValueError(f"RRR: start {np.asarray(x0).tolist()} m is outside the workspace")
        q = inverse_kinematics(x0, self.params)
        qd = np.linalg.solve(jacobian(q, self._p), np.asarray(xdot0, float))
        return np.concatenate([q, qd])

    def contains(self, x) -> bool:
        """Reachable and away from the singularities det J = l2 l3 sin q3 · ρ = 0.

        Keeps ``workspace_margin_m`` from full stretch / fold (|x − shoulder| within
        [|l2 − l3| + margin, l2 + l3 − margin]) and from the vertical axis through joint 1.
        """
        x = np.asarray(x, float)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            return False
        l1, l2, l3 = self.params.lengths_m
        mg = self.params.workspace_margin_m
        d = np.linalg.norm(x - np.array([0.0, l1, 0.0]))
        return bool(abs(l2 - l3) + mg <= d <= l2 + l3 - mg and np.hypot(x[0], x[2]) >= mg)

    # -- MuJoCo backend --
    def mjcf(self) -> str:
        return rrr_mjcf(self.params)

    def mujoco_reset(self, model, data, s) -> None:
        import mujoco
        data.qpos[:] = s[:3]
        data.qvel[:] = s[3:6]
        data.qfrc_applied[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)

    def mujoco_state(self, model, data) -> np.ndarray:
        return np.concatenate([data.qpos[:3], data.qvel[:3]])

    def mujoco_apply(self, model, data, u, f_h) -> None:
        import mujoco
        data.ctrl[:3] = u
        data.qfrc_applied[:] = 0.0
        sid = model.site("ee").id
        mujoco.mj_applyFT(model, data, np.asarray(f_h, float), np.zeros(3),
                          data.site_xpos[sid].copy(), model.site_bodyid[sid], data.qfrc_applied)

    def mujoco_kernels(self):
        return mj_apply, mj_state

    def mujoco_ids(self, model) -> np.ndarray:
        sid = model.site("ee").id
        return np.array([sid, model.site_bodyid[sid]], dtype=np.int64)


# ---- the same two methods as kernels of the compiled MuJoCo loop (core/mj_loop.py) --------

@njit(cache=True)
def mj_apply(fns, mp, dp, mj, u, f_h, p):
    """:meth:`RRR.mujoco_apply`: joint torques u, the patient's force at site ``ee``."""
    ctrl, qfrc, ids = mj[2], mj[3], mj[5]
    for i in range(3):
        ctrl[i] = u[i]
    qfrc[:] = 0.0
    mj_point_force(fns, mp, dp, mj, f_h, ids[0], ids[1])


@njit(cache=True)
def mj_state(fns, mp, dp, mj, p):
    """:meth:`RRR.mujoco_state`: s = (q, q̇)."""
    qpos, qvel = mj[0], mj[1]
    s = np.empty(6)
    for i in range(3):
        s[i] = qpos[i]
        s[3 + i] = qvel[i]
    return s


def rrr_mjcf(params: RRRParams, timestep_s: float = 0.001) -> str:
    """MJCF of the same arm, every number from ``params``; hinge angles equal q."""
    L, Lc, m, I = params.lengths_m, params.com_m, params.masses_kg, params.inertias_kgm2
    lim = params.torque_limit_nm
    tiny = 1e-9
    col = "0.2 0.4 0.8 1"

    def inertial(pos, i):
        return (f'<inertial pos="{pos}" mass="{max(m[i], tiny):.9g}" '
                f'diaginertia="{max(I[i], tiny):.9g} {max(I[i], tiny):.9g} {max(I[i], tiny):.9g}"/>')

    return f"""<mujoco model="rrr_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep_s}" gravity="0 {-params.gravity_m_s2:.9g} 0" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="1 3 1" dir="-0.3 -1 -0.3"/>
    <camera name="side" pos="2.2 1.2 2.2" xyaxes="0.707 0 -0.707 -0.25 0.935 -0.25"/>
    <body name="link1" pos="0 0 0">
      <joint name="q1" type="hinge" axis="0 1 0"/>
      {inertial(f"0 {Lc[0]:.9g} 0", 0)}
      <geom type="capsule" fromto="0 0 0 0 {L[0]:.9g} 0" size="0.03" contype="0" conaffinity="0" rgba="{col}"/>
      <body name="link2" pos="0 {L[0]:.9g} 0">
        <joint name="q2" type="hinge" axis="0 0 1"/>
        {inertial(f"{Lc[1]:.9g} 0 0", 1)}
        <geom type="capsule" fromto="0 0 0 {L[1]:.9g} 0 0" size="0.025" contype="0" conaffinity="0" rgba="{col}"/>
        <body name="link3" pos="{L[1]:.9g} 0 0">
          <joint name="q3" type="hinge" axis="0 0 1"/>
          {inertial(f"{Lc[2]:.9g} 0 0", 2)}
          <geom type="capsule" fromto="0 0 0 {L[2]:.9g} 0 0" size="0.02" contype="0" conaffinity="0" rgba="{col}"/>
          <site name="ee" pos="{L[2]:.9g} 0 0" size="0.03" rgba="1 0 0 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="q1" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
    <motor name="m2" joint="q2" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
    <motor name="m3" joint="q3" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
  </actuator>
</mujoco>
"""
