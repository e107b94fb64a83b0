"""NTUH-ARM exoskeleton on a 4-DOF human arm (Chen et al., chen §II–III).

Interaction coordinates are the four human joint angles of Table II,
``θ_h = [θ_sh, θ_sv, θ_sr, θ_e]`` (shoulder horizontal ab/adduction, flexion/extension,
internal/external rotation; elbow flexion/extension), in rad. State ``s = [θ_h, θ̇_h]``.

Kinematics (Table II, human arm): DH rows ``(θ_i + home_i, d_i, a_i, α_i)``
``(θ_sh + π/2, 0, 0, π/2), (θ_sv + π/2, 0, 0, π/2), (θ_sr, L_u, 0, −π/2),
(θ_e − π/2, 0, L_f, −π/2)``; the "Home" column is a constant offset added to the joint
variable. Base frame {0} sits at the gleno-humeral (GH) joint with z₀ vertical (up): axis 1
is vertical because the robot's joints 2–4 (Table I, α = 0) rotate about the same vertical
axis as its prismatic joint 1 (elevation). With this reading θ_h = 0 is the arm straight
and horizontal along +y₀ (taken as forward, *ours*), θ_sv < 0 lowers the arm (the paper's
exercises run θ_sv from 0° to −45°), θ_e > 0 flexes the elbow (90° → 10° exercise) and
θ_sh < 0 moves the hand to +x₀, the right of a patient facing +y₀ (right arm, *ours*).

Robot (Table I) and the joint mapping (eq 1): DH rows ``(π/2, d₁, 0, 0)`` (prismatic),
``(θ₂, 0, a₂, 0), (θ₃, 0, a₃, 0), (θ₄, 0, a₄, −π/2), (θ₅ − π/2, 0, 0, −π/2),
(θ₆, d₆, 0, π/2), (θ₇ + π/2, 0, a₇, 0)``. Origin 4 (= 5) is the GH centre, z₅ the humerus
(d₆ = L_u), a₇ = L_f. With eq 1, ``θ_e = −θ₇, θ_sv = −θ₅, θ_sh = θ₂+θ₃+θ₄ − π/2,
θ_sr = θ₆``, the robot's elbow and wrist coincide with the human's (human base = robot
base yawed by +90° and moved to the GH centre): this verifies eq 1 against both tables
(tested). The inverse mapping needs the GH position the robot holds (the paper
pre-programs it): ``a₂, a₃`` place frame 3 at ``p_GH − a₄(cos φ, sin φ)`` with
``φ = θ_sh + π/2`` (2-link inverse kinematics), ``θ₄ = φ − θ₂ − θ₃``. Table I gives no
lengths; a₂, a₃, a₄ and the GH position (in frame {1}, i.e. after the constant θ₁ = π/2
yaw of the prismatic joint) are *ours* (configurable).

Actuation. ``θ̇_h = A θ̇_r`` with the constant 4×7 matrix A of eq 1. With the GH held, a
robot command ``τ_r = Aᵀ τ_h`` (joints 2–4 each carry the full horizontal moment — the
static distribution of a pure moment through a planar chain) produces exactly ``τ_h`` at
the human joints whatever the redundant split (virtual work: ``Gᵀ Aᵀ = (A G)ᵀ = I`` for the
Jacobian G of any inverse mapping). ``actuate`` saturates τ_h per human joint (so every
robot joint stays inside its limit) and returns ``u = τ_r`` (7 efforts; u₁ = 0: the
elevation joint holds the GH height). The robot's own gravity is compensated by its
controller [21]; its inertia and friction enter as reflected, configurable diagonal terms
(``robot_inertia_kgm2``, ``robot_viscous…``, ``robot_coulomb…``; defaults *ours*).

Dynamics (eq 6): ``(M_h + J_r) θ̈ + C θ̇ + G_h + F_h + F_r + τ_lim = τ_robot + τ_m`` with
τ_m the patient's voluntary torque (``f_h``). M_h from the COM Jacobians, C from the
Christoffel symbols of analytic ∂M/∂q (so ``Ṁ − 2C`` is skew), G_h from the COM heights.
``F = b θ̇ + F_c tanh(θ̇/v_c)`` (smooth Coulomb). τ_lim: a one-sided spring–damper beyond
the range of motion (not part of ``model``).

Anthropometry (segments as uniform cylinders [19], COM from Dempster [20]) — Winter,
*Biomechanics and Motor Control of Human Movement*, 4th ed., Table 4.1 (Dempster's data):
upper arm mass 0.028·M, COM 0.436 of its length from the shoulder, density 1.07 kg/l;
forearm + hand 0.022·M, COM 0.682 of the forearm length (elbow–ulnar styloid) from the
elbow, density 1.13 kg/l (forearm); lengths 0.186·H and 0.146·H. The cylinder radius
follows from mass, length and density; the cylinder's inertia about its own centre is
used about the Dempster COM (the paper's mix of [19] and [20]). The robot adjusts the
upper arm to 26–34 cm and the forearm to 24–30 cm (§II-A): lengths outside raise.

Range of motion (AAOS normal values, e.g. Norkin & White, *Measurement of Joint Motion*):
horizontal adduction 45° / abduction 135° from the forward position, flexion 180° /
extension 60° (θ_sv ∈ [−150°, 90°] since θ_sv = −90° is the arm hanging), internal /
external rotation 70° / 90° (sign *ours*), elbow 0–150°.

Human torque measurement (eqs 2–5), simulated in :func:`measure`: the interaction torque
the patient exerts on the robot is, with the arm moving with the robot (eq 7's
assumption), ``τ_int = τ_m − G_h(θ)`` (the robot carries the arm's weight; inertial and
friction loads are part of the plant and appear to the robot controller as the
disturbance τ_dis of eq 31). It is split into a wrench at the upper-arm cuff sensor {su}
and one at the wrist gripper sensor {sg} (the gripper takes the elbow torque and a
fraction ``gripper_shoulder_share`` of the shoulder torques, each the minimum-norm wrench),
expressed in each sensor's frame, corrupted by optional bias and noise, then processed
exactly as eqs 2–5: transform {su} → {2} → {4} (eqs 2–3), add the gripper wrench (eq 4),
``τ = ⁴J₄ᵀ w`` (eq 5). Notes: (i) eq 2's ``²P_su,org`` is printed "from {su} to {2}"; the
force–moment transformation needs the position of {su} in {2} (as eq 3 states for
``⁴P_2,org``) — used here. (ii) Moving the upper-arm wrench to the wrist and applying the
full 4-joint Jacobian (eqs 3–5) assigns it an elbow torque equal to its moment about the
elbow axis, which a cuff on the upper arm cannot produce; the synthesised cuff wrench is
chosen with zero moment about the elbow axis so that the paper's path is exact (tested),
and :func:`cuff_elbow_error` shows the error for a general cuff wrench.

``model()`` returns ``D = M_h + J_r``, ``C`` and ``G = G_h`` (variants: leave out the robot's
reflected inertia, add friction into G, scale the arm's masses). The plant provides no
regressor (``regressor`` returns shape (4, 0)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rehab_envs.core.components import Plant, PlantKernels, resolve_params
from rehab_envs.core.layout import Entry, Layout
from rehab_envs.core.shared_kernels import cross3 as _cross
from rehab_envs.core.linalg import solve

DEG = np.pi / 180.0
G0 = 9.81

# Winter (2009) Table 4.1 (Dempster): mass fraction, COM ratio from proximal, density kg/m³
WINTER_UPPER_ARM = (0.028, 0.436, 1070.0)
WINTER_FOREARM_HAND = (0.022, 0.682, 1130.0)
WINTER_LENGTH_FRACTION = (0.186, 0.146)   # upper arm, forearm (× body height)
UPPER_ARM_RANGE_M = (0.26, 0.34)          # §II-A: NTUH-ARM adjustment range
FOREARM_RANGE_M = (0.24, 0.30)

HUMAN_HOME = (np.pi / 2, np.pi / 2, 0.0, -np.pi / 2)   # Table II "Home"
HUMAN_ALPHA = (np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2)
COORD_NAMES = ("shoulder_horizontal", "shoulder_flexion", "shoulder_rotation", "elbow_flexion")


@dataclass(frozen=True)
class NTUHArmParams:
    """Parameters of the NTUH-ARM + human-arm system (SI units; *ours* unless cited).

    ``upper_arm_m`` / ``forearm_m`` default (None) to Winter's fractions of the height; both
    must lie in the robot's adjustment range (§II-A). Friction, ROM and torque numbers are
    per joint in the order of :data:`COORD_NAMES`.
    """

    body_height_m: float = 1.70
    body_mass_kg: float = 70.0
    upper_arm_m: float | None = None
    forearm_m: float | None = None
    gravity_m_s2: float = G0
    # human joint friction (*ours*: passive joint viscosity of order 0.1-0.5 N·m·s/rad)
    human_viscous_nms_per_rad: tuple = (0.3, 0.3, 0.1, 0.2)
    human_coulomb_nm: tuple = (0.1, 0.1, 0.05, 0.1)
    coulomb_velocity_rad_s: float = 0.05          # tanh smoothing scale
    # reflected robot terms (harmonic drives, *ours*)
    robot_inertia_kgm2: tuple = (0.02, 0.02, 0.02, 0.02)
    robot_viscous_nms_per_rad: tuple = (0.2, 0.2, 0.2, 0.2)
    robot_coulomb_nm: tuple = (0.2, 0.2, 0.2, 0.2)
    # range of motion (AAOS) in the paper's angle conventions, rad
    rom_low_rad: tuple = (-135 * DEG, -150 * DEG, -90 * DEG, 0.0)
    rom_high_rad: tuple = (45 * DEG, 90 * DEG, 70 * DEG, 150 * DEG)
    limit_stiffness_nm_per_rad: float = 30.0
    limit_damping_nms_per_rad: float = 1.0
    # robot torque limits per human joint (*ours*; the paper gives no motor data)
    torque_limit_nm: tuple = (30.0, 40.0, 20.0, 25.0)
    # healthy peak isometric joint torques (*ours*, rounded adult values, see human_capacity)
    healthy_capacity_nm: tuple = (50.0, 60.0, 35.0, 60.0)
    # sensors (eqs 2-5)
    cuff_position_fraction: float = 0.5           # {su} along the humerus, × L_u
    gripper_shoulder_share: float = 0.5           # share of shoulder torque through {sg}
    sensor_force_noise_n: float = 0.0
    sensor_torque_noise_nm: float = 0.0
    sensor_bias: tuple = (0.0,) * 12              # [f_su, n_su, f_sg, n_sg] in sensor frames
    # robot geometry (Table I lengths not printed; *ours*)
    robot_a2_m: float = 0.20
    robot_a3_m: float = 0.20
    robot_a4_m: float = 0.10
    robot_gh_xy_m: tuple = (0.25, 0.15)           # GH centre in robot frame {1} (after θ₁ = π/2)
    robot_gh_height_m: float = 0.0                # d₁

    def __post_init__(self):
        def fin(name, v, n=None, pos=False, nonneg=False):
            a = np.asarray(v, float)
            if n is not None and a.shape != (n,):
                raise ValueError(f"NTUHArmParams.{name} needs {n} values, got {v!r}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"NTUHArmParams.{name} must be finite, got {v!r}")
            if pos and np.any(a <= 0):
                raise ValueError(f"NTUHArmParams.{name} must be > 0, got {v!r}")
            if nonneg and np.any(a < 0):
                raise ValueError(f"NTUHArmParams.{name} must be >= 0, got {v!r}")
        fin("body_height_m", self.body_height_m, pos=True)
        fin("body_mass_kg", self.body_mass_kg, pos=True)
        fin("gravity_m_s2", self.gravity_m_s2, nonneg=True)
        for name in ("human_viscous_nms_per_rad", "human_coulomb_nm", "robot_inertia_kgm2",
                     "robot_viscous_nms_per_rad", "robot_coulomb_nm"):
            fin(name, getattr(self, name), 4, nonneg=True)
        for name in ("torque_limit_nm", "healthy_capacity_nm"):
            fin(name, getattr(self, name), 4, pos=True)
        fin("rom_low_rad", self.rom_low_rad, 4)
        fin("rom_high_rad", self.rom_high_rad, 4)
        if np.any(np.asarray(self.rom_low_rad) >= np.asarray(self.rom_high_rad)):
            raise ValueError("NTUHArmParams: rom_low_rad must be < rom_high_rad per joint")
        fin("coulomb_velocity_rad_s", self.coulomb_velocity_rad_s, pos=True)
        fin("sensor_bias", self.sensor_bias, 12)
        fin("sensor noise", (self.sensor_force_noise_n, self.sensor_torque_noise_nm), nonneg=True)
        for name in ("limit_stiffness_nm_per_rad", "limit_damping_nms_per_rad"):
            fin(name, getattr(self, name), nonneg=True)
        if not 0.0 < self.cuff_position_fraction < 1.0:
            raise ValueError("NTUHArmParams.cuff_position_fraction must be in (0, 1), got "
                             f"{self.cuff_position_fraction}")
        if not 0.0 <= self.gripper_shoulder_share <= 1.0:
            raise ValueError("NTUHArmParams.gripper_shoulder_share must be in [0, 1], got "
                             f"{self.gripper_shoulder_share}")
        lu, lf = self.lengths()
        if not UPPER_ARM_RANGE_M[0] <= lu <= UPPER_ARM_RANGE_M[1]:
            raise ValueError(f"NTUHArmParams: upper arm {lu:.3f} m outside the robot's "
                             f"adjustment range {UPPER_ARM_RANGE_M} m (§II-A)")
        if not FOREARM_RANGE_M[0] <= lf <= FOREARM_RANGE_M[1]:
            raise ValueError(f"NTUHArmParams: forearm {lf:.3f} m outside the robot's "
                             f"adjustment range {FOREARM_RANGE_M} m (§II-A)")
        fin("robot lengths", (self.robot_a2_m, self.robot_a3_m, self.robot_a4_m), 3, pos=True)

    def lengths(self) -> tuple[float, float]:
        lu = self.upper_arm_m if self.upper_arm_m is not None else \
            WINTER_LENGTH_FRACTION[0] * self.body_height_m
        lf = self.forearm_m if self.forearm_m is not None else \
            WINTER_LENGTH_FRACTION[1] * self.body_height_m
        return float(lu), float(lf)

    def segments(self) -> dict:
        """Mass, COM distance, cylinder radius and inertias (transverse, axial) per segment."""
        out = {}
        for name, (frac, com, rho), L in (("upper_arm", WINTER_UPPER_ARM, self.lengths()[0]),
                                          ("forearm_hand", WINTER_FOREARM_HAND,
                                           self.lengths()[1])):
            m = frac * self.body_mass_kg
            r = np.sqrt(m / (rho * np.pi * L))
            out[name] = dict(length_m=L, mass_kg=m, com_m=com * L, radius_m=float(r),
                             inertia_transverse_kgm2=m * (3 * r * r + L * L) / 12.0,
                             inertia_axial_kgm2=m * r * r / 2.0)
        return out


# ---- parameter array layout (declared once, core/layout.py) -----------------------------
NTUH_PARAMS = Layout((
    Entry("upper_arm_length", 1, "m"),
    Entry("forearm_length", 1, "m", "elbow to hand"),
    Entry("upper_arm", 4, "SI", "mass kg, com m, I_transverse, I_axial kg·m²"),
    Entry("forearm_hand", 4, "SI", "mass kg, com m, I_transverse, I_axial kg·m²"),
    Entry("gravity", 1, "m/s²"),
    Entry("human_viscous", 4, "N·m·s/rad"),
    Entry("human_coulomb", 4, "N·m"),
    Entry("coulomb_velocity", 1, "rad/s", "tanh smoothing velocity of Coulomb friction"),
    Entry("robot_inertia", 4, "kg·m²", "reflected to the joints (0: not reflected)"),
    Entry("robot_viscous", 4, "N·m·s/rad"),
    Entry("robot_coulomb", 4, "N·m"),
    Entry("rom_low", 4, "rad", "range of motion"),
    Entry("rom_high", 4, "rad"),
    Entry("limit_stiffness", 1, "N·m/rad", "joint-limit spring"),
    Entry("limit_damping", 1, "N·m·s/rad"),
    Entry("torque_limit", 4, "N·m"),
    Entry("cuff_position", 1, "m", "along the upper arm"),
    Entry("gripper_shoulder_share", 1, "1"),
    Entry("sensor_force_noise", 1, "N"),
    Entry("sensor_torque_noise", 1, "N·m"),
    Entry("sensor_bias", 12, "N, N·m", "the two F/T sensors"),
    Entry("friction_in_model", 1, "0/1", "the controller model includes friction"),
))
_o = NTUH_PARAMS.offset
# module-level ints: numba freezes them as constants in the kernels
P_LU, P_LF, P_UA, P_FA, P_G = (_o("upper_arm_length"), _o("forearm_length"), _o("upper_arm"),
                               _o("forearm_hand"), _o("gravity"))
P_HV, P_HC, P_VC = _o("human_viscous"), _o("human_coulomb"), _o("coulomb_velocity")
P_RJ, P_RV, P_RC = _o("robot_inertia"), _o("robot_viscous"), _o("robot_coulomb")
P_LO, P_HI, P_KL, P_BL = (_o("rom_low"), _o("rom_high"), _o("limit_stiffness"),
                          _o("limit_damping"))
P_TL = _o("torque_limit")
P_CUFF, P_SHARE, P_NF, P_NT, P_BIAS = (_o("cuff_position"), _o("gripper_shoulder_share"),
                                       _o("sensor_force_noise"), _o("sensor_torque_noise"),
                                       _o("sensor_bias"))
P_FRIC_IN_G = _o("friction_in_model")
P_LEN = NTUH_PARAMS.size


def param_array(par: NTUHArmParams, robot_reflected: bool = True, friction: bool = False,
                mass_scale: float = 1.0, exclude_human: bool = False) -> np.ndarray:
    lu, lf = par.lengths()
    seg = par.segments()
    ms = 0.0 if exclude_human else mass_scale
    body = {k: (ms * seg[k]["mass_kg"], seg[k]["com_m"], ms * seg[k]["inertia_transverse_kgm2"],
                ms * seg[k]["inertia_axial_kgm2"]) for k in ("upper_arm", "forearm_hand")}
    zero4 = np.zeros(4)
    return NTUH_PARAMS.pack(dict(
        upper_arm_length=lu, forearm_length=lf, **body, gravity=par.gravity_m_s2,
        human_viscous=zero4 if exclude_human else par.human_viscous_nms_per_rad,
        human_coulomb=zero4 if exclude_human else par.human_coulomb_nm,
        coulomb_velocity=par.coulomb_velocity_rad_s,
        robot_inertia=par.robot_inertia_kgm2 if robot_reflected else zero4,
        robot_viscous=par.robot_viscous_nms_per_rad if robot_reflected else zero4,
        robot_coulomb=par.robot_coulomb_nm if robot_reflected else zero4,
        rom_low=par.rom_low_rad, rom_high=par.rom_high_rad,
        limit_stiffness=par.limit_stiffness_nm_per_rad,
        limit_damping=par.limit_damping_nms_per_rad, torque_limit=par.torque_limit_nm,
        cuff_position=par.cuff_position_fraction * lu,
        gripper_shoulder_share=par.gripper_shoulder_share,
        sensor_force_noise=par.sensor_force_noise_n,
        sensor_torque_noise=par.sensor_torque_noise_nm, sensor_bias=par.sensor_bias,
        friction_in_model=1.0 if friction else 0.0))


# ---- kinematics ------------------------------------------------------------------------

@njit(cache=True)
def frames(q, p):
    """DH frames of Table II at joint angles q.

    Returns ``(O, R, RB)``: origins O (5×3) and rotations R (5×3×3) of frames {0}..{4}, and
    the link-body rotations RB (4×3×3), ``RB_i = R_{i−1} Rz(q_i + home_i)`` (link i moves
    with joint i; the upper arm is link 3, the forearm + hand link 4).
    """
    O = np.zeros((5, 3))
    R = np.zeros((5, 3, 3))
    RB = np.zeros((4, 3, 3))
    R[0, 0, 0] = 1.0
    R[0, 1, 1] = 1.0
    R[0, 2, 2] = 1.0
    for i in range(4):
        if i == 0:
            th, d, a, al = q[0] + 0.5 * np.pi, 0.0, 0.0, 0.5 * np.pi
        elif i == 1:
            th, d, a, al = q[1] + 0.5 * np.pi, 0.0, 0.0, 0.5 * np.pi
        elif i == 2:
            th, d, a, al = q[2], p[P_LU], 0.0, -0.5 * np.pi
        else:
            th, d, a, al = q[3] - 0.5 * np.pi, 0.0, p[P_LF], -0.5 * np.pi
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(al), np.sin(al)
        for k in range(3):
            x0, y0, z0 = R[i, k, 0], R[i, k, 1], R[i, k, 2]
            bx = x0 * ct + y0 * st            # RB = R · Rz(th)
            by = -x0 * st + y0 * ct
            RB[i, k, 0] = bx
            RB[i, k, 1] = by
            RB[i, k, 2] = z0
            R[i + 1, k, 0] = bx               # R' = RB · Rx(al)
            R[i + 1, k, 1] = by * ca + z0 * sa
            R[i + 1, k, 2] = -by * sa + z0 * ca
            O[i + 1, k] = O[i, k] + d * z0 + a * bx
    return O, R, RB


@njit(cache=True)
def _cr(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True)
def com_points(q, p):
    """World COM positions of the upper arm and forearm+hand (2×3)."""
    O, R, RB = frames(q, p)
    return _coms(O, R, RB, p)


@njit(cache=True)
def _coms(O, R, RB, p):
    c = np.zeros((2, 3))
    for k in range(3):
        c[0, k] = O[2, k] + p[P_UA + 1] * R[2, k, 2]       # along the humerus z₂
        c[1, k] = O[3, k] + p[P_FA + 1] * RB[3, k, 0]      # along the forearm x₄
    return c


@njit(cache=True)
def _point_jacobian(O, R, point, n_joints):
    J = np.zeros((6, 4))
    for i in range(n_joints):
        zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        vx, vy, vz = _cr(zx, zy, zz, point[0] - O[i, 0], point[1] - O[i, 1], point[2] - O[i, 2])
        J[0, i], J[1, i], J[2, i] = vx, vy, vz
        J[3, i], J[4, i], J[5, i] = zx, zy, zz
    return J


@njit(cache=True)
def point_jacobian(q, p, point, n_joints):
    """6×4 geometric Jacobian ``[v; ω]`` of a point moving with link ``n_joints``."""
    O, R, RB = frames(q, p)
    return _point_jacobian(O, R, point, n_joints)


@njit(cache=True)
def wrist_jacobian(q, p):
    O, R, RB = frames(q, p)
    return _point_jacobian(O, R, O[4], 4)


# ---- dynamics --------------------------------------------------------------------------

@njit(cache=True)
def mass_matrix_and_derivs(q, p, want_derivs):
    """Arm inertia matrix M_h (4×4), its partials dM[k] = ∂M/∂q_k, and the COM Jacobians.

    ``M = Σ_l m_l J_vlᵀ J_vl + J_ωlᵀ I_l J_ωl`` over the upper arm (link 3) and forearm
    (link 4); the partials use ``∂z_i/∂q_k = z_k × z_i`` (k < i), the corresponding rules
    for the COM lever arms, and ``∂I_l/∂q_k = [z_k]× I_l − I_l [z_k]×``.
    """
    O, R, RB = frames(q, p)
    com = _coms(O, R, RB, p)
    M = np.zeros((4, 4))
    dM = np.zeros((4, 4, 4))
    Jv = np.zeros((2, 3, 4))
    Jw = np.zeros((3, 4))
    dJv = np.zeros((3, 4))
    dJw = np.zeros((3, 4))
    I = np.zeros((3, 3))
    dI = np.zeros((3, 3))
    IJ = np.zeros((3, 4))
    dIJ = np.zeros((3, 4))
    mass = np.empty(2)
    mass[0], mass[1] = p[P_UA], p[P_FA]
    for l in range(2):
        nl = 3 + l
        m = mass[l]
        # world inertia: body RB[2] (upper arm, axis = local z) or RB[3] (forearm, local x)
        if l == 0:
            i0, i1, i2 = p[P_UA + 2], p[P_UA + 2], p[P_UA + 3]
        else:
            i0, i1, i2 = p[P_FA + 3], p[P_FA + 2], p[P_FA + 2]
        for a in range(3):
            for b in range(3):
                I[a, b] = (RB[2 + l, a, 0] * i0 * RB[2 + l, b, 0]
                           + RB[2 + l, a, 1] * i1 * RB[2 + l, b, 1]
                           + RB[2 + l, a, 2] * i2 * RB[2 + l, b, 2])
        Jw[:, :] = 0.0
        cx, cy, cz = com[l, 0], com[l, 1], com[l, 2]
        for i in range(nl):
            zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
            vx, vy, vz = _cr(zx, zy, zz, cx - O[i, 0], cy - O[i, 1], cz - O[i, 2])
            Jv[l, 0, i], Jv[l, 1, i], Jv[l, 2, i] = vx, vy, vz
            Jw[0, i], Jw[1, i], Jw[2, i] = zx, zy, zz
        # IJ = I Jw (3 x nl), so each entry below is a 3-term dot product
        for k in range(3):
            for i in range(nl):
                IJ[k, i] = I[k, 0] * Jw[0, i] + I[k, 1] * Jw[1, i] + I[k, 2] * Jw[2, i]
        for i in range(nl):
            for j in range(nl):
                acc = 0.0
                for k in range(3):
                    acc += m * Jv[l, k, i] * Jv[l, k, j] + Jw[k, i] * IJ[k, j]
                M[i, j] += acc
        if not want_derivs:
            continue
        for kq in range(nl):
            kx, ky, kz = R[kq, 0, 2], R[kq, 1, 2], R[kq, 2, 2]
            dJv[:, :] = 0.0
            dJw[:, :] = 0.0
            for i in range(nl):
                zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
                if kq < i:
                    vx, vy, vz = Jv[l, 0, i], Jv[l, 1, i], Jv[l, 2, i]
                    dJv[0, i], dJv[1, i], dJv[2, i] = _cr(kx, ky, kz, vx, vy, vz)
                    dJw[0, i], dJw[1, i], dJw[2, i] = _cr(kx, ky, kz, zx, zy, zz)
                else:
                    rx, ry, rz = _cr(kx, ky, kz, cx - O[kq, 0], cy - O[kq, 1], cz - O[kq, 2])
                    dJv[0, i], dJv[1, i], dJv[2, i] = _cr(zx, zy, zz, rx, ry, rz)
            # dI = S I − I S, S = [k]×:  (S I)[:, b] = k × I[:, b];  (I S)[a, :] = −k × I[a, :]
            for b in range(3):
                ux, uy, uz = _cr(kx, ky, kz, I[0, b], I[1, b], I[2, b])
                dI[0, b], dI[1, b], dI[2, b] = ux, uy, uz
            for a in range(3):
                ux, uy, uz = _cr(kx, ky, kz, I[a, 0], I[a, 1], I[a, 2])
                dI[a, 0] += ux
                dI[a, 1] += uy
                dI[a, 2] += uz
            for k in range(3):
                for i in range(nl):
                    dIJ[k, i] = dI[k, 0] * Jw[0, i] + dI[k, 1] * Jw[1, i] + dI[k, 2] * Jw[2, i]
            for i in range(nl):
                for j in range(i, nl):
                    acc = 0.0
                    for k in range(3):
                        acc += (m * (dJv[k, i] * Jv[l, k, j] + Jv[l, k, i] * dJv[k, j])
                                + dJw[k, i] * IJ[k, j] + Jw[k, i] * dIJ[k, j]
                                + IJ[k, i] * dJw[k, j])
                    dM[kq, i, j] += acc
                    if j != i:
                        dM[kq, j, i] += acc
    return M, dM, Jv, mass


@njit(cache=True)
def gravity_torque(q, p):
    """G_h(θ) = Σ_l m_l g J_vl[z, :] (without the inertia computations)."""
    O, R, RB = frames(q, p)
    com = _coms(O, R, RB, p)
    G = np.zeros(4)
    g = p[P_G]
    for l in range(2):
        m = p[P_UA] if l == 0 else p[P_FA]
        for i in range(3 + l):
            # z-component of z_i × (c − o_i)
            vz = R[i, 0, 2] * (com[l, 1] - O[i, 1]) - R[i, 1, 2] * (com[l, 0] - O[i, 0])
            G[i] += m * g * vz
    return G


@njit(cache=True)
def arm_dynamics(q, qd, p):
    """(M_h, C, G_h) of the arm alone (eq 6 without friction); C from Christoffel symbols."""
    M, dM, Jv, mass = mass_matrix_and_derivs(q, p, True)
    C = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += 0.5 * (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * qd[k]
            C[i, j] = acc
    G = np.zeros(4)
    g = p[P_G]
    for l in range(2):
        for i in range(4):
            G[i] += mass[l] * g * Jv[l, 2, i]
    return M, C, G


@njit(cache=True)
def friction(qd, p):
    """Human + reflected robot joint friction ``b θ̇ + F_c tanh(θ̇/v_c)`` (4)."""
    out = np.empty(4)
    vc = p[P_VC]
    for i in range(4):
        out[i] = ((p[P_HV + i] + p[P_RV + i]) * qd[i]
                  + (p[P_HC + i] + p[P_RC + i]) * np.tanh(qd[i] / vc))
    return out


@njit(cache=True)
def limit_torque(q, qd, p):
    """Resisting torque of the range-of-motion limits (one-sided spring–damper)."""
    out = np.zeros(4)
    for i in range(4):
        lo, hi = p[P_LO + i], p[P_HI + i]
        if q[i] > hi:
            out[i] = p[P_KL] * (q[i] - hi) + p[P_BL] * qd[i]
        elif q[i] < lo:
            out[i] = p[P_KL] * (q[i] - lo) + p[P_BL] * qd[i]
    return out


@njit(cache=True)
def observe(s, p):
    return s[:4].copy(), s[4:8].copy()


@njit(cache=True)
def model(s, p):
    """``D = M_h + J_r``, C, ``G = G_h`` (+ friction if the variant asks for it)."""
    q = s[:4]
    qd = s[4:8]
    M, C, G = arm_dynamics(q, qd, p)
    for i in range(4):
        M[i, i] += p[P_RJ + i]
    if p[P_FRIC_IN_G] > 0.5:
        G = G + friction(qd, p)
    return q.copy(), qd.copy(), M, C, G


@njit(cache=True)
def regressor(s, v, a, p):
    """No linear-in-parameters regressor is provided for this plant: shape (4, 0)."""
    return np.zeros((4, 0))


@njit(cache=True)
def actuate(s, F_cmd, p):
    """Human-joint torques saturated per joint, and robot efforts ``u = Aᵀ τ_h`` (7)."""
    tau = np.empty(4)
    for i in range(4):
        lim = p[P_TL + i]
        tau[i] = min(max(F_cmd[i], -lim), lim)
    u = np.zeros(7)
    u[1] = tau[0]
    u[2] = tau[0]
    u[3] = tau[0]
    u[4] = -tau[1]
    u[5] = tau[2]
    u[6] = -tau[3]
    return u, tau


@njit(cache=True)
def robot_to_human_torque(u):
    """Human-joint torque of robot efforts u: ``(A Aᵀ)⁻¹ A u`` (the pure-moment part)."""
    out = np.empty(4)
    out[0] = (u[1] + u[2] + u[3]) / 3.0
    out[1] = -u[4]
    out[2] = u[5]
    out[3] = -u[6]
    return out


@njit(cache=True)
def deriv(s, u, f_h, p):
    """ṡ: ``(M_h + J_r) θ̈ = τ_robot + f_h − C θ̇ − G_h − F − τ_lim``."""
    q = s[:4]
    qd = s[4:8]
    M, dM, Jv, mass = mass_matrix_and_derivs(q, p, True)
    fr = friction(qd, p)
    lim = limit_torque(q, qd, p)
    tr = robot_to_human_torque(u)
    rhs = np.empty(4)
    g = p[P_G]
    for i in range(4):
        M[i, i] += p[P_RJ + i]
        # C θ̇ = Σ_k θ̇_k (∂_k M) θ̇ − ½ [θ̇ᵀ (∂_i M) θ̇]_i  (the Christoffel form, contracted)
        cq = 0.0
        for j in range(4):
            for k in range(4):
                cq += (dM[k, i, j] - 0.5 * dM[i, j, k]) * qd[j] * qd[k]
        Gi = g * (mass[0] * Jv[0, 2, i] + mass[1] * Jv[1, 2, i])
        rhs[i] = tr[i] + f_h[i] - Gi - fr[i] - lim[i] - cq
    qdd = solve(M, rhs)
    out = np.empty(8)
    out[:4] = qd
    out[4:] = qdd
    return out


# ---- sensors (eqs 2-5) -------------------------------------------------------------------

@njit(cache=True)
def _min_norm_wrench(J, tau):
    """Minimum-norm w (6) with ``Jᵀ w = tau`` on the columns where tau is required."""
    JtJ = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(6):
                acc += J[k, i] * J[k, j]
            JtJ[i, j] = acc
    y = solve(JtJ, tau)
    w = np.zeros(6)
    for k in range(6):
        acc = 0.0
        for i in range(4):
            acc += J[k, i] * y[i]
        w[k] = acc
    return w


@njit(cache=True)
def sensor_frames(q, p):
    """Origins and rotations of {su} (cuff on the upper arm) and {sg} (gripper at wrist).

    {su} has the upper-arm body's orientation at ``cuff_position`` along the humerus;
    {sg} is the wrist frame {4}.
    """
    O, R, RB = frames(q, p)
    return _sensor_frames(O, R, RB, p)


@njit(cache=True)
def _sensor_frames(O, R, RB, p):
    o_su = O[2] + p[P_CUFF] * R[2, :, 2]
    return o_su, RB[2].copy(), O[4].copy(), R[4].copy()


@njit(cache=True)
def sensor_wrenches(q, tau_int, p):
    """Physical sensor readings [f_su, n_su, f_sg, n_sg] (in sensor frames) for an
    interaction torque ``tau_int`` the arm exerts on the robot (see module docstring)."""
    O, R, RB = frames(q, p)
    o_su, R_su, o_sg, R_sg = _sensor_frames(O, R, RB, p)
    share = p[P_SHARE]
    tg = np.empty(4)
    tc = np.zeros(4)
    for i in range(3):
        tg[i] = share * tau_int[i]
        tc[i] = (1.0 - share) * tau_int[i]
    tg[3] = tau_int[3]
    Jg = _point_jacobian(O, R, o_sg, 4)
    Jc = _point_jacobian(O, R, o_su, 4)   # elbow column kept: forces zero moment about it
    wg = _min_norm_wrench(Jg, tg)
    wc = _min_norm_wrench(Jc, tc)
    out = np.zeros(12)
    for i in range(3):
        for k in range(3):
            out[i] += R_su[k, i] * wc[k]
            out[3 + i] += R_su[k, i] * wc[3 + k]
            out[6 + i] += R_sg[k, i] * wg[k]
            out[9 + i] += R_sg[k, i] * wg[3 + k]
    return out


@njit(cache=True)
def _ft_transform(R, P, f, n):
    """Force–moment transformation (eqs 2-3): ``[R f; P × R f + R n]``."""
    Rf = np.zeros(3)
    Rn = np.zeros(3)
    for i in range(3):
        for k in range(3):
            Rf[i] += R[i, k] * f[k]
            Rn[i] += R[i, k] * n[k]
    m = _cross(P, Rf) + Rn
    return Rf, m


@njit(cache=True)
def torque_from_sensors(q, w, p):
    """Eqs 2–5: joint torques from the two sensor wrenches ``w`` (12, sensor frames)."""
    O, R, RB = frames(q, p)
    o_su, R_su, o_sg, R_sg = _sensor_frames(O, R, RB, p)
    R2, o2 = R[2], O[2]
    R4, o4 = R[4], O[4]
    # eq 2: {su} -> {2}; ²R_su = R2ᵀ R_su, ²P_su = R2ᵀ (o_su − o2)
    R2su = np.zeros((3, 3))
    P2su = np.zeros(3)
    R42 = np.zeros((3, 3))
    P42 = np.zeros(3)
    R4sg = np.zeros((3, 3))
    P4sg = np.zeros(3)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                R2su[i, j] += R2[k, i] * R_su[k, j]
                R42[i, j] += R4[k, i] * R2[k, j]
                R4sg[i, j] += R4[k, i] * R_sg[k, j]
            P2su[i] += R2[j, i] * (o_su[j] - o2[j])
            P42[i] += R4[j, i] * (o2[j] - o4[j])
            P4sg[i] += R4[j, i] * (o_sg[j] - o4[j])
    f2, n2 = _ft_transform(R2su, P2su, w[0:3], w[3:6])
    f4u, n4u = _ft_transform(R42, P42, f2, n2)          # eq 3
    f4g, n4g = _ft_transform(R4sg, P4sg, w[6:9], w[9:12])
    wt = np.empty(6)                                     # eq 4
    wt[0:3] = f4u + f4g
    wt[3:6] = n4u + n4g
    # eq 5: ⁴J₄ = blockdiag(R4ᵀ, R4ᵀ) J (wrist Jacobian in frame {4})
    J = _point_jacobian(O, R, o4, 4)
    tau = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for k in range(3):
            jv = R4[0, k] * J[0, i] + R4[1, k] * J[1, i] + R4[2, k] * J[2, i]
            jw = R4[0, k] * J[3, i] + R4[1, k] * J[4, i] + R4[2, k] * J[5, i]
            acc += jv * wt[k] + jw * wt[3 + k]
        tau[i] = acc
    return tau


@njit(cache=True)
def interaction_torque(s, f_h, p):
    """τ_int = τ_m − G_h(θ): what the arm exerts on the robot (eq 7's assumption)."""
    return f_h - gravity_torque(s[:4], p)


@njit(cache=True)
def human_jacobian(s, p):
    """Identity: the interaction coordinates are the patient's own joints."""
    return np.eye(4)


@njit(cache=True)
def measure(s, f_h, p, noise):
    """The measured human torque (eqs 2–5) with bias and ``noise`` (12 standard normals)."""
    q = s[:4]
    tau_int = interaction_torque(s, f_h, p)
    exact = p[P_NF] == 0.0 and p[P_NT] == 0.0
    for k in range(12):
        exact = exact and p[P_BIAS + k] == 0.0
    if exact:
        # ideal sensors: eqs 2-5 return τ_int exactly (round trip tested to 1e-10), so the
        # 1 kHz loop skips the wrench synthesis (about 8 µs per step)
        return tau_int
    w = sensor_wrenches(q, tau_int, p)
    for k in range(12):
        std = p[P_NF] if (k % 6) < 3 else p[P_NT]
        w[k] += p[P_BIAS + k] + std * noise[k]
    return torque_from_sensors(q, w, p)


def cuff_elbow_error(q, wrench_su, p) -> float:
    """Elbow torque that eqs 3–5 assign to an upper-arm cuff wrench (physically 0)."""
    w = np.zeros(12)
    w[:6] = wrench_su
    return float(torque_from_sensors(np.asarray(q, float), w, p)[3])


# ---- robot (Table I) and the joint mapping (eq 1) ---------------------------------------

def robot_fk(theta_r, par: NTUHArmParams) -> list[np.ndarray]:
    """Homogeneous transforms of robot frames {1}..{7} (Table I, ``theta_r[0]`` = d₁)."""
    lu, lf = par.lengths()
    rows = [(np.pi / 2, theta_r[0], 0.0, 0.0),
            (theta_r[1], 0.0, par.robot_a2_m, 0.0),
            (theta_r[2], 0.0, par.robot_a3_m, 0.0),
            (theta_r[3], 0.0, par.robot_a4_m, -np.pi / 2),
            (theta_r[4] - np.pi / 2, 0.0, 0.0, -np.pi / 2),
            (theta_r[5], lu, 0.0, np.pi / 2),
            (theta_r[6] + np.pi / 2, 0.0, lf, 0.0)]
    T = np.eye(4)
    out = []
    for th, d, a, al in rows:
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, d], [0, 0, 0, 1.0]])
        out.append(T.copy())
    return out


