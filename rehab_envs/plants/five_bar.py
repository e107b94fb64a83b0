"""Five-bar parallel robot coupled to a 2-link human arm (Peng, Hou & Wang; peng).

The human-robot system is a redundantly actuated closed chain of three serial branches
meeting at the handle X = (x, y) in the horizontal plane (no gravity effect):

- branch 1: motor at A1 = (-L/2, 0), proximal link 1, distal link 3;
- branch 2: motor at A2 = (+L/2, 0), proximal link 2, distal link 4;
- branch 3: the patient's arm, shoulder S, upper arm link 5, forearm link 6.

Each branch i has joint vector q_i = [θ_i, φ_i] (absolute angle of the proximal link,
angle of the distal link relative to it) and the serial dynamics of eq 9,
``D_i q̈_i + C_i q̇_i = τ_i + J_iᵀ F_i``, with D_i, C_i as printed in §III-1. Mapping each
into task space (eqs 10–14) and summing (eqs 15–17, the interaction forces cancel):

    D̂ Ẍ + Ĉ Ẋ = J_r^{-T} τ + f_h,
    D̂ = Σ J_i^{-T} D_i J_i^{-1},   Ĉ = Σ J_i^{-T} (C_i − D_i J_i^{-1} J̇_i) J_i^{-1},

where τ are the two motor torques (``J_1^{-T} τ_1 + J_2^{-T} τ_2`` of eq 16 with the passive
joints' torques zero equals ``J_r^{-T} τ``) and ``f_h = J_3^{-T} τ_3`` is the patient's hand
force from the shoulder and elbow torques. The state is ``s = [x, y, ẋ, ẏ]``: the closed
chain has two degrees of freedom and every joint angle follows from X by inverse
kinematics of the three branches.

Corrections to the printed paper (derived again here):
- eq 24: the printed A is garbled. Differentiating branch i's distal-link constraint
  ``(x − a_i − l1 cosθ_i)² + (y − l1 sinθ_i)² = l3²`` (a_1 = −L/2, a_2 = +L/2) gives
  ``B Ẋ = A θ̇`` with B as printed (eq 25) and the *diagonal*
  ``A = l1 · diag(y cosθ1 − (x + L/2) sinθ1,  y cosθ2 + (L/2 − x) sinθ2)``,
  so ``J_r = B⁻¹ A`` (eq 23). Tested against finite differences and against the branch
  Jacobians (row 1 of J_1⁻¹ and J_2⁻¹ are the rows of J_r⁻¹).
- eq 18: the error is ``e = X_d − X`` (printed ``Ẍ_d − X``); see the CT controller.

What the paper leaves open (defaults *ours*, all configurable): the shoulder position
(0, 0.85) m, the assembly modes (five-bar "elbows-out", the patient's elbow on the +x side).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from rehab_envs.core.components import Plant, PlantKernels, resolve_params
from rehab_envs.core.layout import Entry, Layout
from rehab_envs.core.mj_loop import mj_point_force, mj_site_velocity
from rehab_envs.core.shared_kernels import ideal_measure


@dataclass(frozen=True)
class Link:
    """A rigid link: length, COM distance from the proximal joint, mass, inertia about COM."""

    length_m: float
    com_m: float
    mass_kg: float
    inertia_kgm2: float


# Table I of peng (links 1-4: robot from SolidWorks; 5-6: arm of a 180 cm, 70 kg person).
TABLE_I = (
    Link(0.30, 0.15, 0.629, 0.0047),
    Link(0.30, 0.15, 0.629, 0.0047),
    Link(0.40, 0.20, 0.815, 0.0109),
    Link(0.40, 0.20, 0.815, 0.0109),
    Link(0.35, 0.15, 1.96, 0.025),
    Link(0.37, 0.25, 1.54, 0.046),
)


@dataclass(frozen=True)
class FiveBarParams:
    """Parameters of the five-bar + arm system (SI units).

    ``links`` are Table I's links 1-6. ``elbow_signs`` choose each branch's assembly mode:
    the sign of φ_i (branch 1: −1 puts its elbow outboard, left; branch 2: +1, right;
    arm: −1 puts the patient's elbow on the +x side for a shoulder above the workspace).
    """

    links: tuple[Link, ...] = TABLE_I
    base_distance_m: float = 0.12            # A1A2 (§III-1)
    base_left_x_m: float = -0.06             # A1 at x = -0.06 m
    shoulder_xy_m: tuple[float, float] = (0.0, 0.85)   # *ours*
    elbow_signs: tuple[float, float, float] = (-1.0, 1.0, -1.0)  # *ours*
    motor_torque_limit_nm: float = 5.0       # §III-3, Fig. 7
    min_branch_margin_m: float = 0.01        # *ours*: keep away from stretched/folded branches
    hand_capacity_n: float = 40.0            # *ours*: force scale of tremor/reflexes at the hand
    # *ours*: healthy peak torques of the patient's shoulder (horizontal flexion/extension)
    # and elbow (flexion/extension) in the horizontal plane, N·m — the voluntary limit, mapped
    # to the hand through J_3 (so the hand force the patient can produce depends on posture)
    arm_torque_capacity_nm: tuple[float, float] = (50.0, 40.0)

    def __post_init__(self):
        if len(self.links) != 6:
            raise ValueError(f"FiveBarParams.links needs 6 links (Table I), got {len(self.links)}")
        for i, ln in enumerate(self.links, 1):
            vals = (ln.length_m, ln.com_m, ln.mass_kg, ln.inertia_kgm2)
            if not all(np.isfinite(vals)) or ln.length_m <= 0 or ln.mass_kg < 0 or ln.inertia_kgm2 < 0:
                raise ValueError(f"FiveBarParams.links[{i}] must have length > 0 and mass, "
                                 f"inertia >= 0, got {ln}")
        if any(s not in (-1.0, 1.0) for s in self.elbow_signs):
            raise ValueError(f"FiveBarParams.elbow_signs must be ±1, got {self.elbow_signs}")
        if self.motor_torque_limit_nm <= 0:
            raise ValueError("FiveBarParams.motor_torque_limit_nm must be > 0, "
                             f"got {self.motor_torque_limit_nm}")

    def bases(self) -> np.ndarray:
        """Base points of branches 1-3 (A1, A2, shoulder), shape (3, 2)."""
        a1 = self.base_left_x_m
        return np.array([[a1, 0.0], [a1 + self.base_distance_m, 0.0], list(self.shoulder_xy_m)])


# ---- parameter array layout (declared once, core/layout.py) -----------------------------
FIVE_BAR_PARAMS = Layout((
    Entry("bases", 6, "m", "(x, y) of the bases of branches 1..3 (A1, A2, shoulder)"),
    Entry("elbow_signs", 3, "±1", "assembly mode of each branch"),
    Entry("links", 24, "SI", "links 1..6 × (length m, com m, mass kg, inertia kg·m²)"),
    Entry("motor_torque_limit", 1, "N·m"),
))
_o = FIVE_BAR_PARAMS.offset
# module-level ints: numba freezes them as constants in the kernels
_P_BASE, _P_SIGN, _P_LINK, _P_TLIM = (_o("bases"), _o("elbow_signs"), _o("links"),
                                      _o("motor_torque_limit"))
_P_LEN = FIVE_BAR_PARAMS.size
# links of each branch (proximal, distal), 0-based into Table I
_BRANCH_LINKS = ((0, 2), (1, 3), (4, 5))


def param_array(p: FiveBarParams, exclude_human: bool = False) -> np.ndarray:
    links = []
    for i, ln in enumerate(p.links):
        human = i >= 4
        mass = 0.0 if (exclude_human and human) else ln.mass_kg
        inertia = 0.0 if (exclude_human and human) else ln.inertia_kgm2
        links += [ln.length_m, ln.com_m, mass, inertia]
    return FIVE_BAR_PARAMS.pack(dict(bases=p.bases().ravel(), elbow_signs=p.elbow_signs,
                                     links=links, motor_torque_limit=p.motor_torque_limit_nm))


# ---- pure kinematics / dynamics kernels ---------------------------------------------------

@njit(cache=True)
def _link(p, k):
    o = _P_LINK + 4 * k
    return p[o], p[o + 1], p[o + 2], p[o + 3]


@njit(cache=True)
def branch_ik(X, p, i):
    """Joint angles (θ, φ) of branch i (0, 1, 2) with its end at X (2-link inverse kinematics).

    φ takes the sign ``elbow_signs[i]``. Returns NaN if X is out of the branch's reach.
    """
    ka, kb = _BRANCH_LINKS[i]
    la = _link(p, ka)[0]
    lb = _link(p, kb)[0]
    dx = X[0] - p[_P_BASE + 2 * i]
    dy = X[1] - p[_P_BASE + 2 * i + 1]
    r2 = dx * dx + dy * dy
    c = (r2 - la * la - lb * lb) / (2.0 * la * lb)
    if c > 1.0 or c < -1.0:
        return np.nan, np.nan
    phi = p[_P_SIGN + i] * np.arccos(c)
    theta = np.arctan2(dy, dx) - np.arctan2(lb * np.sin(phi), la + lb * np.cos(phi))
    return theta, phi


@njit(cache=True)
def branch_geometry(x, y, p, i):
    """Unit vectors (u1, u2) of branch i's proximal and distal links with its end at (x, y).

    The same solution as :func:`branch_ik` without trigonometry: the elbow E is the
    intersection of the circles |E − b| = l_a and |X − E| = l_b on the side given by the
    sign of φ; u1 = (cos θ, sin θ) = (E − b)/l_a, u2 = (cos(θ+φ), sin(θ+φ)) = (X − E)/l_b.
    NaN outside the branch's reach.
    """
    ka, kb = _BRANCH_LINKS[i]
    la = p[_P_LINK + 4 * ka]
    lb = p[_P_LINK + 4 * kb]
    dx = x - p[_P_BASE + 2 * i]
    dy = y - p[_P_BASE + 2 * i + 1]
    r2 = dx * dx + dy * dy
    r = np.sqrt(r2)
    a = (la * la - lb * lb + r2) / (2.0 * r)
    h2 = la * la - a * a
    h = np.sqrt(h2) if h2 >= 0.0 else np.nan
    # φ > 0 puts the elbow clockwise of the base→X line, i.e. on the −perp(d) side
    side = -p[_P_SIGN + i]
    ex = (a * dx - side * h * dy) / r
    ey = (a * dy + side * h * dx) / r
    return ex / la, ey / la, (dx - ex) / lb, (dy - ey) / lb


# 2x2 matrices in the hot path are tuples (a00, a01, a10, a11): stack values, no allocation.

@njit(cache=True)
def _mul(A, B):
    return (A[0] * B[0] + A[1] * B[2], A[0] * B[1] + A[1] * B[3],
            A[2] * B[0] + A[3] * B[2], A[2] * B[1] + A[3] * B[3])


@njit(cache=True)
def _tmul(A, B):
    """Aᵀ B."""
    return (A[0] * B[0] + A[2] * B[2], A[0] * B[1] + A[2] * B[3],
            A[1] * B[0] + A[3] * B[2], A[1] * B[1] + A[3] * B[3])


@njit(cache=True)
def _inv(A):
    det = A[0] * A[3] - A[1] * A[2]
    return (A[3] / det, -A[1] / det, -A[2] / det, A[0] / det)


@njit(cache=True)
def _sub(A, B):
    return (A[0] - B[0], A[1] - B[1], A[2] - B[2], A[3] - B[3])


@njit(cache=True)
def _vec(A, x0, x1):
    return A[0] * x0 + A[1] * x1, A[2] * x0 + A[3] * x1


@njit(cache=True)
def _tvec(A, x0, x1):
    """Aᵀ x."""
    return A[0] * x0 + A[2] * x1, A[1] * x0 + A[3] * x1


def as_matrix(A) -> np.ndarray:
    return np.array(A, dtype=float).reshape(2, 2)


@njit(cache=True)
def branch_jacobian(u1x, u1y, u2x, u2y, la, lb):
    """Ẋ = J q̇ for a 2-link branch (§III-1's J_1) from its link directions, as a 2x2 tuple."""
    return (-la * u1y - lb * u2y, -lb * u2y, la * u1x + lb * u2x, lb * u2x)


@njit(cache=True)
def branch_jacobian_dot(u1x, u1y, u2x, u2y, dtheta, dphi, la, lb):
    """dJ/dt of :func:`branch_jacobian` at joint rates (θ̇, φ̇)."""
    w12 = dtheta + dphi
    return (-la * u1x * dtheta - lb * u2x * w12, -lb * u2x * w12,
            -la * u1y * dtheta - lb * u2y * w12, -lb * u2y * w12)


@njit(cache=True)
def branch_dynamics(cphi, sphi, dtheta, dphi, la, lsa, ma, ia, lsb, mb, ib):
    """D_i and C_i of a 2-link branch in (θ, φ) (§III-1, the form printed for branch 1)."""
    d00 = ma * lsa * lsa + mb * (la * la + lsb * lsb + 2.0 * la * lsb * cphi) + ia + ib
    d01 = mb * (lsb * lsb + la * lsb * cphi) + ib
    d11 = mb * lsb * lsb + ib
    h = -mb * la * lsb * sphi
    return (d00, d01, d01, d11), (h * dphi, h * (dphi + dtheta), -h * dtheta, 0.0)


@njit(cache=True)
def _task_dynamics(x, y, vx, vy, p):
    """(D̂, Ĉ) as tuples: Σ_i J_i^{-T} D_i J_i^{-1} and Σ_i J_i^{-T}(C_i − D_i J_i^{-1} J̇_i) J_i^{-1}."""
    D = (0.0, 0.0, 0.0, 0.0)
    C = (0.0, 0.0, 0.0, 0.0)
    for i in range(3):
        ka, kb = _BRANCH_LINKS[i]
        la, lsa, ma, ia = _link(p, ka)
        lb, lsb, mb, ib = _link(p, kb)
        u1x, u1y, u2x, u2y = branch_geometry(x, y, p, i)
        Ji = _inv(branch_jacobian(u1x, u1y, u2x, u2y, la, lb))
        qd0, qd1 = _vec(Ji, vx, vy)
        Jd = branch_jacobian_dot(u1x, u1y, u2x, u2y, qd0, qd1, la, lb)
        Di, Ci = branch_dynamics(u1x * u2x + u1y * u2y, u1x * u2y - u1y * u2x, qd0, qd1,
                                 la, lsa, ma, ia, lsb, mb, ib)
        Dh = _tmul(Ji, _mul(Di, Ji))
        Ch = _tmul(Ji, _mul(_sub(Ci, _mul(Di, _mul(Ji, Jd))), Ji))
        D = (D[0] + Dh[0], D[1] + Dh[1], D[2] + Dh[2], D[3] + Dh[3])
        C = (C[0] + Ch[0], C[1] + Ch[1], C[2] + Ch[2], C[3] + Ch[3])
    return D, C


@njit(cache=True)
def _robot_jacobian(x, y, p):
    """J_r = B⁻¹ A (eqs 23-25 with the corrected diagonal A): Ẋ = J_r [θ̇1, θ̇2].

    Row i of B is ``(x − a_i − l1 cosθ_i, y − l1 sinθ_i)`` and
    ``A_ii = l1 (y cosθ_i − (x − a_i) sinθ_i)`` with A1 = (a_1, 0) = (−L/2, 0),
    A2 = (a_2, 0) = (L/2, 0), i.e. the paper's ``x + L/2`` and ``x − L/2``.
    """
    l1 = _link(p, 0)[0]
    l2 = _link(p, 1)[0]
    c1, s1, _, _ = branch_geometry(x, y, p, 0)
    c2, s2, _, _ = branch_geometry(x, y, p, 1)
    a1x = p[_P_BASE]
    a2x = p[_P_BASE + 2]
    B = (x - a1x - l1 * c1, y - l1 * s1, x - a2x - l2 * c2, y - l2 * s2)
    A = (l1 * (y * c1 - (x - a1x) * s1), 0.0, 0.0, l2 * (y * c2 - (x - a2x) * s2))
    return _mul(_inv(B), A)


@njit(cache=True)
def _to_array(A):
    out = np.empty((2, 2))
    out[0, 0] = A[0]
    out[0, 1] = A[1]
    out[1, 0] = A[2]
    out[1, 1] = A[3]
    return out


@njit(cache=True)
def task_dynamics(X, Xd, p):
    """(D̂, Ĉ) at handle position X and velocity Xd (eqs 11-17); NaN outside the workspace."""
    D, C = _task_dynamics(X[0], X[1], Xd[0], Xd[1], p)
    return _to_array(D), _to_array(C)


@njit(cache=True)
def robot_jacobian(X, p):
    return _to_array(_robot_jacobian(X[0], X[1], p))


@njit(cache=True)
def _put(A, out):
    out[0, 0] = A[0]
    out[0, 1] = A[1]
    out[1, 0] = A[2]
    out[1, 1] = A[3]
    return out


@njit(cache=True)
def observe(s, p, x=None, xd=None):
    if x is None:
        x = np.empty(2)
    if xd is None:
        xd = np.empty(2)
    x[0], x[1], xd[0], xd[1] = s[0], s[1], s[2], s[3]
    return x, xd


@njit(cache=True)
def model(s, p, x=None, xd=None, D=None, C=None, G=None):
    """Task-space model (x, ẋ, D̂, Ĉ, Ĝ = 0: the plane is horizontal)."""
    if D is None:
        D = np.empty((2, 2))
    if C is None:
        C = np.empty((2, 2))
    if G is None:
        G = np.empty(2)
    x, xd = observe(s, p, x, xd)
    Dt, Ct = _task_dynamics(s[0], s[1], s[2], s[3], p)
    _put(Dt, D)
    _put(Ct, C)
    G[0] = 0.0
    G[1] = 0.0
    return x, xd, D, C, G


@njit(cache=True)
def actuate(s, F_cmd, p, tau=None, F_eff=None):
    """Motor torques τ = J_rᵀ F (eq 20) saturated at ±limit, and the force they produce."""
    Jr = _robot_jacobian(s[0], s[1], p)
    t0, t1 = _tvec(Jr, F_cmd[0], F_cmd[1])
    lim = p[_P_TLIM]
    t0 = min(max(t0, -lim), lim)
    t1 = min(max(t1, -lim), lim)
    f0, f1 = _tvec(_inv(Jr), t0, t1)
    if tau is None:
        tau = np.empty(2)
    if F_eff is None:
        F_eff = np.empty(2)
    tau[0] = t0
    tau[1] = t1
    F_eff[0] = f0
    F_eff[1] = f1
    return tau, F_eff


@njit(cache=True)
def deriv(s, u, f_h, p, out=None):
    """ṡ for s = [x, y, ẋ, ẏ]: Ẍ = D̂⁻¹ (J_r^{-T} τ + f_h − Ĉ Ẋ) (eq 15).

    The same equations as :func:`model` and :func:`actuate` with the fewest operations: each
    branch's geometry once (the robot Jacobian reuses branches 1 and 2), Ĉ Ẋ as
    Σ J_i^{-T}(C_i q̇_i − D_i J_i^{-1} J̇_i q̇_i) (vectors, no matrix products),
    J_r^{-T} τ = Bᵀ A⁻¹ τ (A diagonal), 2×2 inverses by one reciprocal of the determinant.
    Only the analytic backend integrates it; :func:`model` (which the controller sees on
    both backends) keeps its operations, so MuJoCo-backend trajectories are unchanged.
    """
    if out is None:
        out = np.empty(4)
    x, y, vx, vy = s[0], s[1], s[2], s[3]
    D00 = D01 = D11 = 0.0
    cv0 = cv1 = 0.0
    B00 = B01 = B10 = B11 = A00 = A11 = 0.0
    for i in range(3):
        ka, kb = _BRANCH_LINKS[i]
        la, lsa, ma, ia = _link(p, ka)
        lb, lsb, mb, ib = _link(p, kb)
        u1x, u1y, u2x, u2y = branch_geometry(x, y, p, i)
        # J_i = [[j00, j01], [j10, j11]] and its inverse [[a, b], [c, d]]
        j00, j01, j10, j11 = branch_jacobian(u1x, u1y, u2x, u2y, la, lb)
        r = 1.0 / (j00 * j11 - j01 * j10)
        ja, jb, jc, jd = j11 * r, -j01 * r, -j10 * r, j00 * r
        qd0 = ja * vx + jb * vy
        qd1 = jc * vx + jd * vy
        Di, Ci = branch_dynamics(u1x * u2x + u1y * u2y, u1x * u2y - u1y * u2x, qd0, qd1,
                                 la, lsa, ma, ia, lsb, mb, ib)
        d00, d01, d11 = Di[0], Di[1], Di[3]
        # D̂ += J⁻ᵀ D_i J⁻¹ (symmetric)
        p00, p01 = d00 * ja + d01 * jc, d00 * jb + d01 * jd
        p10, p11 = d01 * ja + d11 * jc, d01 * jb + d11 * jd
        D00 += ja * p00 + jc * p10
        D01 += ja * p01 + jc * p11
        D11 += jb * p01 + jd * p11
        # J̇_i q̇_i: the end's centripetal acceleration; z = J_i⁻¹ J̇_i q̇_i
        w12 = qd0 + qd1
        e0 = -la * u1x * qd0 * qd0 - lb * u2x * w12 * w12
        e1 = -la * u1y * qd0 * qd0 - lb * u2y * w12 * w12
        z0 = ja * e0 + jb * e1
        z1 = jc * e0 + jd * e1
        # w = C_i q̇_i − D_i z
        w0 = Ci[0] * qd0 + Ci[1] * qd1 - (d00 * z0 + d01 * z1)
        w1 = Ci[2] * qd0 + Ci[3] * qd1 - (d01 * z0 + d11 * z1)
        cv0 += ja * w0 + jc * w1
        cv1 += jb * w0 + jd * w1
        if i < 2:      # row i of B and A_ii of J_r = B⁻¹A (see _robot_jacobian)
            dx = x - p[_P_BASE + 2 * i]
            if i == 0:
                B00, B01 = dx - la * u1x, y - la * u1y
                A00 = la * (y * u1x - dx * u1y)
            else:
                B10, B11 = dx - la * u1x, y - la * u1y
                A11 = la * (y * u1x - dx * u1y)
    # J_r^{-T} τ = Bᵀ A⁻¹ τ
    t0, t1 = u[0] / A00, u[1] / A11
    r0 = B00 * t0 + B10 * t1 + f_h[0] - cv0
    r1 = B01 * t0 + B11 * t1 + f_h[1] - cv1
    rd = 1.0 / (D00 * D11 - D01 * D01)
    out[0] = vx
    out[1] = vy
    out[2] = (D11 * r0 - D01 * r1) * rd
    out[3] = (D00 * r1 - D01 * r0) * rd
    return out


@njit(cache=True)
def deriv_reference(s, u, f_h, p):
    """:func:`deriv` from the model's matrices (D̂, Ĉ of :func:`_task_dynamics`, J_r of
    :func:`_robot_jacobian`), term by term as printed: the test oracle of the fast form."""
    D, C = _task_dynamics(s[0], s[1], s[2], s[3], p)
    Jr = _robot_jacobian(s[0], s[1], p)
    fa0, fa1 = _tvec(_inv(Jr), u[0], u[1])
    c0, c1 = _vec(C, s[2], s[3])
    a0, a1 = _vec(_inv(D), fa0 + f_h[0] - c0, fa1 + f_h[1] - c1)
    out = np.empty(4)
    out[0] = s[2]
    out[1] = s[3]
    out[2] = a0
    out[3] = a1
    return out


@njit(cache=True)
def human_jacobian(s, p, J=None):
    """J_3 of the patient's arm (branch 3) at the handle: Ẋ = J_3 [θ̇_shoulder, θ̇_elbow];
    the patient's joint torques τ_3 act at the hand as f_h = J_3^{-T} τ_3 (eq 14)."""
    ka, kb = _BRANCH_LINKS[2]
    if J is None:
        J = np.empty((2, 2))
    return _put(branch_jacobian(*branch_geometry(s[0], s[1], p, 2),
                                p[_P_LINK + 4 * ka], p[_P_LINK + 4 * kb]), J)


measure = ideal_measure   # an ideal handle force sensor (Peng's controller does not use f_h)


@njit(cache=True)
def regressor(s, v, a, p, Y=None):
    """Y(s, v, a) with ``Y @ theta = D̂ a + Ĉ(s, ẋ) v``, linear in the inertial parameters.

    Each branch's D_i, C_i are linear in ``π_i = [m_a ls_a² + I_a + m_b l_a², m_b ls_b² + I_b,
    m_b l_a ls_b]`` (the standard base parameters of a planar 2-link arm), so θ stacks the
    three branches' π_i (9 parameters, see :func:`theta`). With the joint-space reference
    q̇_r = J⁻¹v, q̈_r = J⁻¹(a − J̇ q̇_r): J^{-T}(D q̈_r + C q̇_r) = D̂ a + Ĉ v.
    """
    if Y is None:
        Y = np.empty((2, 9))
    for i in range(3):
        ka, kb = _BRANCH_LINKS[i]
        la = _link(p, ka)[0]
        lb = _link(p, kb)[0]
        u1x, u1y, u2x, u2y = branch_geometry(s[0], s[1], p, i)
        Ji = _inv(branch_jacobian(u1x, u1y, u2x, u2y, la, lb))
        qd0, qd1 = _vec(Ji, s[2], s[3])
        Jd = branch_jacobian_dot(u1x, u1y, u2x, u2y, qd0, qd1, la, lb)
        qv0, qv1 = _vec(Ji, v[0], v[1])
        j0, j1 = _vec(Jd, qv0, qv1)
        qa0, qa1 = _vec(Ji, a[0] - j0, a[1] - j1)
        c, sn = u1x * u2x + u1y * u2y, u1x * u2y - u1y * u2x
        # D = [[π1+π2+2π3 c, π2+π3 c], [π2+π3 c, π2]],  C = -π3 sin φ [[φ̇, θ̇+φ̇], [-θ̇, 0]]
        rows = ((qa0, qa0 + qa1, 2.0 * c * qa0 + c * qa1 - sn * (qd1 * qv0 + (qd0 + qd1) * qv1)),
                (0.0, qa0 + qa1, c * qa0 + sn * qd0 * qv0))
        for k in range(3):
            y0, y1 = _tvec(Ji, rows[0][k], rows[1][k])
            Y[0, 3 * i + k] = y0
            Y[1, 3 * i + k] = y1
    return Y


def theta(params: FiveBarParams, exclude_human: bool = False) -> np.ndarray:
    """The 9 base inertial parameters matching :func:`regressor` (3 per branch)."""
    out = []
    for i, (ka, kb) in enumerate(_BRANCH_LINKS):
        a, b = params.links[ka], params.links[kb]
        zero = exclude_human and i == 2
        ma, ia = (0.0, 0.0) if zero else (a.mass_kg, a.inertia_kgm2)
        mb, ib = (0.0, 0.0) if zero else (b.mass_kg, b.inertia_kgm2)
        out += [ma * a.com_m ** 2 + ia + mb * a.length_m ** 2, mb * b.com_m ** 2 + ib,
                mb * a.length_m * b.com_m]
    return np.array(out)


@njit(cache=True)
def workspace_contains(x, y, p, margin):
    """Each branch's reach ``|l_a − l_b| + margin < r < l_a + l_b − margin`` and J_r regular."""
    for i in range(3):
        ka, kb = _BRANCH_LINKS[i]
        la = p[_P_LINK + 4 * ka]
        lb = p[_P_LINK + 4 * kb]
        r = np.hypot(x - p[_P_BASE + 2 * i], y - p[_P_BASE + 2 * i + 1])
        if not (abs(la - lb) + margin < r < la + lb - margin):
            return False
    J = _robot_jacobian(x, y, p)
    det = J[0] * J[3] - J[1] * J[2]
    return np.isfinite(det) and abs(det) > 1e-4


# ---- reference (slow, plain numpy) quantities used by tests and rendering ---------------

def joint_angles(X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(θ, φ) of the three branches at X, shape (3, 2)."""
    return np.array([branch_ik(np.asarray(X, float), p, i) for i in range(3)])


def link_kinetic_energy(X, Xd, p) -> float:
    """Σ ½ m v_COM² + ½ I ω² over the six links, from each branch's joint rates."""
    X = np.asarray(X, float)
    Xd = np.asarray(Xd, float)
    ke = 0.0
    for i, (ka, kb) in enumerate(_BRANCH_LINKS):
        la, lsa, ma, ia = _link(p, ka)
        lb, lsb, mb, ib = _link(p, kb)
        th, ph = branch_ik(X, p, i)
        J = branch_jacobian(np.cos(th), np.sin(th), np.cos(th + ph), np.sin(th + ph), la, lb)
        qd = np.linalg.solve(as_matrix(J), Xd)
        w1, w2 = qd[0], qd[0] + qd[1]
        v_a = lsa * w1 * np.array([-np.sin(th), np.cos(th)])
        v_b = (la * w1 * np.array([-np.sin(th), np.cos(th)])
               + lsb * w2 * np.array([-np.sin(th + ph), np.cos(th + ph)]))
        ke += 0.5 * ma * v_a @ v_a + 0.5 * ia * w1 ** 2 + 0.5 * mb * v_b @ v_b + 0.5 * ib * w2 ** 2
    return float(ke)


class FiveBar(Plant):
    """The five-bar + human-arm plant behind the :class:`~rehab_envs.core.components.Plant` API."""

    name = "five_bar"
    dim = 2
    n_state = 4
    n_u = 2
    n_sensor_noise = 0
    coord_names = ("x", "y")
    coord_unit = "m"
    force_unit = "N"
    kernels = PlantKernels(observe=observe, model=model, regressor=regressor, actuate=actuate,
                           deriv=deriv, measure=measure, human_jacobian=human_jacobian)

    def __init__(self, params: FiveBarParams | None = None, **overrides):
        self.params = resolve_params("FiveBar", FiveBarParams, params, overrides)
        self.human_capacity = np.full(2, self.params.hand_capacity_n)
        self.human_joint_capacity = np.asarray(self.params.arm_torque_capacity_nm, float)
        self._p = param_array(self.params)

    # -- Plant API --
    def param_array(self) -> np.ndarray:
        return self._p.copy()

    def model_param_array(self, exclude_human: bool = False, **variant) -> np.ndarray:
        self._check_variant(variant, "exclude_human")
        return param_array(self.params, exclude_human=exclude_human)

    def theta(self, exclude_human: bool = False) -> np.ndarray:
        return theta(self.params, exclude_human)

    def initial_state(self, x0, xdot0) -> np.ndarray:
        x0 = np.asarray(x0, float)
        if not self.contains(x0):
            raise ValueError(f"FiveBar: start {x0.tolist()} m is outside the workspace")
        return np.concatenate([x0, np.asarray(xdot0, float)])

    def contains(self, x) -> bool:
        """Every branch reaches X with a margin from stretched/folded, and J_r is regular."""
        x = np.asarray(x, float)
        return bool(workspace_contains(x[0], x[1], self._p, self.params.min_branch_margin_m))

    # -- MuJoCo backend --
    def mjcf(self) -> str:
        return five_bar_mjcf(self.params)

    def mujoco_reset(self, model, data, s) -> None:
        import mujoco
        q = joint_angles(s[:2], self._p)
        data.qpos[:] = q.ravel()
        qd = []
        for i, (ka, kb) in enumerate(_BRANCH_LINKS):
            J = branch_jacobian(*branch_geometry(s[0], s[1], self._p, i),
                                self._p[_P_LINK + 4 * ka], self._p[_P_LINK + 4 * kb])
            qd.append(np.linalg.solve(as_matrix(J), s[2:4]))
        data.qvel[:] = np.ravel(qd)
        data.qfrc_applied[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)

    def mujoco_state(self, model, data) -> np.ndarray:
        import mujoco
        sid = model.site("handle").id
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jac, None, sid)
        return np.concatenate([data.site_xpos[sid, :2], (jac @ data.qvel)[:2]])

    def mujoco_apply(self, model, data, u, f_h) -> None:
        import mujoco
        data.ctrl[:2] = u
        data.qfrc_applied[:] = 0.0
        sid = model.site("handle").id
        f3 = np.array([f_h[0], f_h[1], 0.0])
        mujoco.mj_applyFT(model, data, f3, np.zeros(3), data.site_xpos[sid].copy(),
                          model.site_bodyid[sid], data.qfrc_applied)

    def mujoco_kernels(self):
        return mj_apply, mj_state

    def mujoco_ids(self, model) -> np.ndarray:
        sid = model.site("handle").id
        return np.array([sid, model.site_bodyid[sid]], dtype=np.int64)


# ---- the same two methods as kernels of the compiled MuJoCo loop (core/mj_loop.py) --------

@njit(cache=True)
def mj_apply(fns, mp, dp, mj, u, f_h, p):
    """:meth:`FiveBar.mujoco_apply`: motor torques u, the patient's force at the handle."""
    ctrl, qfrc, ids = mj[2], mj[3], mj[5]
    ctrl[0] = u[0]
    ctrl[1] = u[1]
    qfrc[:] = 0.0
    mj_point_force(fns, mp, dp, mj, f_h, ids[0], ids[1])


@njit(cache=True)
def mj_state(fns, mp, dp, mj, p):
    """:meth:`FiveBar.mujoco_state`: the handle's position and velocity in the plane."""
    sid = mj[5][0]
    v = mj_site_velocity(fns, mp, dp, mj, sid)
    xpos = mj[4]
    return np.array([xpos[sid, 0], xpos[sid, 1], v[0], v[1]])


def five_bar_mjcf(params: FiveBarParams, timestep_s: float = 0.001) -> str:
    """MJCF of the same system: 3 serial branches of hinges closed by ``equality/connect``.

    Every number comes from ``params``. Links lie along each body's +x axis, so the hinge
    angles equal (θ_i, φ_i) of the analytic model. Each distal link has a site at its tip;
    the tips of links 4 and 6 are connected to link 3's tip (the handle) with the site form
    of ``connect`` (the body form would infer the second anchor from qpos0, where the chain
    is open). The model lies in the horizontal plane, so gravity (along −z) does no work on
    the hinges and is switched off.
    """
    b = params.bases()
    L = params.links
    lim = params.motor_torque_limit_nm
    robot, human = "0.2 0.4 0.8 1", "0.9 0.6 0.4 1"

    def body(name, link, pos, joint, rgba, inner=""):
        tiny = 1e-6
        izz = max(link.inertia_kgm2, tiny)  # only I_zz acts on z-hinges; x, y copies keep it valid
        return (f'<body name="{name}" pos="{pos[0]:.9g} {pos[1]:.9g} 0">'
                f'<joint name="{joint}" type="hinge" axis="0 0 1"/>'
                f'<inertial pos="{link.com_m:.9g} 0 0" mass="{max(link.mass_kg, tiny):.9g}" '
                f'diaginertia="{izz:.9g} {izz:.9g} {izz:.9g}"/>'
                f'<geom type="capsule" fromto="0 0 0 {link.length_m:.9g} 0 0" size="0.012" '
                f'contype="0" conaffinity="0" rgba="{rgba}"/>{inner}</body>')

    def tip(name, link):
        return f'<site name="{name}" pos="{link.length_m:.9g} 0 0" size="0.02" rgba="1 0 0 1"/>'

    br1 = body("link1", L[0], b[0], "theta1", robot,
               body("link3", L[2], (L[0].length_m, 0), "phi1", robot, tip("handle", L[2])))
    br2 = body("link2", L[1], b[1], "theta2", robot,
               body("link4", L[3], (L[1].length_m, 0), "phi2", robot, tip("tip4", L[3])))
    br3 = body("link5", L[4], b[2], "shoulder", human,
               body("link6", L[5], (L[4].length_m, 0), "elbow", human, tip("hand", L[5])))
    eq = 'solref="0.002 1" solimp="0.99 0.999 0.0001"'
    return f"""<mujoco model="five_bar_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep_s}" gravity="0 0 0" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0.4 2" dir="0 0 -1"/>
    <camera name="top" pos="0 0.42 1.6" xyaxes="1 0 0 0 1 0"/>
    <geom type="plane" size="1 1 0.01" pos="0 0.4 -0.03" rgba="0.95 0.95 0.95 1" contype="0" conaffinity="0"/>
    {br1}
    {br2}
    {br3}
  </worldbody>
  <equality>
    <connect site1="handle" site2="tip4" {eq}/>
    <connect site1="handle" site2="hand" {eq}/>
  </equality>
  <actuator>
    <motor name="motor1" joint="theta1" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
    <motor name="motor2" joint="theta2" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
  </actuator>
</mujoco>
"""
