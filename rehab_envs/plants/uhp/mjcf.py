"""MJCF of the SEA-driven pantograph, generated from :class:`UHPParams` (the MuJoCo twin)."""
from __future__ import annotations

import numpy as np

from rehab_envs.plants.uhp.params import param_array, UHPParams
from rehab_envs.plants.uhp.pantograph import fourbar


# ---- MJCF --------------------------------------------------------------------------------
# Each cable leaves its pulley almost at the top, at an exit site δ beyond and ε below the
# top tangent, so MuJoCo's wrapped arc is the eq-3 wrap r θ and little else (MuJoCo spreads
# the out-of-plane offset over the whole wrapped span; a short span keeps that second-order
# difference to eq 3's straight-run model below 0.1 mm). The sliders move along the cable.
_EXIT_DX_M = 0.001
_EXIT_DZ_M = 5e-6
_SLIDER_RUN_M = 0.10      # exit site -> slider (upper cables)
_LOW_Z_M = -0.35          # return run of the lower cables
_RETURN_X_M = 0.25        # where the return run comes back up behind the slider
_BOT_OFF_M = 0.02         # slider's far-side site


def _exit_wrap(r: float) -> float:
    """Arc angle from the pulley top to the exit site's tangent point plus that tangent length
    divided by r (so that r * value is the extra rest length)."""
    xi, Z = _EXIT_DX_M, r - _EXIT_DZ_M
    rho = np.hypot(xi, Z)
    th = np.arctan2(xi, Z) - np.arccos(r / rho)
    return th + np.sqrt(rho ** 2 - r ** 2) / r


def _tendon_rest_lengths(pp: UHPParams) -> list[float]:
    """Lengths of the four MJCF spatial tendons at P_Tr = 0, q_m = 0 (A, B, C, D)."""
    r1, r2, l1, l2 = pp.r_p1_m, pp.r_p2_m, pp.l1_m, pp.l2_m
    up = l1 + r1 * _exit_wrap(r1) + _SLIDER_RUN_M
    low = (l2 + r2 * _exit_wrap(r2) + (_LOW_Z_M + _EXIT_DZ_M) * -1.0
           + (l2 + l1 + 2 * _EXIT_DX_M + _RETURN_X_M) + (-_EXIT_DZ_M - _LOW_Z_M)
           + (_RETURN_X_M - _SLIDER_RUN_M - _BOT_OFF_M))


    return [up, up, low, low]


_CYL = 'type="cylinder" contype="0" conaffinity="0" rgba="0.5 0.5 0.5 1"'
_TINY = 1e-7   # MuJoCo needs positive masses and inertias; massless links get this


def _inertial(pos, mass, diag) -> str:
    d = [max(v, _TINY) for v in diag]
    return (f'<inertial pos="{pos[0]:.9g} {pos[1]:.9g} {pos[2]:.9g}" mass="{max(mass, _TINY):.9g}" '
            f'diaginertia="{d[0]:.9g} {d[1]:.9g} {d[2]:.9g}"/>')


def _qx(angle) -> str:
    """Quaternion of a rotation by ``angle`` about x."""
    return f'{np.cos(angle / 2):.12g} {np.sin(angle / 2):.12g} 0 0'


def _pulleys_and_sites(pp: UHPParams) -> str:
    """The four fixed pulley cylinders, their side sites and the cables' routing sites."""
    r1, r2, l1, l2 = pp.r_p1_m, pp.r_p2_m, pp.l1_m, pp.l2_m
    dx, dz = _EXIT_DX_M, _EXIT_DZ_M
    return f"""    <geom name="p1x" {_CYL} size="{r1} 0.01" pos="{-l1} 0 {-r1}" zaxis="0 1 0"/>
    <geom name="p2x" {_CYL} size="{r2} 0.01" pos="{l2} 0 {-r2}" zaxis="0 1 0"/>
    <geom name="p1y" {_CYL} size="{r1} 0.01" pos="0 {l1} {-r1}" zaxis="1 0 0"/>
    <geom name="p2y" {_CYL} size="{r2} 0.01" pos="0 {-l2} {-r2}" zaxis="1 0 0"/>
    <site name="p1x_side" pos="{-l1} 0 {r1}"/>
    <site name="p2x_side" pos="{l2} 0 {r2}"/>
    <site name="p1y_side" pos="0 {l1} {r1}"/>
    <site name="p2y_side" pos="0 {-l2} {r2}"/>
    <site name="a_exit" pos="{-l1 - dx} 0 {-dz}"/>
    <site name="b_exit" pos="0 {l1 + dx} {-dz}"/>
    <site name="c_exit" pos="{l2 + dx} 0 {-dz}"/>
    <site name="c_low" pos="{l2 + dx} 0 {_LOW_Z_M}"/>
    <site name="c_corner" pos="{-l1 - dx - _RETURN_X_M} 0 {_LOW_Z_M}"/>
    <site name="c_up" pos="{-l1 - dx - _RETURN_X_M} 0 {-dz}"/>
    <site name="d_exit" pos="0 {-l2 - dx} {-dz}"/>
    <site name="d_low" pos="0 {-l2 - dx} {_LOW_Z_M}"/>
    <site name="d_corner" pos="0 {l1 + dx + _RETURN_X_M} {_LOW_Z_M}"/>
    <site name="d_up" pos="0 {l1 + dx + _RETURN_X_M} {-dz}"/>"""