def robot_to_human(theta_r) -> np.ndarray:
    """Eq 1: human joint angles from robot joints (``theta_r[0]`` is the prismatic d₁)."""
    t = np.asarray(theta_r, float)
    return np.array([t[1] + t[2] + t[3] - np.pi / 2, -t[4], t[5], -t[6]])


def human_to_robot(theta_h, par: NTUHArmParams, elbow_up: bool = True) -> np.ndarray:
    """Inverse of eq 1 for the GH position ``par.robot_gh_xy_m`` held by joints 2–3."""
    sh, sv, sr, e = np.asarray(theta_h, float)
    phi = sh + np.pi / 2
    a2, a3, a4 = par.robot_a2_m, par.robot_a3_m, par.robot_a4_m
    gx, gy = par.robot_gh_xy_m
    x3, y3 = gx - a4 * np.cos(phi), gy - a4 * np.sin(phi)
    c = (x3 * x3 + y3 * y3 - a2 * a2 - a3 * a3) / (2 * a2 * a3)
    if abs(c) > 1:
        raise ValueError(f"human_to_robot: GH position {par.robot_gh_xy_m} m is out of reach "
                         f"of joints 2-3 (a2={a2}, a3={a3}) at θ_sh={sh:.3f} rad")
    t3 = np.arccos(c) * (1 if elbow_up else -1)
    t2 = np.arctan2(y3, x3) - np.arctan2(a3 * np.sin(t3), a2 + a3 * np.cos(t3))
    t4 = phi - t2 - t3
    return np.array([par.robot_gh_height_m, t2, t3, t4, -sv, sr, -e])


