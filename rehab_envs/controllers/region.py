"""Region-based passivity controller of Zhang & Cheah (zhang2015, §III eqs 3-25).

The paper writes the controller in joint space (τ = τ_m + τ_i). Here it is written in the
interaction coordinates x (dimension m) so that it runs on every plant through the kernel
ABI (docs/architecture.md). For a non-redundant plant (J square) the joint-space law maps exactly,
because with J⁺ = J⁻¹ the modifier matrix is 𝓜 = J⁻¹(I − A)J:

    s      = 𝓜⁻¹ s_q = J⁻¹ s_x,          s_x = ẋ − ẋ_r,   ẋ_r = (I − A)⁻¹ (ẋ_f − α k_p δx)
    −𝓜ᵀJᵀ k_p δx  →  −(I − A)ᵀ k_p δx          (eq 3 term a, task-space force)
    Y_d θ̂        →  Y(s, ẋ_r, ẍ_r) θ̂ = D̂ ẍ_r + Ĉ ẋ_r + Ĝ  (Y_d = JᵀY, eq 3 term c)
    θ̂̇ = −L Y_dᵀ s = −L Yᵀ s_x                   (eq 9)
    Jᵀ C_x        →  C_x                          (eq 19)

so ``F = −(I − A)ᵀ k_p δx − K_s s_x + Y θ̂ + C_x``. One deliberate difference: the
sliding gain K_s acts on s_x in interaction coordinates (N·s/m) — the ABI gives a controller
no Jacobian, so the paper's joint-space ``−K_s s`` (N·m·s/rad) cannot be formed. The
storage function is unchanged, ``V = ½ s_xᵀ D̂ s_x + P_t(δx) + ½ Δθᵀ L⁻¹ Δθ``
(= ½ sᵀMs + …, eq 33), and the dissipation is ``W = s_xᵀ K_s s_x + α k_p² ‖δx‖²``.

Pieces (equation numbers of zhang2015):

- eq 5: ``x_d = x_i + w(Δx)(x_des − x_i)``, δx = x − x_d, Δx = x − x_des.
- eq 7 printed ``A_jk = ∂w/∂x_k · x_des,j``; differentiating eq 5 gives x_des − x_i in place
  of x_des (the paper's x_i = 0 hides this), and so in eq 12. Here ``A = u ∇wᵀ`` with
  u = x_des − x_i, ẋ_f = w ẋ_des − A ẋ_des (eq 8 text), ẋ_d = A ẋ + ẋ_f (eq 12).
- eq 10, with y = (a_t² − ‖Δx‖²)/(a_t² − a_r²): the printed weight
  ``1 − {[‖Δx‖²/a_t² − 1]⁴ − [a_r²/a_t² − 1]⁴}⁴ / [a_r²/a_t² − 1]^16`` equals
  ``w = 1 − (1 − y⁴)⁴`` (the same function, numerically safe; C² at a_r and a_t).
- eqs 16-17: ``k_p = k_1 max(0, f_p)² exp(−a(ρ² − ρ_h²))``, f_p = 1 − exp(−a(ρ² − ρ_h²)),
  ρ = ‖δx‖/ℓ. The paper's experimental radii (a_i = 0.0191 m for a_h = 0, k_1 = 0.5,
  a = 0.3) only come out with δx in **centimetres**, so ρ is measured in the unit
  ``kp_length_unit_m`` = ℓ (0.01 for the experiment preset, 1 for the simulation preset)
  and k_1, p are per that unit (N/cm, like the force k_p ρ in N). In SI the force is
  ψ = (k_p/ℓ) δx and its potential ``P_t = ℓ k_1 f_p³/(6a)`` (eq 29 for ℓ = 1).
- radii: ∂k_p/∂ρ = 0 at exp(−a(ρ² − ρ_h²)) = 1/3, so ``a_i = ℓ √(ρ_h² + ln 3 / a)``;
  ``a_r`` solves k_p = p: ``a_r = ℓ √(ρ_h² − ln u*/a)`` with u* the root in (0, 1/3) of
  (1 − u)² u = p/k_1 — independent of a_h, so a_r follows an action a_h at no cost.
  ``a_t = a_r + h_t``. Regions by ‖Δx‖: H-DR [0, a_h], R-DR (a_h, a_r], S-SR beyond
  (transitional (a_r, a_t], stable beyond a_t).
- quantisation (§III-A †2): k_p ≡ 0 where ‖δx‖ > a_r (the paper's "y ≡ 0 if |y| < p"),
  which makes k_p exactly 0 in the safety-stop region; P_t is evaluated at
  min(‖δx‖, a_r), so ∇P_t = k_p δx still holds and V stays an exact storage function.
- eqs 8/14: no measured acceleration: ẍ_r is the analytic time derivative of ẋ_r as a
  function of (x, ẋ, x_des, ẋ_des, ẍ_des) (the paper's point of the modifier matrix).
- eqs 19-25: interaction controller in task space: retaining / projecting / canceling by
  the angle γ between f_h and −s_x (β, σ), the cos² projection on the nearest edge of the
  retaining cone (in the plane of −s_x and f_h, so it holds for m = 2, 3, 4), μ_x (eq 23),
  μ_s; ``C_x + f_h = 0`` in the safety-stop region. ``s_xᵀ(C_x + f_h) ≤ 0`` always.

The modifier matrix ``I − A`` (rank-one update of I) is singular where
``d = 1 − ∇wᵀu = 0``, which happens inside the transitional band whenever Δx has a
component toward x_i. The paper only says its inverse is "saturated". Recipe used here
(Sherman–Morrison with a damped scalar): ``(I − A)⁻¹ ≈ I + c u ∇wᵀ`` with
``c = d / (d² + (ε ‖u‖‖∇w‖)²)``, ε = ``modifier_damping`` (default 0.1). It is exact to a
relative ε²‖u‖²‖∇w‖²/d² away from the singularity, smooth (so ẍ_r stays analytic), and
bounded: ‖(I − A)⁻¹ − I‖ ≤ 1/(2ε). V̇ = −W + s_xᵀ(C_x + f_h) holds exactly wherever k_p = 0
(the whole band when x_i is far, as the paper assumes) and up to that relative error
elsewhere. ``h_t = 0`` selects the hard-switch variant: w jumps from 1 to 0 at a_r,
A ≡ 0 and no inverse is needed (x_d, hence V, jumps at the switch).

Inside the band ``u ∇wᵀ`` is large (‖∇w‖ ~ 1/(a_r h_t): ~250 /m for the paper's
simulation, ‖u‖ ≈ 0.87 m), so even the exact derivative terms of ẍ_r kick the arm with
kN-level feed-forward as the path sweeps it through the 1 cm band in ~50 ms, and the
paper's claim that k_p(δx) = 0 there fails whenever Δx points toward x_i (δx = Δx +
(1 − w)u shrinks through the R-DR radii). Two further saturations, active only for
0 < w < 1 (so the main regions are untouched and the references stay continuous at a_r
and a_t): ‖ẋ_r‖ ≤ ``band_speed_cap`` (1 m/s) and ‖ẍ_r‖ ≤ ``band_accel_cap`` (10 m/s²),
*ours*; and ‖A‖ in −(I − A)ᵀk_pδx is capped at 1/(2ε) like the inverse.
``tests/test_region.py::test_no_blow_up_in_the_transitional_band`` runs the paper's start
through the band (det(I − A) reaches −260) with bounded force and speed.

H-DR speed-regulation weight (*ours*, ``hdr_speed_weight`` λ_0 ∈ [0, 1], default 1 = the
paper): with the model feed-forward D̂ẍ_r + Ĉẋ_r + Ĝ and ẋ_r = ẋ_des the robot carries the arm
along the path inside the H-DR too, and the interaction controller cancels every patient force
that does not reduce s_x — so with an exact model the patient cannot deviate and the width a_h
changes nothing (RRR: 0.13 mm RMS error for every a_h). §III calls the H-DR the region of "free
limb motion ... [with] certain level of speed regulation"; λ_0 < 1 makes that literal: for
‖Δx‖ < a_h, ``ẋ_r = λ ẋ_des`` with ``λ = 1 − (1 − λ_0)(1 − ‖Δx‖²/a_h²)²`` (ẍ_r its analytic
derivative, λ̇ from Δx and Δẋ only). λ = 1 and ∂λ/∂Δx = 0 at a_h, so ẋ_r is C¹ across the
boundary and the R-DR/S-SR are the paper's. Passivity is kept: V̇ = −s_xᵀK_s s_x − α k_p²‖δx‖²
+ s_xᵀ(C_x + f_h) holds for any reference whose ẍ_r needs no measured acceleration, *provided*
ẋ_r = ẋ_d − α k_p δx wherever k_p ≠ 0 (otherwise k_p δxᵀ(ẋ_d − ẋ_r) is an indefinite term);
λ ≠ 1 only where ‖Δx‖ < a_h, where w = 1, δx = Δx and k_p = 0. With λ_0 = 0 the robot at the
path supplies Ĝ and the damping −K_s ẋ only. Use it with ``interaction=False``: the retaining
cone around −s_x = λẋ_des − ẋ would cancel the patient's forward drive (near the path it
points against the motion), and the arm would sit at the H-DR edge whatever the patient does.

Sampled-data limit (not in the paper, whose simulation is continuous-time): the reference
ẋ_r = ẋ_des − α k_p δx is a first-order loop of rate α k_p, so a controller at period dt
needs α·max k_p·dt < 2 (max k_p = 4k_1/27 at a_i). The paper's simulation gains give
0.5·7407·dt: unstable at 1 kHz (3.7), fine at 10 kHz (0.37).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.core.components import Assistance, Controller
from rehab_envs.core.layout import Entry, Layout, affine_index, block_index
from rehab_envs.metrics import unit_suffix

# ---- ctrl_p and mem (declared once, core/layout.py): a header of scalars, K_s and x_i
# (m each), the adaptation gains L (n_θ); mem = θ̂ (n_θ) and the previous step's region
REGION_PARAMS = (
    Entry("m", 1, "1"), Entry("k1", 1, "N per length unit"), Entry("a", 1, "1/unit²", "default a"),
    Entry("alpha", 1, "m/(N·s)"), Entry("p", 1, "units of k1"), Entry("neg_ln_u_star", 1, "1"),
    Entry("h_t", 1, "m"), Entry("beta", 1, "rad"), Entry("sigma", 1, "rad"),
    Entry("w_s", 1, "m/s"), Entry("kp_length_unit_m", 1, "m"),
    Entry("modifier_damping", 1, "1", "ε of the saturated (I − A)⁻¹"),
    Entry("interaction", 1, "0/1"), Entry("n_theta", 1, "1"),
    Entry("band_speed_cap", 1, "coord/s"), Entry("band_accel_cap", 1, "coord/s²"),
    Entry("hdr_speed_weight", 1, "1", "λ_0"),
    Entry("K_s", "m", "N·s/m", "sliding gain per coordinate"),
    Entry("x_i", "m", "coord", "the fixed reference x_i (eq 5)"),
    Entry("L", "n_theta", "", "adaptation gains, diagonal (eq 9)"),
)
REGION_MEM = (Entry("theta_hat", "n_theta", "", "θ̂ (eq 9)"),
              Entry("prev_region", 1, "", "region of the previous step (−1: none yet)"))
# entry e of ctrl_p starts at _O.e + _OM.e·m, of mem at _MO.e + _MOM.e·n_θ (namedtuples of
# ints, frozen by numba)
_O, _OM = affine_index(REGION_PARAMS, "m", "RegionParams")
_MO, _MOM = affine_index(REGION_MEM, "n_theta", "RegionMem")

DIAG_NAMES = ("region", "e_r", "dx_norm", "ddx_norm", "k_p", "w", "det_modifier", "s_x_norm",
              "V_kinetic", "V_potential", "W_dissipation", "interaction_mode", "a_h", "a_r",
              "safety")
"""``region``: 0 human-dominant, 1 robot-dominant, 2 safety-stop (transitional or stable;
``w`` < 1 tells which); ``e_r = max(‖Δx‖ − a_h, 0)``; ``dx_norm`` = ‖Δx‖, ``ddx_norm`` = ‖δx‖;
``k_p`` in N/m; ``det_modifier`` = det(I − A); ``V_kinetic`` = ½ s_xᵀ D̂ s_x (D̂ of model_p),
``V_potential`` = P_t; ``W_dissipation`` = s_xᵀK_s s_x + α k_p²‖δx‖²;
``interaction_mode``: 0 retaining, 1 projecting, 2 canceling, 3 cancelled by region
(safety stop), −1 no force or s_x = 0; ``safety``: 1 on the step the end effector enters
the safety-stop region from the human- or robot-dominant region (a safety-stop event; the
env counts diag ``safety`` as its safety events)."""
_D = block_index(DIAG_NAMES, "RegionDiag")
_N_DIAG = len(DIAG_NAMES)



def _u_star(p_over_k1: float) -> float:
    """Root in (0, 1/3) of (1 − u)² u = p/k1 (bisection; the function increases there)."""
    if not 0 < p_over_k1 < 4.0 / 27.0:
        raise ValueError(f"region radii: need 0 < p/k1 < 4/27 (max of k_p/k1), got {p_over_k1}")
    lo, hi = 0.0, 1.0 / 3.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (1 - mid) ** 2 * mid < p_over_k1:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def region_radii(k1: float, a: float, a_h: float, p: float,
                 length_unit_m: float = 1.0) -> tuple[float, float]:
    """(a_i, a_r) in metres for eq 17 with δx measured in ``length_unit_m`` (§III-A †2).

    a_i: outer radius of the increasing R-DR (∂k_p/∂‖δx‖ = 0); a_r: where k_p falls to the
    quantisation step p. ``a_h`` is in metres. ``length_unit_m = 0.01`` reproduces the
    experiment's printed a_i (δx in cm).
    """
    for name, v in (("k1", k1), ("a", a), ("p", p), ("length_unit_m", length_unit_m)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"region_radii: {name} must be finite and > 0, got {v}")
    if not (np.isfinite(a_h) and a_h >= 0):
        raise ValueError(f"region_radii: a_h must be finite and >= 0 m, got {a_h}")
    rh2 = (a_h / length_unit_m) ** 2
    a_i = length_unit_m * math.sqrt(rh2 + math.log(3.0) / a)
    a_r = length_unit_m * math.sqrt(rh2 - math.log(_u_star(p / k1)) / a)
    return a_i, a_r


@njit(cache=True)
def kp_value(dd2, a_h, a, k1, ell, a_r, cut):
    """(k_p [N/m], dk_p/d‖δx‖² , P_t) at ‖δx‖² = dd2 (eqs 16-17, 29; see module doc)."""
    if cut and dd2 > a_r * a_r:
        r2 = a_r * a_r / (ell * ell)
        zero = True
    else:
        r2 = dd2 / (ell * ell)
        zero = False
    ex = math.exp(-a * (r2 - (a_h / ell) ** 2))
    f = 1.0 - ex
    if f <= 0.0:
        return 0.0, 0.0, 0.0
    P = ell * k1 * f * f * f / (6.0 * a)
    if zero:
        return 0.0, 0.0, P
    k = (k1 / ell) * f * f * ex
    dk = (k1 / ell) / (ell * ell) * a * ex * f * (2.0 * ex - f)
    return k, dk, P


@njit(cache=True)
def weight(r2, a_r, h_t):
    """(w, dw/d‖Δx‖², d²w/d(‖Δx‖²)²) of eq 10 (hard switch if h_t <= 0)."""
    if r2 <= a_r * a_r:
        return 1.0, 0.0, 0.0
    if h_t <= 0.0:
        return 0.0, 0.0, 0.0
    a_t = a_r + h_t
    if r2 >= a_t * a_t:
        return 0.0, 0.0, 0.0
    kap = 1.0 / (a_t * a_t - a_r * a_r)
    y = (a_t * a_t - r2) * kap
    y4 = y ** 4
    g = 1.0 - y4
    w = 1.0 - g ** 4
    w1 = -16.0 * kap * y ** 3 * g ** 3
    w2 = 48.0 * kap * kap * y * y * g * g * (1.0 - 5.0 * y4)
    return w, w1, w2


@njit(cache=True)
def _interaction_terms(f_h, s_x, region, mu_x, beta, sigma, w_s):
    """The scalars of eqs 21-22 for :func:`_interaction_elem` (``s_x`` an array or a
    tuple of m values): (mode, magnitude, cos β, sin β, cos γ, ‖f_h‖, ‖s_x‖, ‖t‖), with
    magnitude the retained scale (mode 0) or the projected force's size (mode 1)."""
    m = f_h.shape[0]
    if region == 2:
        return 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    fn = 0.0
    sn = 0.0
    fs = 0.0
    for i in range(m):
        fn += f_h[i] * f_h[i]
        sn += s_x[i] * s_x[i]
        fs += f_h[i] * s_x[i]
    fn = math.sqrt(fn)
    sn = math.sqrt(sn)
    if fn == 0.0 or sn == 0.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    mu_s = 1.0 if sn >= w_s else math.sin(0.5 * math.pi * sn / w_s) ** 2
    cg = -fs / (fn * sn)                       # cos γ, γ = ∠(f_h, −s_x)
    cg = min(1.0, max(-1.0, cg))
    gam = math.acos(cg)
    scale = mu_s * mu_x
    if gam <= beta:
        return 0.0, scale, 0.0, 0.0, cg, fn, sn, 0.0
    if sigma > 0.0 and gam <= beta + sigma:
        # nearest edge of the retaining cone: in the plane of n = −s_x/‖s_x‖ and f_h
        tn = 0.0
        for i in range(m):
            ti = f_h[i] / fn - cg * (-s_x[i] / sn)
            tn += ti * ti
        tn = math.sqrt(tn)
        mag = scale * fn * math.cos(0.5 * math.pi * (gam - beta) / sigma) ** 2
        return 1.0, mag, math.cos(beta), math.sin(beta), cg, fn, sn, tn
    return 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True)
