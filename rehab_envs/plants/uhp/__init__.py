"""Universal Haptic Pantograph in ARM mode: SEA drive + pantograph (Mancisidor et al., mancisidor2017).

Coordinates (paper §3-4): z up, origin at the equilibrium transmission point P0; the actuated
bar hangs from the spherical joint P_E = (0, 0, l3), so P_Tr lies on the sphere of eq 9
(lower hemisphere). The x-SEA (motor m1) pulls P_Tr with springs S_A (motor pulley p1 at
x = −l1) and S_C (idler p2 at x = +l2); the y-SEA (m2) with S_B (motor pulley at y = +l1)
and S_D (idler at y = −l2). Pulley centres sit r below z = 0, so every cable is horizontal
at rest (eqs 6, 8, 12, 14).

**State** ``s = [q_m1, q_m2, x_Tr, y_Tr, q̇_m1, q̇_m2, ẋ_Tr, ẏ_Tr]`` (motor angles, rad; the
transmission point's horizontal coordinates, m; z_Tr follows from eq 9). **Interaction
coordinates** P_Cn (x, y): by eq 29, ``(x_Cn, y_Cn) = −k_a (x_Tr, y_Tr)`` with the
amplification ``k_a = (l4 + d1 + l7)/l3`` (3.22 at d1 = 0; the paper's "3.2×").

SEA drive (§3)
--------------
Spring extension of spring i (eqs 1-8, 10-16), in the pulley plane (a, z) with the
out-of-plane coordinate b (a = x, b = y for A, C; a = y, b = x for B, D)::

    n_i = l_i + r_i θ_i + σ_i r_p1 q_mj − l_ref,i      l_i = sqrt(d_i² + b²)

where d_i is the in-plane tangent length, θ_i the tangent point's angle from the pulley top
(positive toward P_Tr) and σ = +1 for the upper (wound) springs A, B, −1 for C, D.
*Correction*: the printed eqs 3 and 15 carry the wrap term with the opposite sign
(−θ_A r_p1, +θ_C r_p2 in the paper's angle convention). With the printed sign the cable
force would not act along the cable; with ours ``∇_P (d + r θ)`` equals the unit vector
along the cable (checked by finite differences in the tests), the envelope property of a
cable wrapped on a pulley.

Spring law *(ours, from Table 1's l_0i)*: we read l_0i (31-38 mm, each larger than the 30 mm
spring travel) as the pretension stretch at assembly, so the tension is
``T_i = k max(l_0i + n_i, 0)``: every cable is taut over the whole ±30 mm travel (the paper's
linear ``F = k n`` model with both antagonists acting holds there), and a cable that would
be pushed goes slack (zero force) instead of pushing. Spring forces follow from the spring
energy by virtual work: on the motor ``−T_i σ_i r_p1`` and on P_Tr ``−T_i ∇_P n_i``. This
differs from the printed eqs 23 and 27 in two small ways: (1) eq 23's factor
``sqrt(cos²β cos²δ + sin²δ)`` (< 0.4 % in the workspace) is not what eq 3's length model
implies (∂n/∂q_m = r_p1 exactly) and is dropped in the plant; (2) eq 27 uses the geometric
cable directions v_i, which differ from −∇_P n_i by second-order terms in b/l_i. The
*estimators* use the printed eqs 23/27 (with the sign fix below), so the simulation contains
the paper's own model error. *Correction*: eqs 22-27 are sign-inconsistent for the lower
springs (eq 15 defines n_SC as an extension, but eq 26's v_C points away from the pulley, so
eq 27 would make S_C push P_Tr away from equilibrium and cancel S_A); we use forces along the
cable towards the pulley for all four springs.

Motor dynamics eq 19 (viscous + tanh Coulomb friction, Table 1). Coulomb friction with
β ≈ 4200 s/rad is far too stiff for RK4 at 1 ms (the friction slope F_c β / I_m ≈ 10⁶ 1/s
needs dt < 3 µs). So friction is integrated **implicitly**: ``actuate`` solves the backward-
Euler motor velocity ``I (ω⁺ − ω)/dt = τ_net − F_c tanh(β ω⁺)`` over the control period
(``dt_s``, which must equal the env step) and hands the resulting friction torque to
``deriv`` in ``u[2:4]`` (held over the step like the motor torque). This is how MuJoCo treats
``frictionloss``; viscous friction (tiny) stays explicit.

Pantograph (§4)
---------------
In ARM mode the bars stay in the plane π through the y axis of P_E, tilted by α about y
(eq 34); the actuated bar (E1-E3, rigid) has orientation ``R_y(α) R_x(φ1)``, the parallel
bar E5 ``R_y(α) R_x(φ2)`` about P_I = (0, l10, l3), the transverse bar E4 ``R_y(α) R_x(φ3)``
from P_G (distance l4 + d1 + l6 above P_E) to P_H (four-bar closure eq 32, solved as the
intersection of two circles). The bar direction is ``e = (sinα cosφ1, −sinφ1, cosα cosφ1)``,
so ``P_Tr = P_E − l3 e`` reproduces eqs 34-35. *Corrections*: eq 36 has ``+l10`` where eqs
30-32 put P_I at +l10 (``y_H − l10``); eq 47's angular velocity signs correspond to a
different α sign convention — we use ``ω = α̇ ŷ + ψ̇ R_y(α) x̂`` for a body at ``R_y(α) R_x(ψ)``.

Dynamics (eqs 42-54): we apply Lagrange's equations in the minimal coordinates θ = (α, φ1)
(the passive variables and the closure of eqs 50-51 are eliminated by the four-bar
kinematics). The mass matrix and gravity vector are **derived symbolically by hand**
(closed form below): for every element, the COM lies in π at (y^π, w^π)(φ1), so
``|∂p/∂α|² = w²``, the α-φ1 cross terms vanish and ``M(θ) = diag(a(φ1), b(φ1))`` with

    a = Σ m w² + I_y cos²ψ + I_z sin²ψ,    b = Σ m |ρ'|² + I_x ψ'²

(ρ' = d(y^π, w^π)/dφ1, ψ' = dψ/dφ1 from the four-bar velocity loop), ``U = Σ m g (l3 + w cosα)``.
The Coriolis terms (Christoffel symbols of M) use **numerical** central differences of the
analytic a(φ1), b(φ1). The model is mapped to q = (x_Tr, y_Tr) and to P_Cn by the exact
Jacobians (eqs 39-41): ``D̂ = M_q/k_a²``, ``Ĉ = C_q/k_a²``, ``Ĝ = −G_q/k_a``.

Table 1's inertia tensors are three principal moments per element; the paper does not say
about which axes. *(ours)*: the 2nd (smallest) entry is about the element's long axis, the
1st about the normal of π, the 3rd about the in-plane axis normal to the bar.

Inner SEA force loop *(ours)*: the controller's contact force F_cmd becomes a desired
generalized spring force ``Q_d = −k_a F_cmd``; the motor angles that produce it follow from
the spring stiffness ``K_m = ∂Q/∂q_m`` (desired extensions clamped to the ±30 mm travel);
the motor torque is spring-torque feed-forward + eq 19's friction model (compensation at the
reference velocity) + a PD on motor angle with natural frequency ``sea_bandwidth_hz``
(default 20 Hz, ζ = 1) plus velocity feed-forward keeping the springs' extensions while P_Tr
moves. Measured (tests, ``reproduce.mancisidor``): 10-90 % force rise ≈ 25 ms, −3 dB force
bandwidth ≈ 12.6 Hz at P_Cn (pantograph locked, 10 N), transparency error < 0.5 N with the
patient moving at 0.25 m/s (≈ 2 N without the friction compensation). The ±30 mm travel is
enforced only on the *desired* extensions; mechanical stops are not modelled, so a patient
who pushes faster than the loop can stretch a spring past 30 mm (the force stays linear).

Sensing (§2, §5): encoders q_m and potentiometers n_SA, n_SB with Gaussian noise
(σ defaults *ours*). ``measure`` runs the paper's estimators: P_Tr from eqs 5-9 (Newton on
the sphere), n_SC, n_SD from eq 15, F_Tr from eq 27, and the contact force from the
pantograph model eq 52 — quasi-statically (``F_Cn = (Q_Tr − G)/k_a``): the D P̈ + C Ṗ terms
need differentiated signals, which a memoryless sensor model cannot form. The offline
reproduction (``rehab_envs.reproduce.mancisidor``) uses the full eq 52 with differentiated
estimates.

MuJoCo twin (:func:`uhp_mjcf`): agrees with the analytic model in kinetic energy (1e-6),
projected mass matrix and gravity (1e-6), tendon lengths (< 0.1 mm, MuJoCo's helical wrap vs
eq 3) and spring forces (< 0.03 N·m), and a 1 s closed-loop trajectory (0.15 mm at P_Cn
over 85 mm of travel).

Cost: one 1 ms step of ``AssistEnv`` (CT + patient + RK4 + SEA loop + estimator) ≈ 25 µs
analytic, ≈ 80-130 µs with the MuJoCo backend, on one core of the (shared) dev machine.

Open in the paper (defaults *ours*): motor torque limit, slider range for d1, SEA loop
gains, sensor noise, healthy hand-force capacity.
"""