MAPPING_A = np.array([[0, 1, 1, 1, 0, 0, 0], [0, 0, 0, 0, -1, 0, 0],
                      [0, 0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 0, -1]], dtype=float)


# ---- reference quantities for tests ------------------------------------------------------

def kinetic_energy_links(q, qd, p, h: float = 1e-6) -> float:
    """Σ ½ m v² + ½ ωᵀ I ω from finite differences of COM positions and body rotations
    (independent of the Jacobians), plus the reflected robot inertia ½ J_r θ̇²."""
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    c1, c0 = com_points(q + h * qd, p), com_points(q - h * qd, p)
    _, _, RB1 = frames(q + h * qd, p)
    _, _, RB0 = frames(q - h * qd, p)
    _, _, RB = frames(q, p)
    v = (c1 - c0) / (2 * h)
    ke = 0.5 * p[P_UA] * v[0] @ v[0] + 0.5 * p[P_FA] * v[1] @ v[1]
    for l, o, axis in ((0, P_UA, 2), (1, P_FA, 0)):
        Rdot = (RB1[2 + l] - RB0[2 + l]) / (2 * h)
        W = Rdot @ RB[2 + l].T
        w_world = np.array([W[2, 1], W[0, 2], W[1, 0]])
        w_body = RB[2 + l].T @ w_world
        Il = np.full(3, p[o + 2])
        Il[axis] = p[o + 3]
        ke += 0.5 * np.sum(Il * w_body ** 2)
    ke += 0.5 * np.sum(p[P_RJ:P_RJ + 4] * qd ** 2)
    return float(ke)