def _interaction_elem(i, f_h, s_x, terms):
    """Component i of ``C_x + f_h`` from :func:`_interaction_terms`."""
    mode, mag, cb, sb, cg, fn, sn, tn = terms
    if mode == 0.0:
        return mag * f_h[i]
    if mode == 1.0:
        ti = f_h[i] / fn - cg * (-s_x[i] / sn)
        return mag * (cb * (-s_x[i] / sn) + (sb * ti / tn if tn > 0.0 else 0.0))
    return 0.0


@njit(cache=True)
def interaction_result(f_h, s_x, region, mu_x, beta, sigma, w_s, out=None):
    """``C_x + f_h`` of eqs 21-22 and the interaction mode (see DIAG_NAMES)."""
    if out is None:
        out = np.empty(f_h.shape[0])
    terms = _interaction_terms(f_h, s_x, region, mu_x, beta, sigma, w_s)
    for i in range(f_h.shape[0]):
        out[i] = _interaction_elem(i, f_h, s_x, terms)
    return out, terms[0]



@njit(cache=True)
def _cap(vec, cap):
    n = 0.0
    for i in range(vec.shape[0]):
        n += vec[i] * vec[i]
    n = math.sqrt(n)
    if n > cap:
        return vec * (cap / n)
    return vec


@njit(cache=True)
def _core(x, xd, des, assist, ctrl_p):
    """Everything of eqs 4-18 at one instant, in vectors: the readable form of
    :func:`_core_scalars` + :func:`_ref_elem` (the kernels' path), which the tests hold to
    it bit for bit. Returns (‖Δx‖, a_h, a_r, w, det, k_p, ‖δx‖², P_t, ψ, u, ∇w, ẋ_r, ẍ_r)."""
    m = x.shape[0]
    k1, alpha, lnu = ctrl_p[_O.k1], ctrl_p[_O.alpha], ctrl_p[_O.neg_ln_u_star]
    h_t = ctrl_p[_O.h_t]
    ell, eps = ctrl_p[_O.kp_length_unit_m], ctrl_p[_O.modifier_damping]
    a_h = assist[0]
    a = assist[1] if assist.shape[0] > 1 else ctrl_p[_O.a]
    a_r = ell * math.sqrt((a_h / ell) ** 2 + lnu / a)
    xdes = des[:m]
    vdes = des[m:2 * m]
    ades = des[2 * m:3 * m]
    # Δx, u = x_des − x_i and their rates
    Dx = x - xdes
    Dv = xd - vdes
    u = np.empty(m)
    o_xi = _O.x_i + _OM.x_i * m
    for i in range(m):
        u[i] = xdes[i] - ctrl_p[o_xi + i]
    r2 = 0.0
    r2d = 0.0
    for i in range(m):
        r2 += Dx[i] * Dx[i]
        r2d += 2.0 * Dx[i] * Dv[i]
    w, w1, w2 = weight(r2, a_r, h_t)
    wd = w1 * r2d
    v = 2.0 * w1 * Dx                      # ∇w
    vd = 2.0 * (w2 * r2d) * Dx + 2.0 * w1 * Dv
    # weighted error (eqs 4-5) and its rate
    dx = x - (xdes - u) - w * u            # x − x_i − w u
    ddx = xd - wd * u - w * vdes
    dd2 = 0.0
    dxddx = 0.0
    for i in range(m):
        dd2 += dx[i] * dx[i]
        dxddx += dx[i] * ddx[i]
    k, dk, P = kp_value(dd2, a_h, a, k1, ell, a_r, True)
    psi = k * dx
    psid = k * ddx + (2.0 * dk * dxddx) * dx
    # ẋ_f and ẍ_f
    vu = 0.0
    vvd = 0.0
    vdvd = 0.0
    vad = 0.0
    vdu = 0.0
    uu = 0.0
    vv = 0.0
    vvdot = 0.0
    uvd = 0.0
    for i in range(m):
        vu += v[i] * u[i]
        vvd += v[i] * vdes[i]
        vdvd += vd[i] * vdes[i]
        vad += v[i] * ades[i]
        vdu += vd[i] * u[i]
        uu += u[i] * u[i]
        vv += v[i] * v[i]
        vvdot += v[i] * vd[i]
        uvd += u[i] * vdes[i]
    xf = w * vdes - vvd * u
    xfd = wd * vdes + w * ades - vvd * vdes - (vdvd + vad) * u
    # saturated (I − A)⁻¹ = I + c u vᵀ (Sherman–Morrison, damped scalar)
    det = 1.0 - vu
    detd = -(vdu + vvd)
    e2 = eps * eps * uu * vv
    e2d = eps * eps * (2.0 * uvd * vv + uu * 2.0 * vvdot)
    den = det * det + e2
    c = det / den
    cd = ((e2 - det * det) * detd - det * e2d) / (den * den)
    z = xf - alpha * psi
    zd = xfd - alpha * psid
    lam0 = ctrl_p[_O.hdr_speed_weight]
    if lam0 < 1.0 and r2 < a_h * a_h:
        # H-DR speed-regulation weight λ (*ours*, module doc): ẋ_r = λ ẋ_des with
        # λ = 1 − (1 − λ_0)(1 − ‖Δx‖²/a_h²)², so λ = 1 and λ' = 0 at a_h (k_p = 0 here: w = 1)
        g = 1.0 - r2 / (a_h * a_h)
        lam = 1.0 - (1.0 - lam0) * g * g
        lamd = 2.0 * (1.0 - lam0) * g * r2d / (a_h * a_h)
        z = z - (1.0 - lam) * vdes
        zd = zd - (1.0 - lam) * ades + lamd * vdes
    vz = 0.0
    vzd = 0.0
    vdz = 0.0
    for i in range(m):
        vz += v[i] * z[i]
        vzd += v[i] * zd[i]
        vdz += vd[i] * z[i]
    xr = z + (c * vz) * u
    xrd = zd + (cd * vz) * u + (c * vz) * vdes + (c * (vdz + vzd)) * u
    if 0.0 < w < 1.0:
        # transitional band only: cap the reference speed and acceleration (module doc)
        xr = _cap(xr, ctrl_p[_O.band_speed_cap])
        xrd = _cap(xrd, ctrl_p[_O.band_accel_cap])
    return math.sqrt(r2), a_h, a_r, w, det, k, dd2, P, psi, u, v, xr, xrd