def _pantograph_bodies(pp: UHPParams) -> str:
    """The actuated bar (E1-E3 rigid, with E4 on a hinge) and the parallel bar E5."""
    l3 = pp.l3_m
    phi2_0, phi3_0 = fourbar(0.0, param_array(pp))[:2]
    LG = pp.l4_m + pp.d1_m + pp.l6_m
    lc, m, I = pp.l_cm_m, pp.mass_kg, pp.inertia_kgm2
    tiny = _TINY
    bar_c = (-(l3 - lc[0]), pp.l4_m + pp.d1_m - lc[1], pp.l4_m + pp.d1_m + lc[2])
    bar_parts = "".join(
        f'<body name="E{k + 1}">{_inertial((0, 0, bar_c[k]), m[k], (I[k][0], I[k][2], I[k][1]))}</body>'
        for k in range(3))
    return f"""    <body name="gimbal" pos="0 0 {l3}">
      <joint name="alpha" type="hinge" axis="0 1 0"/>
      {_inertial((0, 0, 0), tiny, (tiny, tiny, tiny))}
      <body name="bar">
        <joint name="phi1" type="hinge" axis="1 0 0"/>
        {_inertial((0, 0, 0), tiny, (tiny, tiny, tiny))}
        <geom type="capsule" fromto="0 0 {-l3} 0 0 {LG}" size="0.01" contype="0" conaffinity="0"/>
        <site name="tr" pos="0 0 {-l3}"/>
        <site name="cn" pos="0 0 {pp.l4_m + pp.d1_m + pp.l7_m}"/>
        {bar_parts}
        <body name="E4" pos="0 0 {LG}" quat="{_qx(phi3_0)}">
          <joint name="phi4" type="hinge" axis="1 0 0"/>
          {_inertial((0, pp.l8_m - lc[3], 0), m[3], I[3])}
          <geom type="capsule" fromto="0 0 0 0 {pp.l8_m} 0" size="0.01" contype="0" conaffinity="0"/>
          <site name="h4" pos="0 {pp.l8_m} 0"/>
        </body>
      </body>
    </body>
    <body name="gimbal5" pos="0 {pp.l10_m} {l3}">
      <joint name="alpha5" type="hinge" axis="0 1 0"/>
      {_inertial((0, 0, 0), tiny, (tiny, tiny, tiny))}
      <body name="E5" quat="{_qx(phi2_0)}">
        <joint name="phi2" type="hinge" axis="1 0 0"/>
        {_inertial((0, 0, lc[4]), m[4], (I[4][0], I[4][2], I[4][1]))}
        <geom type="capsule" fromto="0 0 0 0 0 {pp.l9_m}" size="0.01" contype="0" conaffinity="0"/>
        <site name="h5" pos="0 0 {pp.l9_m}"/>
      </body>
    </body>"""


def _sliders(pp: UHPParams) -> str:
    """The motors as equivalent slide joints s_j = r_p1 q_mj (see :func:`uhp_mjcf`)."""
    r1, l1 = pp.r_p1_m, pp.l1_m
    dx, dz = _EXIT_DX_M, _EXIT_DZ_M
    tiny = _TINY
    slider_mass = tiny
    return f"""    <body name="slider1" pos="{-l1 - dx - _SLIDER_RUN_M} 0 {-dz}">
      <joint name="slider1" type="slide" axis="-1 0 0" armature="{pp.motor_inertia_kgm2[0] / r1**2:.9g}"
             damping="{pp.motor_viscous_nms_per_rad[0] / r1**2:.9g}"/>
      {_inertial((0, 0, 0), slider_mass, (tiny, tiny, tiny))}
      <site name="s1_top" pos="0 0 0"/>
      <site name="s1_bot" pos="{-_BOT_OFF_M} 0 0"/>
    </body>
    <body name="slider2" pos="0 {l1 + dx + _SLIDER_RUN_M} {-dz}">
      <joint name="slider2" type="slide" axis="0 1 0" armature="{pp.motor_inertia_kgm2[1] / r1**2:.9g}"
             damping="{pp.motor_viscous_nms_per_rad[1] / r1**2:.9g}"/>
      {_inertial((0, 0, 0), slider_mass, (tiny, tiny, tiny))}
      <site name="s2_top" pos="0 0 0"/>
      <site name="s2_bot" pos="0 {_BOT_OFF_M} 0"/>
    </body>"""


