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

# The package by section (the names below are re-exported so that
# ``from rehab_envs.plants.ntuh_arm import X`` works for every X of the former single module):
# params (anthropometry, NTUHArmParams, plant_p), kinematics (Table II frames, Table I and the
# eq 1 mapping), dynamics (eqs 6-10), sensors (eqs 2-5), kernels (the ABI), energy (reference
# quantities), mjcf (the MuJoCo twin), plant (NTUHArm).
from rehab_envs.plants.ntuh_arm.params import (COORD_NAMES, DEG, FOREARM_RANGE_M, G0,
                                               HUMAN_ALPHA, HUMAN_HOME, NTUH_PARAMS, P_BIAS,
                                               P_BL, P_CUFF, P_FA, P_FRIC_IN_G, P_G, P_HC, P_HI,
                                               P_HV, P_KL, P_LEN, P_LF, P_LO, P_LU, P_NF, P_NT,
                                               P_RC, P_RJ, P_RV, P_SHARE, P_TL, P_UA, P_VC,
                                               UPPER_ARM_RANGE_M, WINTER_FOREARM_HAND,
                                               WINTER_LENGTH_FRACTION, WINTER_UPPER_ARM,
                                               NTUHArmParams, param_array)
from rehab_envs.plants.ntuh_arm.kinematics import (MAPPING_A, com_points, frames,
                                                   human_to_robot, point_jacobian, robot_fk,
                                                   robot_to_human, robot_to_human_torque,
                                                   wrist_jacobian, _coms, _cr, _point_jacobian)
from rehab_envs.plants.ntuh_arm.dynamics import (arm_dynamics, friction, gravity_torque,
                                                 limit_torque, mass_matrix_and_bias,
                                                 mass_matrix_and_derivs)
from rehab_envs.plants.ntuh_arm.sensors import (cuff_elbow_error, interaction_torque,
                                                sensor_frames, sensor_wrenches,
                                                torque_from_sensors, _ft_transform,
                                                _min_norm_wrench, _sensor_frames)
from rehab_envs.plants.ntuh_arm.kernels import (actuate, deriv, human_jacobian, measure,
                                                mj_apply, mj_state, model, observe, regressor)
from rehab_envs.plants.ntuh_arm.energy import kinetic_energy_links, potential_energy
from rehab_envs.plants.ntuh_arm.mjcf import ntuh_arm_mjcf
from rehab_envs.plants.ntuh_arm.plant import NTUHArm