# ---- eqs 4-18 in scalars (the 1 kHz path) ------------------------------------------------
# The reference is written per coordinate: `_core_scalars` makes the passes whose sums the
# later coordinates need (‖Δx‖², ‖δx‖², the dot products of ∇w, the projections on ∇w) and
# returns scalars only; `_ref_elem` then gives coordinate i of ẋ_r, ẍ_r, ψ, ∇w and u from
# them. Every expression is `_core`'s, in the same order, so the two agree bit for bit
# (tests/test_region.py) and nothing is allocated per step.

@njit(cache=True)
def _z_elem(i, x, xd, des, ctrl_p, e):
    """Coordinate i of (z, ż, u, ẋ_des, ψ, ∇w, ∇ẇ) of `_core`, z = ẋ_f − α ψ (+ the H-DR
    weight's term); ``e`` the scalars of :func:`_core_scalars` so far."""
    m = x.shape[0]
    w, wd, g1, g2, k, g3, vvd, vdvd_vad, alpha, hdr, oml, lamd = e
    xdes = des[i]
    vdes = des[m + i]
    ades = des[2 * m + i]
    Dx = x[i] - xdes
    Dv = xd[i] - vdes
    u = xdes - ctrl_p[_O.x_i + _OM.x_i * m + i]
    dx = x[i] - (xdes - u) - w * u
    ddx = xd[i] - wd * u - w * vdes
    psi = k * dx
    psid = k * ddx + g3 * dx
    xf = w * vdes - vvd * u
    xfd = wd * vdes + w * ades - vvd * vdes - vdvd_vad * u
    z = xf - alpha * psi
    zd = xfd - alpha * psid
    if hdr:
        z = z - oml * vdes
        zd = zd - oml * ades + lamd * vdes
    return z, zd, u, vdes, psi, g1 * Dx, g2 * Dx + g1 * Dv


