"""Issue 14: exact pins of the AAN kernel's equations (chen eqs 10, 21, 32-35).

Each test calls ``aan_control`` once on hand-chosen numbers and compares with values
derived by hand from the equations (worked out in the comments), so that a perturbed sign,
clamp or gain in the kernel fails here. They complement tests/test_aan.py, whose
closed-loop checks let e.g. a flipped Coriolis sign in the reference model (eq 10) or a
wider boundary-layer clamp survive (benchmarks/mutation.py).

Common numbers (m = 2): ``D = [[2, 1], [1, 1]]`` (det 1, so ``D⁻¹ = [[1, −1], [−1, 2]]``),
dt = 1e-3 s; a plant stub in radians whose F/T sensors exclude gravity (τ_hs = f_meas).
"""
import numpy as np
import pytest

from rehab_envs.controllers.aan import AANController, aan_control

DT = 1e-3
M = 2
D = np.array([[2.0, 1.0], [1.0, 1.0]])
D_INV = np.array([[1.0, -1.0], [-1.0, 2.0]])


class _Plant:
    dim = M
    coord_unit = "rad"
    measured_force_includes_gravity = False
    viscous_friction = 0.0


def _call(cp, x, xd, C, G, des, f_meas, assist, mem):
    return aan_control(0.0, x, xd, D, C, G, np.zeros((M, 0)), des, f_meas,
                       np.asarray(assist, float), cp, mem, DT)


def test_inverse_is_exact():
    np.testing.assert_array_equal(D @ D_INV, np.eye(M))


# ------------------------------------------------------------------ eq 10 / 21: reference
# x = [0.1, 0.2], ẋ = [0.5, −1], C = [[0.3, −0.2], [0.5, 0.1]], B_ref = diag(0.2, 0.3),
# τ_hs = f_meas = [1, 2], K_g = [1.5, 0.5]:
#   C ẋ   = [0.3·0.5 + 0.2, 0.25 − 0.1]          = [0.35, 0.15]
#   B ẋ   = [0.1, −0.3]
#   K_g τ = [1.5, 1.0]
#   rhs   = K_g τ − C ẋ − B ẋ                    = [1.05, 1.15]
#   D⁻¹ rhs = [1.05 − 1.15, −1.05 + 2·1.15]      = [−0.10, 1.25]   (free-arm θ̈*)
# (with +C ẋ instead: rhs = [1.75, 1.45], D⁻¹ rhs = [0.30, 1.15])
X = np.array([0.1, 0.2])
XD = np.array([0.5, -1.0])
C = np.array([[0.3, -0.2], [0.5, 0.1]])
G = np.array([0.4, -0.7])
F_MEAS = np.array([1.0, 2.0])
KG = np.array([1.5, 0.5])
FREE_ACC = np.array([-0.10, 1.25])
# desired state for the assist torque (eq 19, ω_a = 1, M_a = I): θ_d, θ̇_d, θ̈_d
DES = np.array([0.3, -0.1, 0.2, -0.5, 1.0, -2.0])
# τ_a/m_a = θ̈_d + (θ_d − θ*) + 2(θ̇_d − θ̇*) with θ* = x, θ̇* = ẋ:
#   [1 + 0.2 + 2·(−0.3), −2 − 0.3 + 2·0.5] = [0.6, −1.3]
ASSIST_ACC = np.array([0.6, -1.3])


def _reference_ctrl():
    c = AANController(mode="continuous", switch="off", ref_viscous=[0.2, 0.3], dim=M)
    return c.param_array(_Plant())