def potential_energy(q, p) -> float:
    c = com_points(np.asarray(q, float), p)
    return float(p[P_G] * (p[P_UA] * c[0, 2] + p[P_FA] * c[1, 2]))


class NTUHArm(Plant):
    """The NTUH-ARM + 4-DOF human arm behind the :class:`~rehab_envs.core.components.Plant` API."""

    name = "ntuh_arm"
    dim = 4
    n_state = 8
    n_u = 7
    n_sensor_noise = 12
    coord_names = COORD_NAMES
    coord_unit = "rad"
    force_unit = "N·m"
    # f_meas = τ_m − G_h: an AAN-type controller must add G back (gravity compensation)
    measured_force_includes_gravity = True
    kernels = PlantKernels(observe=observe, model=model, regressor=regressor, actuate=actuate,
                           deriv=deriv, measure=measure, human_jacobian=human_jacobian)

    def __init__(self, params: NTUHArmParams | None = None, **overrides):
        self.params = resolve_params("NTUHArm", NTUHArmParams, params, overrides)
        # Healthy peak isometric torques, N·m (*ours*, rounded; the seed gives none): of the
        # order reported for adult men, e.g. shoulder ≈ 40-70 N·m (flexion, horizontal
        # adduction), rotation ≈ 30-40 N·m, elbow flexion ≈ 60-70 N·m.
        self.human_capacity = np.asarray(self.params.healthy_capacity_nm, float)
        self.viscous_friction = np.asarray(self.params.human_viscous_nms_per_rad, float)
        self._p = param_array(self.params)

    def param_array(self) -> np.ndarray:
        return self._p.copy()

    def model_param_array(self, robot_reflected: bool = True, friction: bool = False,
                          mass_scale: float = 1.0, exclude_human: bool = False,
                          **variant) -> np.ndarray:
        """The controller's model: ``robot_reflected=False`` gives the paper's M_h alone,
        ``friction=True`` adds F_h + F_r to G, ``mass_scale`` scales the arm's inertia."""
        self._check_variant(variant, "robot_reflected, friction, mass_scale, exclude_human")
        if not (np.isfinite(mass_scale) and mass_scale >= 0):
            raise ValueError(f"NTUHArm.model_param_array: mass_scale must be >= 0, got {mass_scale}")
        return param_array(self.params, robot_reflected, friction, mass_scale, exclude_human)

    def initial_state(self, x0, xdot0) -> np.ndarray:
        x0 = np.asarray(x0, float)
        xdot0 = np.asarray(xdot0, float)
        if x0.shape != (4,) or xdot0.shape != (4,):
            raise ValueError(f"NTUHArm: x0 and xdot0 need 4 joint values, got {x0.shape}, "
                             f"{xdot0.shape}")
        if not self.contains(x0):
            raise ValueError(f"NTUHArm: start {np.round(x0 / DEG, 2).tolist()}° is outside the "
                             f"range of motion {np.round(self._p[P_LO:P_LO + 4] / DEG).tolist()}"
                             f"–{np.round(self._p[P_HI:P_HI + 4] / DEG).tolist()}°")
        return np.concatenate([x0, xdot0])

    def contains(self, x) -> bool:
        x = np.asarray(x, float)
        p = self._p
        return bool(x.shape == (4,) and np.all(np.isfinite(x))
                    and np.all(x >= p[P_LO:P_LO + 4] - 1e-12)
                    and np.all(x <= p[P_HI:P_HI + 4] + 1e-12))

    # -- MuJoCo backend --
    def mjcf(self) -> str:
        return ntuh_arm_mjcf(self.params)

    def mujoco_reset(self, model, data, s) -> None:
        import mujoco
        data.qpos[:] = s[:4]
        data.qvel[:] = s[4:8]
        data.qfrc_applied[:] = 0.0
        mujoco.mj_forward(model, data)

    def mujoco_state(self, model, data) -> np.ndarray:
        return np.concatenate([data.qpos[:4], data.qvel[:4]])

    def mujoco_apply(self, model, data, u, f_h) -> None:
        """Robot torque + patient torque − Coulomb friction − ROM limits as joint forces
        (viscous friction is MuJoCo's joint damping, the reflected inertia its armature)."""
        p = self._p
        q = data.qpos[:4].copy()
        qd = data.qvel[:4].copy()
        coul = (p[P_HC:P_HC + 4] + p[P_RC:P_RC + 4]) * np.tanh(qd / p[P_VC])
        data.qfrc_applied[:4] = (robot_to_human_torque(np.asarray(u, float)) + f_h - coul
                                 - limit_torque(q, qd, p))

    def mujoco_kernels(self):
        return mj_apply, mj_state


