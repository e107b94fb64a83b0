"""Gain-switching assist-as-needed controller (Chen et al., chen §III-D–F, §IV).

Works in interaction coordinates of any dimension m (the 4 joints of NTUH-ARM, the 2-D
hand of the five-bar, the 3-D end effector of the RRR), through ``model(s, model_p)``.

1. Gravity compensation of the measured human force: ``τ_hs = f_meas + G`` when the plant
   declares ``measured_force_includes_gravity`` (NTUH-ARM: its F/T sensors carry the arm's
   weight), else ``τ_hs = f_meas``.
2. Reference (admittance) model, eqs 10, 21 (the "ideal motion" θ_h*):
   ``θ̈* = (I − K_s) D⁻¹ [K_g τ_hs − C ẋ − B_ref ẋ] + K_s M_a⁻¹ τ_a`` evaluated at the
   actual (x, ẋ) as printed, with V_h = C ẋ and F_h = B_ref ẋ (viscous part of the plant's
   friction when it exposes ``viscous_friction``). D is the controller's model: on NTUH-ARM
   by default the arm plus the robot's reflected inertia (``model_param_array(
   robot_reflected=False)`` gives the paper's M_h alone). θ*, θ̇* are integrated by forward
   Euler (§III-F, "Euler integration") and start at the measured state.
3. AAN torque, eq 19: ``τ_a = M_a [θ̈_d + (θ_d − θ*) + 2(θ̇_d − θ̇*)]`` (M_a diagonal,
   positive, eq 22; it cancels in eq 21 and only scales the reported τ_a). With K_s = I the
   reference obeys ``ë₁ + 2ė₁ + e₁ = 0`` (e₁ = θ_d − θ*), the Lyapunov argument of
   eqs 26–30: ``V_a = ½|e₁ + e₂|²`` has ``V̇_a = −2 V_a`` (tested on simulated runs).
4. Switching, eq 24: ``k_si = 1 if θ̇_hi (θ_di − θ_hi) > 0 else 0`` — assist only while
   the patient moves toward the trajectory point he lags behind (θ_h, θ̇_h measured). So k_s
   is 0 whenever the patient is at or ahead of the trajectory in his direction of motion.
   A standing patient (θ̇_h = 0) gets no assistance under the printed law, and a relaxed
   one is assisted or not depending on the sign of round-off-level velocities (tested:
   the printed law is fragile for a motionless patient); the variant ``switch="desired"``
   uses θ̇_d in place of θ̇_h (lagging in the *trajectory's* direction).
   The continuous alternative multiplies by an assist weight w ∈ [0, 1]:
   ``K_s = w · diag(k_si)`` (``switch="off"``: ``K_s = w I``, the weight in place of the
   binary switch).
5. Robot tracking of θ*, eqs 32–35, in interaction coordinates:
   ``F = D (θ̈* + u) + C ẋ + G − τ_hs``, ``u = λ e_r2 + ρ sgn(λ e_r1 + e_r2)``,
   ``e_r1 = θ* − x, e_r2 = θ̇* − ẋ``. The paper's law has λ = 1 s⁻¹ (it adds an angle and
   a rate). Eq 32's ``−τ_int`` is the measured interaction torque; on the combined
   arm+robot model it becomes ``−τ_hs`` (the arm's own dynamics are in D, C, G), so that
   ``ẍ = θ̈* + u − ξ`` with ``ξ = D⁻¹ τ_dis`` (eq 34: friction, model and sensor errors).
   With ρ > |ξ| the surface s = λe_r1 + e_r2 is reached in finite time (eqs 36–38). The
   discontinuous sign chatters at a sampled 1 kHz loop (|Δu| = 2ρ between steps); the
   default boundary layer replaces sgn(s) by sat(s/φ) (``phi`` > 0), which keeps |s| ≤ φ
   once |ξ| < ρ and removes the chattering (compared in the tests); ``phi = 0`` is the pure
   sign law.

Coupling in eq 21. As printed, coordinate i takes the i-th component of the *free-arm*
acceleration ``D⁻¹[…]`` even while other coordinates are assisted; the free arm's inertial
coupling then turns the assisted joints' friction/Coriolis terms into spurious
accelerations of the unassisted ones (with a relaxed patient the shoulder reference drifts
by tenths of a radian while the elbow is assisted — tested). ``coupling="consistent"``
instead solves, row by row, ``(1 − k_si)(D θ̈* − [K_g τ_hs − Cẋ − B ẋ])_i +
k_si(θ̈*_i − τ_ai/m_ai) = 0``: the unassisted joints move as the free arm would *given*
the assisted joints' accelerations (an exact partition for binary k_s; the matrix
``(I − K_s)D + K_s`` is nonsingular for D ≻ 0). Default: the paper's form.

Modes (Table III) as presets of ``assist = [K_g (m), w]`` plus the switch setting:
``passive`` K_g = 0, K_s = I; ``active`` K_g = I, K_s = 0; ``assistive`` (amplification)
K_g = 1.3 on the first two coordinates (the paper's k_sh = k_sv = 1.3), K_s = 0;
``aan`` K_g = I, K_s by eq 24.

Defaults *ours* (the paper gives no ρ, M_a): ρ = 50 rad/s² (m/s² on Cartesian plants: 5),
φ = 0.1 rad/s (0.01 m/s), M_a = I. Policy action ranges: K_g ∈ ``kg_range`` (default
[0, 3]), w ∈ [0, 1].

Options for the environments (*ours*; the defaults are the paper's):
``shared_gain=True`` makes the action ``[K_g, w]``: one amplification for every coordinate
(a 2-D action whatever the plant, "how much amplification, how much assist"), identical to
the per-coordinate action with equal gains. ``assist_bandwidth_per_s`` ω_a generalises eq
19's unit gains to ``τ_a = M_a [θ̈_d + ω_a² (θ_d − θ*) + 2 ω_a (θ̇_d − θ̇*)]`` (paper ω_a =
1 s⁻¹; the reference then obeys ``ë₁ + 2ω_a ė₁ + ω_a² e₁ = 0`` and ``V_a = ½|ω_a e₁ + e₂|²``
has ``V̇_a = −2 ω_a V_a``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Assistance, Controller
from rehab_envs.core.layout import Entry, Layout, affine_index, affine_size, names_of
from rehab_envs.core.linalg import solve_into

SWITCH_CODES = {"paper": 0.0, "desired": 1.0, "off": 2.0}
MODES = ("passive", "active", "assistive", "aan", "continuous")

# ---- ctrl_p, mem and diag (declared once, core/layout.py; m = interaction dimension) ------
AAN_PARAMS = (
    Entry("m", 1, "1", "interaction dimension"),
    Entry("lam", 1, "1/s", "λ of the tracking law (eqs 32-35)"),
    Entry("switch", 1, "code", "switch law: SWITCH_CODES (0 paper eq 24, 1 desired, 2 off)"),
    Entry("gravity_compensation", 1, "0/1", "τ_hs = f_meas + G (the sensors carry the weight)"),
    Entry("m_a", "m", "kg or kg·m²", "M_a, diagonal (eq 22)"),
    Entry("rho", "m", "coord/s²", "ρ of the sliding term"),
    Entry("phi", "m", "coord/s", "φ boundary layer (0: pure sign law)"),
    Entry("b_ref", "m", "force/(coord/s)", "B_ref, viscous term of the reference model"),
    Entry("coupling", 1, "0/1", "1: consistent coupling in eq 21"),
    Entry("shared_gain", 1, "0/1", "one K_g for every coordinate"),
    Entry("omega_a", 1, "1/s", "ω_a of the assist law (eq 19)"),
)
AAN_MEM = (Entry("theta_ref", "m", "coord", "θ*"), Entry("theta_ref_dot", "m", "coord/s", "θ̇*"))
AAN_DIAG = (Entry("k_s", "m"), Entry("theta_ref", "m"), Entry("theta_ref_dot", "m"),
            Entry("tau_a", "m"), Entry("s_r", "m"), Entry("V_a", 1), Entry("V_r", 1))
# entry e starts at _O.e + _OM.e·m (namedtuples of ints, frozen by numba)
_O, _OM = affine_index(AAN_PARAMS, "m", "AANParams")
_MO, _MOM = affine_index(AAN_MEM, "m", "AANMem")
_DO, _DOM = affine_index(AAN_DIAG, "m", "AANDiag")
_N_DIAG, _N_DIAG_M = affine_size(AAN_DIAG, "m")          # diag has 2 + 5m values


@njit(cache=True)
def aan_control(t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt, F=None, diag=None):
    """Eqs 10, 19, 21, 24, 32–35. ``assist = [K_g (m), w]``, or ``[K_g, w]`` with one K_g
    for every coordinate when the shared-gain flag is set; ``mem = [θ* (m), θ̇* (m)]``; m ≤ 4.

    (x, ẋ, D, C, G) is the controller's model at the current state (the loop evaluates
    ``model(s, model_p)``); Y is unused (no regressor).
    diag = [k_s (m), θ* (m), θ̇* (m), τ_a (m), s_r (m), V_a, V_r].
    """
    m = x.shape[0]
    if F is None:
        F = np.empty(m)
    if diag is None:
        diag = np.empty(_N_DIAG + _N_DIAG_M * m)
    lam = ctrl_p[_O.lam]
    switch = ctrl_p[_O.switch]
    gc = ctrl_p[_O.gravity_compensation]
    o_ma, o_rho = _O.m_a + _OM.m_a * m, _O.rho + _OM.rho * m
    o_phi, o_b = _O.phi + _OM.phi * m, _O.b_ref + _OM.b_ref * m
    shared = ctrl_p[_O.shared_gain + _OM.shared_gain * m] > 0.5
    om = ctrl_p[_O.omega_a + _OM.omega_a * m]
    o_th, o_thd = _MO.theta_ref + _MOM.theta_ref * m, _MO.theta_ref_dot + _MOM.theta_ref_dot * m
    o_ks, o_dth = _DO.k_s + _DOM.k_s * m, _DO.theta_ref + _DOM.theta_ref * m
    o_dthd, o_ta = _DO.theta_ref_dot + _DOM.theta_ref_dot * m, _DO.tau_a + _DOM.tau_a * m
    o_sr = _DO.s_r + _DOM.s_r * m
    kw = 1 if shared else m                               # index of w in assist
    w = assist[kw] if assist.shape[0] > kw else 1.0
    # k_s and τ_a live in their diag blocks; F holds eq 10's right-hand side, then θ̈*, then
    # the commanded acceleration, then the force (nothing is allocated but the consistent
    # coupling's matrix)
    va = 0.0
    for i in range(m):
        th_d, thd_d, thdd_d = des[i], des[m + i], des[2 * m + i]
        e1 = th_d - mem[o_th + i]
        e2 = thd_d - mem[o_thd + i]
        va += 0.5 * (om * e1 + e2) * (om * e1 + e2)
        diag[o_ta + i] = ctrl_p[o_ma + i] * (thdd_d + om * om * e1 + 2.0 * om * e2)   # eq 19
        if switch < 0.5:                                      # eq 24 as printed
            on = 1.0 if xd[i] * (th_d - x[i]) > 0.0 else 0.0
        elif switch < 1.5:                                    # lag along θ̇_d
            on = 1.0 if thd_d * (th_d - x[i]) > 0.0 else 0.0
        else:
            on = 1.0
        diag[o_ks + i] = w * on
    for i in range(m):
        cx = 0.0
        for j in range(m):
            cx += C[i, j] * xd[j]
        kg = assist[0] if shared else assist[i]
        F[i] = kg * (f_meas[i] + gc * G[i]) - cx - ctrl_p[o_b + i] * xd[i]
    if ctrl_p[_O.coupling + _OM.coupling * m] < 0.5:
        solve_into(D, F, F, False)                         # eq 10
        for i in range(m):                                 # eq 21 as printed
            ks = diag[o_ks + i]
            F[i] = (1.0 - ks) * F[i] + ks * diag[o_ta + i] / ctrl_p[o_ma + i]
    else:
        # consistent coupling: row i blends the free-arm equation (D θ̈* = rhs)_i and the
        # assist equation θ̈*_i = τ_ai/m_ai with weight k_si (exact partition for k_s ∈ {0,1})
        A = np.empty((m, m))
        for i in range(m):
            ks = diag[o_ks + i]
            for j in range(m):
                A[i, j] = (1.0 - ks) * D[i, j]
            A[i, i] += ks
            F[i] = (1.0 - ks) * F[i] + ks * diag[o_ta + i] / ctrl_p[o_ma + i]
        solve_into(A, F, F, True)
    # robot tracking of the reference (eqs 32-35), and forward Euler of the reference
    # (θ* with the old θ̇*)
    vr = 0.0
    for i in range(m):
        er1 = mem[o_th + i] - x[i]
        er2 = mem[o_thd + i] - xd[i]
        si = lam * er1 + er2
        diag[o_sr + i] = si
        vr += 0.5 * si * si
        phi = ctrl_p[o_phi + i]
        if phi > 0.0:
            sw = min(max(si / phi, -1.0), 1.0)
        else:
            sw = 1.0 if si > 0.0 else (-1.0 if si < 0.0 else 0.0)
        acc_ref = F[i]
        diag[o_dth + i] = mem[o_th + i]
        diag[o_dthd + i] = mem[o_thd + i]
        mem[o_th + i] += dt * mem[o_thd + i]
        mem[o_thd + i] += dt * acc_ref
        F[i] = acc_ref + lam * er2 + ctrl_p[o_rho + i] * sw
    a_cmd = (F[0], F[1] if m > 1 else 0.0, F[2] if m > 2 else 0.0, F[3] if m > 3 else 0.0)
    for i in range(m):
        acc = 0.0
        cx = 0.0
        for j in range(m):
            acc += D[i, j] * a_cmd[j]
            cx += C[i, j] * xd[j]
        F[i] = acc + (cx + G[i] - (f_meas[i] + gc * G[i]))
    diag[_DO.V_a + _DOM.V_a * m] = va
    diag[_DO.V_r + _DOM.V_r * m] = vr
    return F, diag


def mode_preset(mode: str, m: int) -> tuple[np.ndarray, str]:
    """``(assist, switch)`` of a Table III mode for dimension m."""
    if mode == "passive":
        return np.concatenate([np.zeros(m), [1.0]]), "off"
    if mode == "active":
        return np.concatenate([np.ones(m), [0.0]]), "off"
    if mode == "assistive":
        kg = np.ones(m)
        kg[:min(2, m)] = 1.3          # §V-B: k_sh = k_sv = 1.3
        return np.concatenate([kg, [0.0]]), "off"
    if mode == "aan":
        return np.concatenate([np.ones(m), [1.0]]), "paper"
    if mode == "continuous":
        return np.concatenate([np.ones(m), [0.5]]), "off"
    raise ValueError(f"AANController: unknown mode {mode!r}; allowed: {list(MODES)}")


class AANController(Controller):
    """Chen et al.'s gain-switching AAN controller behind the Controller API.

    ``assist = [K_g per coordinate, assist weight w]``; ``mode`` picks the Table III preset
    that becomes ``assist_default`` (and the switch law unless ``switch`` is given).
    """

    name = "aan"
    control = staticmethod(aan_control)

    def __init__(self, mode: str = "aan", switch: str | None = None, lam_per_s: float = 1.0,
                 rho: float | list | None = None, phi: float | list | None = None,
                 m_a: float | list = 1.0, ref_viscous: float | list | None = None,
                 kg_range: tuple[float, float] = (0.0, 3.0), dim: int | None = None,
                 coupling: str = "paper", shared_gain: bool = False,
                 assist_bandwidth_per_s: float = 1.0):
        if mode not in MODES:
            raise ValueError(f"AANController: unknown mode {mode!r}; allowed: {list(MODES)}")
        if switch is not None and switch not in SWITCH_CODES:
            raise ValueError(f"AANController: switch must be one of {list(SWITCH_CODES)}, "
                             f"got {switch!r}")
        if coupling not in ("paper", "consistent"):
            raise ValueError(f"AANController: coupling must be 'paper' or 'consistent', got "
                             f"{coupling!r}")
        self.coupling = coupling
        self.shared_gain = bool(shared_gain)
        if not (np.isfinite(assist_bandwidth_per_s) and assist_bandwidth_per_s > 0):
            raise ValueError(f"AANController: assist_bandwidth_per_s must be > 0, got "
                             f"{assist_bandwidth_per_s}")
        self.omega_a = float(assist_bandwidth_per_s)
        if not (np.isfinite(lam_per_s) and lam_per_s > 0):
            raise ValueError(f"AANController: lam_per_s must be > 0, got {lam_per_s}")
        lo, hi = kg_range
        if not (0.0 <= lo < hi and np.isfinite(hi)):
            raise ValueError(f"AANController: kg_range must satisfy 0 <= low < high, got {kg_range}")
        for name, v, pos in (("rho", rho, False), ("phi", phi, False), ("m_a", m_a, True),
                             ("ref_viscous", ref_viscous, False)):
            if v is None:
                continue
            a = np.asarray(v, float)
            if not np.all(np.isfinite(a)) or np.any(a < 0) or (pos and np.any(a <= 0)):
                raise ValueError(f"AANController: {name} must be finite and "
                                 f"{'> 0' if pos else '>= 0'}, got {v}")
        self.mode = mode
        self.switch = switch
        self.lam = float(lam_per_s)
        self.rho, self.phi, self.m_a, self.ref_viscous = rho, phi, m_a, ref_viscous
        self.kg_range = (float(lo), float(hi))
        if shared_gain:
            kg = mode_preset(mode, 4)[0][:-1]
            if not np.all(kg == kg[0]):
                raise ValueError(f"AANController: mode {mode!r} has per-coordinate K_g "
                                 f"{kg.tolist()}; shared_gain=True needs one K_g")
        for kg in np.unique(mode_preset(mode, 4)[0][:-1]):
            if not (lo <= kg <= hi):
                raise ValueError(f"AANController: mode {mode!r} sets K_g = {kg:g}, outside "
                                 f"kg_range {kg_range}")
        self.dim = None
        if dim is not None:
            if int(dim) != dim or dim < 1:
                raise ValueError(f"AANController: dim must be a positive integer, got {dim}")
            self.dim = int(dim)

    # -- the Controller API's plant-dependent parts (the dimension m) --
    def _m(self, plant) -> int:
        m = int(plant.dim)
        if self.dim is not None and m != self.dim:
            raise ValueError(f"AANController: built for dim={self.dim}, plant {plant.name!r} "
                             f"has dimension {m}")
        return m

    def _assistance(self, m: int) -> Assistance:
        k = 1 if self.shared_gain else m             # K_g entries in the action
        names = (("K_g",) if self.shared_gain else
                 tuple(f"K_g[{i}]" for i in range(m))) + ("assist_weight",)
        preset = mode_preset(self.mode, m)[0]
        return Assistance(names=names, units=("1",) * (k + 1),
                          low=np.concatenate([np.full(k, self.kg_range[0]), [0.0]]),
                          high=np.concatenate([np.full(k, self.kg_range[1]), [1.0]]),
                          default=preset[[0, m]] if self.shared_gain else preset,
                          more_help=np.ones(k + 1))   # larger K_g and weight: more help

    @staticmethod
    def _diag_names(m: int) -> tuple[str, ...]:
        return names_of(Layout(AAN_DIAG, m=m))     # k_s[0..m-1], theta_ref[0..], …, V_a, V_r

    def assistance(self, plant) -> Assistance:
        return self._assistance(self._m(plant))

    def diag_names_for(self, plant) -> tuple[str, ...]:
        return self._diag_names(self._m(plant))

    # Without a plant the assistance space and diag names exist only for a controller built
    # with ``dim=``; otherwise use ``bind(plant)`` (the env and the baselines do).
    def _fixed(self) -> Assistance:
        if self.dim is None:
            raise AttributeError("AANController: the assistance space and diag names depend "
                                 "on the plant's dimension: use bind(plant), or pass dim=")
        return self._assistance(self.dim)

    @property
    def assist_names(self) -> tuple[str, ...]:
        return self._fixed().names

    @property
    def assist_units(self) -> tuple[str, ...]:
        return self._fixed().units

    @property
    def assist_low(self) -> np.ndarray:
        return self._fixed().low

    @property
    def assist_high(self) -> np.ndarray:
        return self._fixed().high

    @property
    def assist_default(self) -> np.ndarray:
        return self._fixed().default

    @property
    def assist_more_help(self) -> np.ndarray:
        return self._fixed().more_help

    @property
    def diag_names(self) -> tuple[str, ...]:
        self._fixed()
        return self._diag_names(self.dim)

    def switch_law(self) -> str:
        return self.switch if self.switch is not None else mode_preset(self.mode, 1)[1]

    def param_array(self, plant) -> np.ndarray:
        m = self._m(plant)
        if m > 4:
            raise ValueError(f"AANController: the kernel holds the commanded acceleration in "
                             f"scalars for interaction dimensions 1 to 4; plant {plant.name} "
                             f"has {m}")
        rad = plant.coord_unit == "rad"
        rho = self.rho if self.rho is not None else (50.0 if rad else 5.0)
        phi = self.phi if self.phi is not None else (0.1 if rad else 0.01)
        if self.ref_viscous is not None:
            b = self.ref_viscous
        else:
            b = plant.viscous_friction
        vec = {k: np.broadcast_to(np.asarray(v, float), (m,))
               for k, v in (("m_a", self.m_a), ("rho", rho), ("phi", phi), ("b_ref", b))}
        return Layout(AAN_PARAMS, m=m).pack(dict(
            m=float(m), lam=self.lam, switch=SWITCH_CODES[self.switch_law()],
            gravity_compensation=1.0 if plant.measured_force_includes_gravity else 0.0, **vec,
            coupling=1.0 if self.coupling == "consistent" else 0.0,
            shared_gain=1.0 if self.shared_gain else 0.0, omega_a=self.omega_a))

    def initial_memory(self, plant, s0) -> np.ndarray:
        x, xd = plant.kernels.observe(np.asarray(s0, float), plant.param_array())
        return Layout(AAN_MEM, m=plant.dim).pack(dict(theta_ref=x, theta_ref_dot=xd))