def test_reference_model_eq10_with_no_assist_weight():
    """K_s = 0 (w = 0): one forward-Euler step moves θ̇* by dt·D⁻¹(K_g τ_hs − Cẋ − Bẋ) and θ*
    by dt·θ̇*(old), exactly; the robot then applies F = D θ̈* + Cẋ + G − τ_hs (s = 0, so no
    switching term) = K_g τ − Bẋ + G − τ = [0.8, −1.4]."""
    cp = _reference_ctrl()
    mem = np.concatenate([X, XD])
    F, diag = _call(cp, X, XD, C, G, DES, F_MEAS, np.concatenate([KG, [0.0]]), mem)
    np.testing.assert_array_equal(diag[:M], [0.0, 0.0])                       # K_s = 0
    np.testing.assert_allclose((mem[M:] - XD) / DT, FREE_ACC, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose((mem[:M] - X) / DT, XD, rtol=1e-9)
    np.testing.assert_allclose(F, [0.8, -1.4], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(diag[4 * M:5 * M], [0.0, 0.0], atol=0)          # s_r = 0


def test_reference_model_coriolis_term_enters_with_minus_sign():
    """Doubling C adds −dt·D⁻¹Cẋ to θ̇*'s step (Cẋ = [0.35, 0.15] → D⁻¹Cẋ = [0.2, −0.05]):
    the Coriolis/centrifugal term is *subtracted* in eq 10 (θ̈* = D⁻¹[K_g τ − Cẋ − F_h])."""
    cp = _reference_ctrl()
    steps = []
    for scale in (1.0, 2.0):
        mem = np.concatenate([X, XD])
        _call(cp, X, XD, scale * C, G, DES, F_MEAS, np.concatenate([KG, [0.0]]), mem)
        steps.append((mem[M:] - XD) / DT)
    np.testing.assert_allclose(steps[1] - steps[0], -np.array([0.2, -0.05]), rtol=1e-9,
                               atol=1e-9)


@pytest.mark.parametrize("w", [0.25, 1.0])
def test_reference_blends_free_arm_and_assist_eq21(w):
    """Eq 21 as printed, K_s = w I: θ̈* = (1 − w) D⁻¹[…] + w τ_a/m_a."""
    cp = _reference_ctrl()
    mem = np.concatenate([X, XD])
    _, diag = _call(cp, X, XD, C, G, DES, F_MEAS, np.concatenate([KG, [w]]), mem)
    np.testing.assert_array_equal(diag[:M], [w, w])
    np.testing.assert_allclose(diag[3 * M:4 * M], ASSIST_ACC, rtol=1e-12)     # τ_a, M_a = I
    np.testing.assert_allclose((mem[M:] - XD) / DT, (1 - w) * FREE_ACC + w * ASSIST_ACC,
                               rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------- eqs 32-35: robot tracking
# No patient force, C = G = 0, B = 0, w = 0, so θ̈* = D⁻¹·0 = 0 and
#   F = D (λ e_r2 + ρ sat(s/φ)),   s = λ e_r1 + e_r2,   e_r1 = θ* − x, e_r2 = θ̇* − ẋ.
LAM, RHO, PHI = 2.0, 5.0, 0.1


def _tracking(e1, e2, phi=PHI):
    c = AANController(mode="continuous", switch="off", lam_per_s=LAM, rho=RHO, phi=phi,
                      ref_viscous=0.0, dim=M)
    cp = c.param_array(_Plant())
    x, xd = np.array([0.2, -0.4]), np.array([0.3, 0.1])
    mem = np.concatenate([x + e1, xd + e2])
    F, diag = _call(cp, x, xd, np.zeros((M, M)), np.zeros(M), np.zeros(3 * M), np.zeros(M),
                    np.array([1.0, 1.0, 0.0]), mem)
    return F, diag[4 * M:5 * M]


def test_switching_term_saturates_at_plus_and_minus_rho():
    """s ≫ φ on coordinate 0 (s = 2·0.5 + 0.1 = 1.1 = 11 φ) and s ≪ −φ on coordinate 1
    (s = 2·(−0.4) − 0.2 = −1.0): sat(s/φ) = ±1 exactly, so u = λ e_r2 ± ρ and
    F = D [2·0.1 + 5, 2·(−0.2) − 5] = D [5.2, −5.4] = [5.0, −0.2]."""
    F, s = _tracking(np.array([0.5, -0.4]), np.array([0.1, -0.2]))
    np.testing.assert_allclose(s, [1.1, -1.0], rtol=1e-12)
    np.testing.assert_allclose(F, D @ [5.2, -5.4], rtol=1e-12)
    np.testing.assert_allclose(F, [5.0, -0.2], rtol=1e-12, atol=1e-12)


def test_switching_term_is_linear_inside_the_boundary_layer():
    """|s| < φ: sat(s/φ) = s/φ. s = [0.05, −0.025] (e_r1 = [0.02, −0.01], e_r2 = [0.01,
    −0.005]): u = λ e_r2 + ρ s/φ = [0.02 + 2.5, −0.01 − 1.25] = [2.52, −1.26]."""
    F, s = _tracking(np.array([0.02, -0.01]), np.array([0.01, -0.005]))
    np.testing.assert_allclose(s, [0.05, -0.025], rtol=1e-12)
    np.testing.assert_allclose(F, D @ [2.52, -1.26], rtol=1e-12)


def test_pure_sign_law_without_boundary_layer():
    """φ = 0: sgn(s), even for |s| far below the layer width used above (s = ±0.005)."""
    F, s = _tracking(np.array([0.002, -0.002]), np.array([0.001, -0.001]), phi=0.0)
    np.testing.assert_allclose(s, [0.005, -0.005], rtol=1e-12)
    np.testing.assert_allclose(F, D @ [0.002 + RHO, -0.002 - RHO], rtol=1e-12)


def test_missing_assist_weight_defaults_to_full_assist():
    """An action of K_g alone (length m, no weight) means w = 1: with switch="off" K_s = I
    exactly (a weight outside [0, 1] would over-assist) and θ̈* = τ_a/m_a (eq 21)."""
    cp = _reference_ctrl()
    mem = np.concatenate([X, XD])
    _, diag = _call(cp, X, XD, C, G, DES, F_MEAS, KG, mem)
    np.testing.assert_array_equal(diag[:M], [1.0, 1.0])
    np.testing.assert_allclose((mem[M:] - XD) / DT, ASSIST_ACC, rtol=1e-9, atol=1e-9)