# ---- the same two methods as kernels of the compiled MuJoCo loop (core/mj_loop.py) --------

@njit(cache=True)
def mj_apply(fns, mp, dp, mj, u, f_h, p):
    """:meth:`NTUHArm.mujoco_apply`: robot + patient torque − Coulomb friction − ROM limits."""
    q = mj[0][:4].copy()
    qd = mj[1][:4].copy()
    coul = (p[P_HC:P_HC + 4] + p[P_RC:P_RC + 4]) * np.tanh(qd / p[P_VC])
    tau = robot_to_human_torque(u) + f_h - coul - limit_torque(q, qd, p)
    qfrc = mj[3]
    for i in range(4):
        qfrc[i] = tau[i]


@njit(cache=True)
def mj_state(fns, mp, dp, mj, p):
    """:meth:`NTUHArm.mujoco_state`: s = (q, q̇)."""
    qpos, qvel = mj[0], mj[1]
    s = np.empty(8)
    for i in range(4):
        s[i] = qpos[i]
        s[4 + i] = qvel[i]
    return s


def ntuh_arm_mjcf(par: NTUHArmParams, timestep_s: float = 0.001) -> str:
    """MJCF of the arm: one body per DH link, hinges about the DH z axes (numbers from ``par``).

    Body i's frame is DH frame {i−1} turned by the home offset, so hinge angle = θ_h,i.
    Links 1–2 are massless in the analytic model; MuJoCo needs a positive mass, so they get
    1e-9 kg / 1e-12 kg·m² (negligible). The reflected robot inertia is the joint armature,
    the viscous friction the joint damping.
    """
    lu, lf = par.lengths()
    seg = par.segments()
    ua, fa = seg["upper_arm"], seg["forearm_hand"]
    arm = [a + b for a, b in zip(par.robot_inertia_kgm2, (0, 0, 0, 0))]
    damp = [a + b for a, b in zip(par.human_viscous_nms_per_rad, par.robot_viscous_nms_per_rad)]

    def quat_rx_rz(al, hz):
        # rotation Rx(al) · Rz(hz) as a quaternion (w, x, y, z)
        qx = np.array([np.cos(al / 2), np.sin(al / 2), 0, 0])
        qz = np.array([np.cos(hz / 2), 0, 0, np.sin(hz / 2)])
        w1, x1, y1, z1 = qx
        w2, x2, y2, z2 = qz
        return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)

    def fmt(v):
        return " ".join(f"{x:.12g}" for x in v)

    tiny = 'mass="1e-9" diaginertia="1e-12 1e-12 1e-12"'
    j = [f'<joint name="{n}" type="hinge" axis="0 0 1" armature="{arm[i]:.9g}" '
         f'damping="{damp[i]:.9g}"/>' for i, n in enumerate(COORD_NAMES)]
    # body1 in world: frame {0} · Rz(home1); body_{i+1} in body_i: Tz(d_i) Tx(a_i) Rx(α_i) Rz(home_{i+1})
    q1 = quat_rx_rz(0.0, HUMAN_HOME[0])
    q2 = quat_rx_rz(HUMAN_ALPHA[0], HUMAN_HOME[1])
    q3 = quat_rx_rz(HUMAN_ALPHA[1], HUMAN_HOME[2])
    q4 = quat_rx_rz(HUMAN_ALPHA[2], HUMAN_HOME[3])
    r_u, r_f = ua["radius_m"], fa["radius_m"]
    It_u, Ia_u = ua["inertia_transverse_kgm2"], ua["inertia_axial_kgm2"]
    It_f, Ia_f = fa["inertia_transverse_kgm2"], fa["inertia_axial_kgm2"]
    skin = "0.9 0.7 0.55 1"
    return f"""<mujoco model="ntuh_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep_s}" gravity="0 0 {-par.gravity_m_s2:.9g}" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 -1 2" dir="0 0.5 -1"/>
    <!-- "top" is the env's default view: behind and above the patient, looking forward -->
    <camera name="top" pos="0.15 -1.1 0.45" xyaxes="1 0 0 0 0.3 1"/>
    <camera name="side" pos="1.4 0.3 0.2" xyaxes="0 1 0 0 0 1"/>
    <geom type="capsule" fromto="-0.2 0 0 -0.2 0 -0.5" size="0.12" rgba="0.4 0.5 0.7 1" contype="0" conaffinity="0"/>
    <geom type="sphere" size="0.05" rgba="{skin}" contype="0" conaffinity="0"/>
    <body name="link1" quat="{fmt(q1)}">
      {j[0]}
      <inertial pos="0 0 0" {tiny}/>
      <body name="link2" quat="{fmt(q2)}">
        {j[1]}
        <inertial pos="0 0 0" {tiny}/>
        <body name="upper_arm" quat="{fmt(q3)}">
          {j[2]}
          <inertial pos="0 0 {ua['com_m']:.12g}" mass="{ua['mass_kg']:.12g}" diaginertia="{It_u:.12g} {It_u:.12g} {Ia_u:.12g}"/>
          <geom type="cylinder" fromto="0 0 0 0 0 {lu:.12g}" size="{r_u:.9g}" rgba="{skin}" contype="0" conaffinity="0"/>
          <body name="forearm" pos="0 0 {lu:.12g}" quat="{fmt(q4)}">
            {j[3]}
            <inertial pos="{fa['com_m']:.12g} 0 0" mass="{fa['mass_kg']:.12g}" diaginertia="{Ia_f:.12g} {It_f:.12g} {It_f:.12g}"/>
            <geom type="cylinder" fromto="0 0 0 {lf:.12g} 0 0" size="{r_f:.9g}" rgba="{skin}" contype="0" conaffinity="0"/>
            <site name="wrist" pos="{lf:.12g} 0 0" size="0.02" rgba="1 0 0 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
