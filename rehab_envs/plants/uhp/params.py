"""UHP parameters: Table 1 of mancisidor2017 as a frozen dataclass, §5's safety limits, and
the flat ``plant_p`` array the kernels read (see the package docstring)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rehab_envs.core.layout import Entry, Layout


# Safety limits stated in §5 (test 3): contact force within ±60 N, contact-point impedance
# below 400 N/m (400 N/m × 150 mm = 60 N). The env reports violations as safety events.
CONTACT_FORCE_LIMIT_N = 60.0
CONTACT_IMPEDANCE_LIMIT_N_PER_M = 400.0
WORKSPACE_RADIUS_M = 0.150      # ARM mode: disc of 150 mm radius at P_Cn (§5)


@dataclass(frozen=True)
class UHPParams:
    """Table 1 of mancisidor2017 (SI units; per-motor pairs are (m1, m2); springs (A, B, C, D))."""

    motor_inertia_kgm2: tuple[float, float] = (0.003615, 0.002742)        # I_m (N s²/rad)
    motor_viscous_nms_per_rad: tuple[float, float] = (1.02e-7, 5.27e-9)   # B_m
    motor_coulomb_nm: tuple[float, float] = (0.840395, 0.731213)          # F_c
    motor_tanh_beta_s_per_rad: tuple[float, float] = (4223.98, 4318.25)   # β (eq 19)
    r_p1_m: float = 0.047
    r_p2_m: float = 0.0325
    spring_preload_m: tuple[float, float, float, float] = (0.035, 0.032, 0.038, 0.031)  # l_0i
    spring_k_n_per_m: float = 4000.0
    spring_travel_m: float = 0.030                                        # §5: ±30 mm
    l1_m: float = 0.575
    l2_m: float = 0.15
    l3_m: float = 0.18
    l4_m: float = 0.46
    l5_m: float = 0.64
    l6_m: float = 0.202
    l7_m: float = 0.12
    l8_m: float = 0.268
    l9_m: float = 0.662
    l10_m: float = 0.268
    d1_m: float = 0.0                                                     # slider, locked
    d1_range_m: tuple[float, float] = (-0.10, 0.10)                       # *ours*
    l_cm_m: tuple[float, ...] = (0.17, 0.21, 0.101, 0.134, 0.331)         # l_CM_E1..E5
    mass_kg: tuple[float, ...] = (0.882, 1.25, 1.23, 1.55, 1.17)          # m_E1..E5
    inertia_kgm2: tuple[tuple[float, float, float], ...] = (
        (13.5e-3, 0.49e-3, 13.4e-3), (9.7e-3, 0.59e-3, 9.51e-3), (4.9e-3, 1.96e-3, 3.61e-3),
        (40e-3, 13.5e-3, 28e-3), (31e-3, 0.53e-3, 31e-3))
    gravity_m_per_s2: float = 9.81
    motor_torque_limit_nm: float = 12.0    # *ours*: holds 2 × 120 N at r_p1 plus friction
    sea_bandwidth_hz: float = 20.0         # *ours*: motor-angle loop natural frequency
    sea_damping_ratio: float = 1.0         # *ours*
    friction_compensation: float = 1.0     # fraction of eq 19's Coulomb model compensated
    dt_s: float = 0.001                    # control period (implicit friction step)
    encoder_noise_rad: float = 2e-4        # *ours* (σ of q_m)
    potentiometer_noise_m: float = 1e-4    # *ours* (σ of n_SA, n_SB)
    lock_pantograph: bool = False          # §5 test 2
    lock_motors: bool = False              # §5 test 3
    hand_capacity_n: float = 40.0          # *ours*

    def __post_init__(self):
        pos = dict(r_p1_m=self.r_p1_m, r_p2_m=self.r_p2_m, spring_k_n_per_m=self.spring_k_n_per_m,
                   spring_travel_m=self.spring_travel_m, l1_m=self.l1_m, l2_m=self.l2_m,
                   l3_m=self.l3_m, l4_m=self.l4_m, l6_m=self.l6_m, l7_m=self.l7_m,
                   l8_m=self.l8_m, l9_m=self.l9_m, l10_m=self.l10_m, dt_s=self.dt_s,
                   motor_torque_limit_nm=self.motor_torque_limit_nm,
                   sea_bandwidth_hz=self.sea_bandwidth_hz)
        for name, v in pos.items():
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"UHPParams.{name} must be finite and > 0, got {v}")
        for name, n_ in (("motor_inertia_kgm2", 2), ("motor_viscous_nms_per_rad", 2),
                         ("motor_coulomb_nm", 2), ("motor_tanh_beta_s_per_rad", 2),
                         ("spring_preload_m", 4)):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (n_,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"UHPParams.{name} needs {n_} finite values >= 0, got "
                                 f"{getattr(self, name)}")
        lo, hi = self.d1_range_m
        if not (lo <= self.d1_m <= hi):
            raise ValueError(f"UHPParams.d1_m must be within the slider range {self.d1_range_m} m, "
                             f"got {self.d1_m}")
        if len(self.l_cm_m) != 5 or len(self.mass_kg) != 5 or len(self.inertia_kgm2) != 5:
            raise ValueError("UHPParams: l_cm_m, mass_kg, inertia_kgm2 need 5 elements (E1..E5)")
        if any(m < 0 for m in self.mass_kg) or any(i < 0 for t in self.inertia_kgm2 for i in t):
            raise ValueError("UHPParams: masses and inertias must be >= 0")
        if any(v < 0 for v in self.motor_inertia_kgm2) or min(self.motor_inertia_kgm2) <= 0:
            raise ValueError(f"UHPParams.motor_inertia_kgm2 must be > 0, got {self.motor_inertia_kgm2}")
        if not (0.0 <= self.friction_compensation <= 1.5):
            raise ValueError("UHPParams.friction_compensation must be in [0, 1.5], "
                             f"got {self.friction_compensation}")
        if self.encoder_noise_rad < 0 or self.potentiometer_noise_m < 0:
            raise ValueError("UHPParams: sensor noise σ must be >= 0")
        if abs(self.l5_m - (self.l3_m + self.l4_m)) > 1e-9:
            # eq 29's two printed forms agree only if l5 = l3 + l4 (Table 1: 0.64 = 0.18 + 0.46)
            raise ValueError(f"UHPParams: eq 29 needs l5 = l3 + l4, got l5={self.l5_m}, "
                             f"l3 + l4={self.l3_m + self.l4_m}")

    @property
    def amplification(self) -> float:
        """k_a = (l4 + d1 + l7)/l3 of eq 29: P_Cn(x, y) = −k_a P_Tr(x, y)."""
        return (self.l4_m + self.d1_m + self.l7_m) / self.l3_m


# ---- parameter array layout (one declaration, core/layout.py) ---------------------------
UHP_PARAMS = Layout((
    Entry("motor_inertia", 2, "kg·m²", "I_m (m1, m2)"),
    Entry("motor_viscous", 2, "N·m·s/rad", "B_m"),
    Entry("motor_coulomb", 2, "N·m", "F_c"),
    Entry("motor_tanh_beta", 2, "s/rad", "β of eq 19"),
    Entry("r_p1", 1, "m"),
    Entry("r_p2", 1, "m"),
    Entry("spring_k", 1, "N/m"),
    Entry("spring_preload", 4, "m", "l_0i (A, B, C, D)"),
    Entry("spring_travel", 1, "m"),
    Entry("lengths", 10, "m", "l1 … l10"),
    Entry("d1", 1, "m", "slider"),
    Entry("l_cm", 5, "m", "E1 … E5"),
    Entry("mass", 5, "kg", "E1 … E5 (× mass_scale)"),
    Entry("inertia", 15, "kg·m²", "principal moments of E1 … E5 (× mass_scale)"),
    Entry("gravity", 1, "m/s²"),
    Entry("motor_torque_limit", 1, "N·m"),
    Entry("sea_wn", 1, "rad/s", "2π × sea_bandwidth_hz"),
    Entry("sea_zeta", 1, "1"),
    Entry("dt", 1, "s", "control period of the implicit friction step"),
    Entry("encoder_noise", 1, "rad"),
    Entry("potentiometer_noise", 1, "m"),
    Entry("lock_pantograph", 1, "0/1"),
    Entry("lock_motors", 1, "0/1"),
    Entry("friction_compensation", 1, "1"),
))
_o = UHP_PARAMS.offset
# module-level ints: numba freezes them as constants in the kernels
_P_IM, _P_BM, _P_FC, _P_BETA = (_o("motor_inertia"), _o("motor_viscous"), _o("motor_coulomb"),
                                _o("motor_tanh_beta"))
_P_RP1, _P_RP2, _P_K, _P_L0, _P_TRAVEL = (_o("r_p1"), _o("r_p2"), _o("spring_k"),
                                          _o("spring_preload"), _o("spring_travel"))
_P_L = _o("lengths")            # l1..l10
_P_D1 = _o("d1")
_P_LCM, _P_MASS, _P_INER = _o("l_cm"), _o("mass"), _o("inertia")
_P_G, _P_TLIM, _P_WN, _P_ZETA, _P_DT = (_o("gravity"), _o("motor_torque_limit"), _o("sea_wn"),
                                        _o("sea_zeta"), _o("dt"))
_P_SENC, _P_SPOT, _P_LOCKP, _P_LOCKM, _P_FCOMP = (_o("encoder_noise"), _o("potentiometer_noise"),
                                                  _o("lock_pantograph"), _o("lock_motors"),
                                                  _o("friction_compensation"))
_P_LEN = UHP_PARAMS.size
del _o


def param_array(p: UHPParams, mass_scale: float = 1.0) -> np.ndarray:
    """``plant_p`` (or ``model_p`` with the element masses and inertias × ``mass_scale``)."""
    return UHP_PARAMS.pack(dict(
        motor_inertia=p.motor_inertia_kgm2, motor_viscous=p.motor_viscous_nms_per_rad,
        motor_coulomb=p.motor_coulomb_nm, motor_tanh_beta=p.motor_tanh_beta_s_per_rad,
        r_p1=p.r_p1_m, r_p2=p.r_p2_m, spring_k=p.spring_k_n_per_m,
        spring_preload=p.spring_preload_m, spring_travel=p.spring_travel_m,
        lengths=(p.l1_m, p.l2_m, p.l3_m, p.l4_m, p.l5_m, p.l6_m, p.l7_m, p.l8_m, p.l9_m,
                 p.l10_m),
        d1=p.d1_m, l_cm=p.l_cm_m, mass=np.asarray(p.mass_kg) * mass_scale,
        inertia=np.asarray(p.inertia_kgm2).ravel() * mass_scale, gravity=p.gravity_m_per_s2,
        motor_torque_limit=p.motor_torque_limit_nm, sea_wn=2.0 * np.pi * p.sea_bandwidth_hz,
        sea_zeta=p.sea_damping_ratio, dt=p.dt_s, encoder_noise=p.encoder_noise_rad,
        potentiometer_noise=p.potentiometer_noise_m,
        lock_pantograph=1.0 if p.lock_pantograph else 0.0,
        lock_motors=1.0 if p.lock_motors else 0.0,
        friction_compensation=p.friction_compensation))


@njit(cache=True)
def _L(p, i):
    """l_i of Table 1 (1-based)."""
    return p[_P_L + i - 1]


@njit(cache=True)
def amplification(p):
    return (_L(p, 4) + p[_P_D1] + _L(p, 7)) / _L(p, 3)