# The package by section (the names below are re-exported so that
# ``from rehab_envs.plants.uhp import X`` works for every X of the former single module):
# params (Table 1, plant_p), sea (eqs 1-18), pantograph (eqs 28-54), estimators (§3.1, §4.2),
# kernels (the ABI), energy (reference quantities), mjcf (the MuJoCo twin), plant (UHP).
from rehab_envs.plants.uhp.params import (CONTACT_FORCE_LIMIT_N,
                                          CONTACT_IMPEDANCE_LIMIT_N_PER_M, WORKSPACE_RADIUS_M,
                                          UHPParams, param_array, amplification, _P_IM, _P_BM,
                                          _P_FC, _P_BETA, _P_RP1, _P_RP2, _P_K, _P_L0,
                                          _P_TRAVEL, _P_L, _P_D1, _P_LCM, _P_MASS, _P_INER,
                                          _P_G, _P_TLIM, _P_WN, _P_ZETA, _P_DT, _P_SENC,
                                          _P_SPOT, _P_LOCKP, _P_LOCKM, _P_FCOMP, _P_LEN)
from rehab_envs.plants.uhp.sea import (sphere_z, spring_kinematics, tensions, passive_angles,
                                       transmission_point, spring_forces, _jtr)
from rehab_envs.plants.uhp.pantograph import (fourbar, theta_of_q, joint_space_model, gravity_q,
                                              _panto)
from rehab_envs.plants.uhp.estimators import (estimate_ptr, estimate_ftr, contact_point,
                                              sensors, _spring_n_grad)
from rehab_envs.plants.uhp.kernels import (observe, model, regressor, theta, sea_loop,
                                           limit_contact_force, actuate, motor_hold, deriv,
                                           human_jacobian, measure, _motor_friction,
                                           _implicit_friction)
from rehab_envs.plants.uhp.energy import (element_kinematics, kinetic_energy_elements,
                                          potential_energy)
from rehab_envs.plants.uhp.mjcf import uhp_mjcf, _tendon_rest_lengths
from rehab_envs.plants.uhp.plant import UHP