@njit(cache=True)
def _core_scalars(x, xd, des, assist, ctrl_p):
    """`_core` without its vectors: ``(‖Δx‖, a_h, a_r, w, det(I − A), k_p, ‖δx‖², P_t,
    ‖u‖²‖∇w‖², e)`` with ``e`` what :func:`_ref_elem` needs for coordinate i (m ≤ 4)."""
    m = x.shape[0]
    k1, alpha, lnu = ctrl_p[_O.k1], ctrl_p[_O.alpha], ctrl_p[_O.neg_ln_u_star]
    h_t = ctrl_p[_O.h_t]
    ell, eps = ctrl_p[_O.kp_length_unit_m], ctrl_p[_O.modifier_damping]
    a_h = assist[0]
    a = assist[1] if assist.shape[0] > 1 else ctrl_p[_O.a]
    a_r = ell * math.sqrt((a_h / ell) ** 2 + lnu / a)
    o_xi = _O.x_i + _OM.x_i * m
    r2 = 0.0
    r2d = 0.0
    for i in range(m):
        Dx = x[i] - des[i]
        r2 += Dx * Dx
        r2d += 2.0 * Dx * (xd[i] - des[m + i])
    w, w1, w2 = weight(r2, a_r, h_t)
    wd = w1 * r2d
    g1 = 2.0 * w1
    g2 = 2.0 * (w2 * r2d)
    dd2 = 0.0
    dxddx = 0.0
    for i in range(m):
        u = des[i] - ctrl_p[o_xi + i]
        dx = x[i] - (des[i] - u) - w * u
        ddx = xd[i] - wd * u - w * des[m + i]
        dd2 += dx * dx
        dxddx += dx * ddx
    k, dk, P = kp_value(dd2, a_h, a, k1, ell, a_r, True)
    g3 = 2.0 * dk * dxddx
    vu = 0.0
    vvd = 0.0
    vdvd = 0.0
    vad = 0.0
    vdu = 0.0
    uu = 0.0
    vv = 0.0
    vvdot = 0.0
    uvd = 0.0
    for i in range(m):
        Dx = x[i] - des[i]
        Dv = xd[i] - des[m + i]
        vi = g1 * Dx
        vdi = g2 * Dx + g1 * Dv
        ui = des[i] - ctrl_p[o_xi + i]
        vu += vi * ui
        vvd += vi * des[m + i]
        vdvd += vdi * des[m + i]
        vad += vi * des[2 * m + i]
        vdu += vdi * ui
        uu += ui * ui
        vv += vi * vi
        vvdot += vi * vdi
        uvd += ui * des[m + i]
    # saturated (I − A)⁻¹ = I + c u vᵀ (Sherman–Morrison, damped scalar)
    det = 1.0 - vu
    detd = -(vdu + vvd)
    e2 = eps * eps * uu * vv
    e2d = eps * eps * (2.0 * uvd * vv + uu * 2.0 * vvdot)
    den = det * det + e2
    c = det / den
    cd = ((e2 - det * det) * detd - det * e2d) / (den * den)
    lam0 = ctrl_p[_O.hdr_speed_weight]
    hdr = lam0 < 1.0 and r2 < a_h * a_h
    oml = 0.0
    lamd = 0.0
    if hdr:
        # H-DR speed-regulation weight λ (*ours*, module doc): ẋ_r = λ ẋ_des with
        # λ = 1 − (1 − λ_0)(1 − ‖Δx‖²/a_h²)², so λ = 1 and λ' = 0 at a_h (k_p = 0 here: w = 1)
        g = 1.0 - r2 / (a_h * a_h)
        lam = 1.0 - (1.0 - lam0) * g * g
        lamd = 2.0 * (1.0 - lam0) * g * r2d / (a_h * a_h)
        oml = 1.0 - lam
    ez = (w, wd, g1, g2, k, g3, vvd, vdvd + vad, alpha, hdr, oml, lamd)
    vz = 0.0
    vzd = 0.0
    vdz = 0.0
    for i in range(m):
        z, zd, u, vdes, psi, vi, vdi = _z_elem(i, x, xd, des, ctrl_p, ez)
        vz += vi * z
        vzd += vi * zd
        vdz += vdi * z
    cvz = c * vz
    cdvz = cd * vz
    cvv = c * (vdz + vzd)
    s_r = 1.0
    s_a = 1.0
    if 0.0 < w < 1.0:
        # transitional band only: cap the reference speed and acceleration (module doc)
        nr = 0.0
        na = 0.0
        for i in range(m):
            z, zd, u, vdes, psi, vi, vdi = _z_elem(i, x, xd, des, ctrl_p, ez)
            xr = z + cvz * u
            xrd = zd + cdvz * u + cvz * vdes + cvv * u
            nr += xr * xr
            na += xrd * xrd
        nr = math.sqrt(nr)
        na = math.sqrt(na)
        if nr > ctrl_p[_O.band_speed_cap]:
            s_r = ctrl_p[_O.band_speed_cap] / nr
        if na > ctrl_p[_O.band_accel_cap]:
            s_a = ctrl_p[_O.band_accel_cap] / na
    e = (ez, cvz, cdvz, cvv, s_r, s_a)
    return math.sqrt(r2), a_h, a_r, w, det, k, dd2, P, uu * vv, e