def _spring_tendons(pp: UHPParams) -> str:
    """The four cables as spatial tendons with the pretensioned springs' dead-band."""
    rest = _tendon_rest_lengths(pp)
    k = pp.spring_k_n_per_m
    names = ("A", "B", "C", "D")
    paths = (
        '<site site="tr"/><geom geom="p1x" sidesite="p1x_side"/><site site="a_exit"/><site site="s1_top"/>',
        '<site site="tr"/><geom geom="p1y" sidesite="p1y_side"/><site site="b_exit"/><site site="s2_top"/>',
        '<site site="tr"/><geom geom="p2x" sidesite="p2x_side"/><site site="c_exit"/><site site="c_low"/>'
        '<site site="c_corner"/><site site="c_up"/><site site="s1_bot"/>',
        '<site site="tr"/><geom geom="p2y" sidesite="p2y_side"/><site site="d_exit"/><site site="d_low"/>'
        '<site site="d_corner"/><site site="d_up"/><site site="s2_bot"/>',
    )
    return "".join(f'<spatial name="S{names[i]}" stiffness="{k:.9g}" '
                   f'springlength="0 {rest[i] - pp.spring_preload_m[i]:.12g}" width="0.003">'
                   f'{paths[i]}</spatial>' for i in range(4))


def uhp_mjcf(pp: UHPParams, timestep_s: float = 0.0005) -> str:
    """MJCF of the SEA-driven pantograph generated from ``pp``.

    - Pantograph: universal joints (hinge y = α, then hinge x = φ) at P_E for the actuated bar
      (E1-E3 rigid) and at P_I for the parallel bar E5; the transverse bar E4 hangs from P_G
      on a hinge; ``equality/connect`` closes the four-bar at P_H. Gravity acts along −z.
    - SEA: each motor is an equivalent slide joint s_j = r_p1 q_mj (armature I_m/r_p1²,
      damping B_m/r_p1², actuator gear 1/r_p1 so ``ctrl`` is the motor torque). Each cable is
      a spatial tendon from P_Tr over its (fixed) pulley cylinder to the slider (upper springs
      from above, lower ones via the return run from below), with stiffness k and a
      dead-band ``springlength = [0, L_rest − l_0i]``: the pretensioned spring pulls, a slack
      cable carries no force. MuJoCo wraps the out-of-plane offset as a helix over the whole
      wrapped span while eq 3 puts it in the straight run; with the exit sites just past the
      pulley tops this second-order difference stays below 0.1 mm (tested).
    - Friction: applied by the backend from ``u[2:4]`` (the same implicit Coulomb torque as the
      analytic model).
    """
    r1, l3 = pp.r_p1_m, pp.l3_m
    lim = pp.motor_torque_limit_nm
    return f"""<mujoco model="uhp_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep_s}" gravity="0 0 {-pp.gravity_m_per_s2}" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <camera name="top" pos="0 0 {l3 + pp.l4_m + pp.l7_m + 1.2}" xyaxes="1 0 0 0 1 0"/>
    <camera name="side" pos="1.6 -1.6 0.6" xyaxes="1 1 0 -0.2 0.2 1"/>
{_pulleys_and_sites(pp)}
{_pantograph_bodies(pp)}
{_sliders(pp)}
  </worldbody>
  <tendon>
    {_spring_tendons(pp)}
  </tendon>
  <equality>
    <connect site1="h4" site2="h5" solref="0.001 1" solimp="0.9999 0.9999 0.0001"/>
  </equality>
  <actuator>
    <motor name="m1" joint="slider1" gear="{1.0 / r1:.12g}" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
    <motor name="m2" joint="slider2" gear="{1.0 / r1:.12g}" ctrllimited="true" ctrlrange="{-lim} {lim}"/>
  </actuator>
</mujoco>
"""