@njit(cache=True)
def _ref_elem(i, x, xd, des, ctrl_p, e):
    """Coordinate i of (ẋ_r, ẍ_r, ψ, ∇w, u), ``e`` from :func:`_core_scalars`."""
    ez, cvz, cdvz, cvv, s_r, s_a = e
    z, zd, u, vdes, psi, vi, vdi = _z_elem(i, x, xd, des, ctrl_p, ez)
    xr = z + cvz * u
    xrd = zd + cdvz * u + cvz * vdes + cvv * u
    return xr * s_r, xrd * s_a, psi, vi, u


@njit(cache=True)
def _sx4(x, xd, des, ctrl_p, e):
    """(s_x, ẍ_r, ẋ_r) as 4-tuples (coordinates ≥ m are 0): the scalars' storage of
    :func:`region_control`, which reads each several times."""
    m = x.shape[0]
    r0, a0, _, _, _ = _ref_elem(0, x, xd, des, ctrl_p, e)
    r1, a1, r2, a2, r3, a3 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if m > 1:
        r1, a1, _, _, _ = _ref_elem(1, x, xd, des, ctrl_p, e)
    if m > 2:
        r2, a2, _, _, _ = _ref_elem(2, x, xd, des, ctrl_p, e)
    if m > 3:
        r3, a3, _, _, _ = _ref_elem(3, x, xd, des, ctrl_p, e)
    sx = (xd[0] - r0, xd[1] - r1 if m > 1 else 0.0, xd[2] - r2 if m > 2 else 0.0,
          xd[3] - r3 if m > 3 else 0.0)
    return sx, (a0, a1, a2, a3), (r0, r1, r2, r3)


@njit(cache=True)
def region_reference(t, x, xd, des, f_meas, assist, ctrl_p, mem, dt, v=None, a=None):
    """Kernel ABI reference(): (ẋ_r, ẍ_r), where the loop evaluates the regressor."""
    m = x.shape[0]
    if v is None:
        v = np.empty(m)
    if a is None:
        a = np.empty(m)
    e = _core_scalars(x, xd, des, assist, ctrl_p)[9]
    for i in range(m):
        xr, xrd, _, _, _ = _ref_elem(i, x, xd, des, ctrl_p, e)
        v[i] = xr
        a[i] = xrd
    return v, a


@njit(cache=True)
def region_control(t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt, F=None,
                   diag=None):
    """Kernel ABI control(); ``assist = [a_h]`` or ``[a_h, a]``; m ≤ 4.

    ``mem = [θ̂ (n_θ), previous region]``; θ̂ is updated by eq 9 (explicit Euler over dt).
    With ``Y`` of shape (m, 0) (a plant without regressor) the adaptive term is the exact
    model ``D̂ ẍ_r + Ĉ ẋ_r + Ĝ`` of ``model_p``.
    """
    m = x.shape[0]
    if F is None:
        F = np.empty(m)
    if diag is None:
        diag = np.empty(_N_DIAG)
    alpha, beta = ctrl_p[_O.alpha], ctrl_p[_O.beta]
    sigma, w_s = ctrl_p[_O.sigma], ctrl_p[_O.w_s]
    inter_on = ctrl_p[_O.interaction] > 0.5
    o_ks, o_l = _O.K_s + _OM.K_s * m, _O.L + _OM.L * m
    n_th = int(ctrl_p[_O.n_theta])            # θ̂'s length in mem (the regressor's columns)
    o_th, o_prev = _MO.theta_hat, _MO.prev_region + _MOM.prev_region * n_th
    r, a_h, a_r, w, det, k, dd2, P, uuvv, e = _core_scalars(x, xd, des, assist, ctrl_p)
    sx, xrd, xr = _sx4(x, xd, des, ctrl_p, e)
    # motion-related force (eq 3 in task space)
    up = 0.0
    for i in range(m):
        _, _, psi, vi, u = _ref_elem(i, x, xd, des, ctrl_p, e)
        up += u * psi
    # −(I − A)ᵀ ψ; in the band ‖A‖ = ‖u‖‖∇w‖ is capped at 1/(2ε) like the inverse (module doc)
    na = math.sqrt(uuvv)
    eps = ctrl_p[_O.modifier_damping]
    sat = 1.0 if na * 2.0 * eps <= 1.0 else 1.0 / (2.0 * eps * na)
    for i in range(m):
        _, _, psi, vi, u = _ref_elem(i, x, xd, des, ctrl_p, e)
        F[i] = -psi + (sat * up) * vi - ctrl_p[o_ks + i] * sx[i]
    nth = Y.shape[1]
    if nth > 0:
        for i in range(m):
            acc = 0.0
            for j in range(nth):
                acc += Y[i, j] * mem[o_th + j]
            F[i] += acc
        for j in range(nth):
            ys = 0.0
            for i in range(m):
                ys += Y[i, j] * sx[i]
            mem[o_th + j] -= dt * ctrl_p[o_l + j] * ys
    else:
        for i in range(m):
            dxr = 0.0
            cxr = 0.0
            for j in range(m):
                dxr += D[i, j] * xrd[j]
            for j in range(m):
                cxr += C[i, j] * xr[j]
            F[i] += (dxr + cxr) + G[i]

    # region and interaction-related force (eqs 19-25)
    if r <= a_h:
        region = 0
        mu_x = 1.0
    elif r <= a_r:
        region = 1
        mu_x = math.sin(0.5 * math.pi * (a_r - r) / (a_r - a_h)) ** 2
    else:
        region = 2
        mu_x = 0.0
    mode = -1.0
    if inter_on:
        terms = _interaction_terms(f_meas, sx, region, mu_x, beta, sigma, w_s)
        mode = terms[0]
        for i in range(m):
            F[i] += _interaction_elem(i, f_meas, sx, terms) - f_meas[i]
    prev = mem[o_prev]
    event = 1.0 if (region == 2 and (prev == 0.0 or prev == 1.0)) else 0.0
    mem[o_prev] = region

    Vk = 0.0
    Wd = 0.0
    sn = 0.0
    for i in range(m):
        Ds = 0.0
        for j in range(m):
            Ds += D[i, j] * sx[j]
        Vk += 0.5 * sx[i] * Ds
        Wd += ctrl_p[o_ks + i] * sx[i] * sx[i]
        sn += sx[i] * sx[i]
    Wd += alpha * k * k * dd2
    diag[_D.region] = region
    diag[_D.e_r] = max(r - a_h, 0.0)
    diag[_D.dx_norm] = r
    diag[_D.ddx_norm] = math.sqrt(dd2)
    diag[_D.k_p] = k
    diag[_D.w] = w
    diag[_D.det_modifier] = det
    diag[_D.s_x_norm] = math.sqrt(sn)
    diag[_D.V_kinetic] = Vk
    diag[_D.V_potential] = P
    diag[_D.W_dissipation] = Wd
    diag[_D.interaction_mode] = mode
    diag[_D.a_h] = a_h
    diag[_D.a_r] = a_r
    diag[_D.safety] = event
    return F, diag



# ---- the paper's two parameter sets -----------------------------------------------------
PRESETS = {
    # §V-A: 3-D RRR simulation (θ̂(0) not printed: the exact θ, since L = 0 and the arm
    # hangs still in the safety-stop region at the start, which needs gravity compensation)
    "simulation": dict(a_h_m=0.05, k1=5e4, a=200.0, alpha=0.5, K_s=50.0, L=0.0, beta=0.0,
                       sigma=0.5 * np.pi, w_s=0.01, h_t=0.01, p=0.1, kp_length_unit_m=1.0,
                       theta0="model"),
    # §V-B: 2-DOF experiment (δx in cm in k_p, see module doc)
    "experiment": dict(a_h_m=0.05, k1=0.5, a=0.3, alpha=1.0, K_s=0.5, L=1e-3, beta=np.pi / 6,
                       sigma=0.5 * np.pi, w_s=0.01, h_t=0.01, p=1e-3, kp_length_unit_m=0.01,
                       theta0="zeros"),
}


@njit(cache=True)
def _region_sums(d, xdot, xdot_des, i_reg, i_er, i_safe):
    """One pass over a block for :meth:`RegionController.summarise_diag`: steps per region
    (0 H-DR, 1 R-DR, 2 SSR), Σ e_r², Σ ‖ẋ − ẋ_d‖², Σ safety flag (per step, in order)."""
    n_r = np.zeros(3)
    se_r2 = se_v2 = n_safe = 0.0
    for k in range(d.shape[0]):
        r = d[k, i_reg]
        for j in range(3):
            if r == j:
                n_r[j] += 1.0
        se_r2 += d[k, i_er] * d[k, i_er]
        ev2 = 0.0
        for j in range(xdot.shape[1]):
            dv = xdot[k, j] - xdot_des[k, j]
            ev2 += dv * dv
        se_v2 += ev2
        n_safe += d[k, i_safe]
    return n_r[0], n_r[1], n_r[2], se_r2, se_v2, n_safe


class RegionController(Controller):
    """Zhang & Cheah's region controller behind the Controller API.

    ``preset`` picks the paper's parameter set ("simulation" §V-A, default, or "experiment"
    §V-B); keyword overrides replace single values. Units: ``a_h_m`` m; ``k1`` N per
    ``kp_length_unit_m`` (N/m or N/cm); ``a`` 1/unit²; ``alpha`` m/(N·s); ``K_s`` N·s/m
    (scalar or per coordinate, interaction coordinates); ``L`` adaptation gain (scalar or per
    parameter); ``beta``, ``sigma`` rad; ``w_s`` m/s; ``h_t`` m (0 = hard switch); ``p``
    k_p quantisation step (units of k_1). ``x_i`` the fixed reference (paper: origin).
    ``theta0``: initial estimate θ̂(0), "model" (the plant's θ), "zeros" or an array.

    Assistance (the policy's action): ``a_h`` ∈ [0, ``a_h_max_m``] m (default range
    [0, 0.1] m: 0 is the paper's robot-assisting stage, 0.05 m its simulation/Test II), and
    with ``adjust_width=True`` also ``a`` ∈ [a/4, 4a] of the preset (a ×4 halves the R-DR
    width a_r − a_h for a_h = 0). a_r is recomputed from (k1, a, a_h, p) at every step.

    *Ours* (module doc): ``modifier_damping`` ε of the saturated (I − A)⁻¹, and the
    transitional-band caps ``band_speed_cap`` [coord unit/s], ``band_accel_cap``
    [coord unit/s²]; ``interaction=False`` drops the interaction controller (C_x = 0);
    ``hdr_speed_weight`` λ_0 ∈ [0, 1] scales the H-DR's speed reference ẋ_r = λ ẋ_des at the
    path (λ → 1 at a_h; 1 = the paper). On a radian plant (NTUH-ARM) every length above
    (a_h_m, a_h_max_m, h_t, kp_length_unit_m) is in rad and K_s in N·m·s/rad.
    """

    name = "region"
    control = staticmethod(region_control)
    reference = staticmethod(region_reference)
    diag_names = DIAG_NAMES
    safety_diag = "safety"   # entering the safety-stop region is a safety event

    def __init__(self, preset: str = "simulation", adjust_width: bool = False,
                 a_h_max_m: float = 0.1, x_i=None, interaction: bool = True,
                 modifier_damping: float = 0.1, band_speed_cap: float = 1.0,
                 band_accel_cap: float = 10.0, hdr_speed_weight: float = 1.0, **overrides):
        if preset not in PRESETS:
            raise ValueError(f"RegionController: unknown preset {preset!r}; allowed: {sorted(PRESETS)}")
        cfg = dict(PRESETS[preset])
        bad = set(overrides) - set(cfg)
        if bad:
            raise ValueError(f"RegionController: unknown parameter(s) {sorted(bad)}; allowed: "
                             f"{sorted(cfg)} and adjust_width, a_h_max_m, x_i, interaction, "
                             "modifier_damping, band_speed_cap, band_accel_cap, hdr_speed_weight")
        cfg.update(overrides)
        self.preset = preset
        self.cfg = cfg
        pos = ("k1", "a", "p", "kp_length_unit_m", "w_s")
        for k in pos:
            if not (np.isfinite(cfg[k]) and cfg[k] > 0):
                raise ValueError(f"RegionController: {k} must be finite and > 0, got {cfg[k]}")
        for k in ("alpha", "h_t"):
            if not (np.isfinite(cfg[k]) and cfg[k] >= 0):
                raise ValueError(f"RegionController: {k} must be finite and >= 0, got {cfg[k]}")
        if not 0 <= cfg["beta"] <= np.pi / 2 or not 0 <= cfg["sigma"] <= np.pi / 2:
            raise ValueError("RegionController: beta and sigma must be in [0, π/2] rad (§III-B), "
                             f"got {cfg['beta']}, {cfg['sigma']}")
        if np.any(np.asarray(cfg["K_s"], float) <= 0) or np.any(np.asarray(cfg["L"], float) < 0):
            raise ValueError(f"RegionController: K_s must be > 0 and L >= 0, got {cfg['K_s']}, {cfg['L']}")
        if not (a_h_max_m > 0 and np.isfinite(a_h_max_m)):
            raise ValueError(f"RegionController: a_h_max_m must be > 0, got {a_h_max_m}")
        if not (0 <= cfg["a_h_m"] <= a_h_max_m):
            raise ValueError(f"RegionController: a_h_m must be in [0, {a_h_max_m}] m, got {cfg['a_h_m']}")
        if not modifier_damping > 0:
            raise ValueError(f"RegionController: modifier_damping must be > 0, got {modifier_damping}")
        if not (band_speed_cap > 0 and band_accel_cap > 0):
            raise ValueError("RegionController: band_speed_cap and band_accel_cap must be > 0, got "
                             f"{band_speed_cap}, {band_accel_cap}")
        self.band_caps = (float(band_speed_cap), float(band_accel_cap))
        if not (np.isfinite(hdr_speed_weight) and 0.0 <= hdr_speed_weight <= 1.0):
            raise ValueError("RegionController: hdr_speed_weight must be in [0, 1] (1 = the paper's "
                             f"ẋ_r = ẋ_des in the H-DR), got {hdr_speed_weight}")
        self.hdr_speed_weight = float(hdr_speed_weight)
        self._lnu = -math.log(_u_star(cfg["p"] / cfg["k1"]))
        self.adjust_width = bool(adjust_width)
        self.x_i = x_i
        self.interaction = bool(interaction)
        self.modifier_damping = float(modifier_damping)
        a0 = float(cfg["a"])
        if self.adjust_width:
            self.assist_names = ("a_h", "a")
            self.assist_units = ("m", "1/unit²")
            self.assist_low = np.array([0.0, a0 / 4])
            self.assist_high = np.array([a_h_max_m, 4 * a0])
            self.assist_default = np.array([cfg["a_h_m"], a0])
            # a narrower human-dominant region and a larger a (narrower R-DR) are more help
            self.assist_more_help = (-1.0, 1.0)
        else:
            self.assist_names = ("a_h",)
            self.assist_units = ("m",)
            self.assist_low = np.array([0.0])
            self.assist_high = np.array([a_h_max_m])
            self.assist_default = np.array([cfg["a_h_m"]])
            self.assist_more_help = (-1.0,)   # a narrower human-dominant region is more help

    # -- episode metrics (AssistEnv hooks; docs/architecture.md) --
    def summarise_diag(self, bound, blk: dict, assist) -> dict[str, float]:
        """Additive sums over one block of log rows (``blk`` = LogLayout.split of the log)."""
        n_hdr, n_rdr, n_ssr, se_r2, se_v2, n_safe = _region_sums(
            blk["cdiag"], blk["xdot"], blk["xdot_des"], _D.region, _D.e_r, _D.safety)
        return {"n_hdr": n_hdr, "n_rdr": n_rdr, "n_ssr": n_ssr, "sum_e_r2": se_r2,
                "sum_e_v2": se_v2, "safety_stop_events": n_safe}

    def finalise_diag(self, bound, sums: dict, n: int, dt: float) -> dict[str, float]:
        """Episode summary: Zhang & Cheah's RMS e_r, e_v (Table I), time per region, events."""
        n = max(int(n), 1)
        u = unit_suffix(bound.plant.coord_unit)
        return {f"rms_region_error_{u}": math.sqrt(sums.get("sum_e_r2", 0.0) / n),
                f"rms_velocity_error_{u}_per_s": math.sqrt(sums.get("sum_e_v2", 0.0) / n),
                "time_frac_human_dominant": sums.get("n_hdr", 0.0) / n,
                "time_frac_robot_dominant": sums.get("n_rdr", 0.0) / n,
                "time_frac_safety_stop": sums.get("n_ssr", 0.0) / n,
                "safety_stop_events": sums.get("safety_stop_events", 0.0)}

    def radii(self, a_h: float | None = None, a: float | None = None) -> tuple[float, float]:
        """(a_i, a_r) in metres for the current parameters."""
        c = self.cfg
        return region_radii(c["k1"], c["a"] if a is None else a,
                            c["a_h_m"] if a_h is None else a_h, c["p"], c["kp_length_unit_m"])

    def _n_theta(self, plant) -> int:
        return len(plant.theta())

    def param_array(self, plant) -> np.ndarray:
        m = plant.dim
        if not 1 <= m <= 4:
            raise ValueError(f"RegionController: the kernels hold the reference in scalars for "
                             f"interaction dimensions 1 to 4; plant {plant.name} has {m}")
        c = self.cfg
        nth = self._n_theta(plant)
        Ks = np.broadcast_to(np.asarray(c["K_s"], float), (m,))
        xi = np.zeros(m) if self.x_i is None else np.asarray(self.x_i, float)
        if xi.shape != (m,):
            raise ValueError(f"RegionController: x_i needs {m} values for plant {plant.name}, got {xi.shape}")
        L = np.asarray(c["L"], float)
        if L.ndim == 0:
            L = np.full(nth, float(L))
        if L.shape != (nth,):
            raise ValueError(f"RegionController: L must be a scalar or {nth} values for plant "
                             f"{plant.name}, got shape {L.shape}")
        return Layout(REGION_PARAMS, m=m, n_theta=nth).pack(dict(
            m=m, k1=c["k1"], a=c["a"], alpha=c["alpha"], p=c["p"], neg_ln_u_star=self._lnu,
            h_t=c["h_t"], beta=c["beta"], sigma=c["sigma"], w_s=c["w_s"],
            kp_length_unit_m=c["kp_length_unit_m"], modifier_damping=self.modifier_damping,
            interaction=1.0 if self.interaction else 0.0, n_theta=nth,
            band_speed_cap=self.band_caps[0], band_accel_cap=self.band_caps[1],
            hdr_speed_weight=self.hdr_speed_weight, K_s=Ks, x_i=xi, L=L))

    def assistance(self, plant) -> Assistance:
        # a_h is a length in the plant's coordinates: rad on a joint-space plant
        units = self.assist_units if self.adjust_width else (plant.coord_unit,)
        return Assistance(self.assist_names, units, self.assist_low, self.assist_high,
                          self.assist_default, self.assist_more_help)

    def diag_names_for(self, plant) -> tuple[str, ...]:
        return DIAG_NAMES

    def initial_memory(self, plant, s0) -> np.ndarray:
        nth = self._n_theta(plant)
        th0 = self.cfg["theta0"]
        if nth == 0:
            theta = np.zeros(0)
        elif isinstance(th0, str):
            if th0 not in ("model", "zeros"):
                raise ValueError(f"RegionController: theta0 must be 'model', 'zeros' or an array, "
                                 f"got {th0!r}")
            theta = np.asarray(plant.theta(), float) if th0 == "model" else np.zeros(nth)
        else:
            theta = np.asarray(th0, float)
            if theta.shape != (nth,):
                raise ValueError(f"RegionController: theta0 needs {nth} values, got {theta.shape}")
        return Layout(REGION_MEM, n_theta=nth).pack(dict(theta_hat=theta, prev_region=-1.0))
