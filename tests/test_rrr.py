"""RRR arm of zhang2015 §V-A: convention, energy, finite differences, skew, regressor, MuJoCo."""
import mujoco
import numpy as np
import pytest

from rehab_envs.core.components import Plant
from rehab_envs.plants import rrr
from rehab_envs.plants.rrr import RRR, RRRParams

PLANT = RRR()
P = PLANT.param_array()
TH = PLANT.theta()
H = 1e-6


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 3)
        J = rrr.jacobian(q, P)
        if abs(np.linalg.det(J)) > 0.02:      # away from singular poses
            out.append((q, rng.normal(0, 1.5, 3)))
    return out


def test_paper_initial_position():
    """q0 = [2.3, 2.7, 1.2] rad ↦ x0 = [0.5430, 0.3698, 0.6078] m, ‖x0 − x_des(0)‖ = 0.3366 m."""
    x0 = rrr.forward_kinematics(np.array(RRR.paper_q0_rad), P)
    np.testing.assert_allclose(x0, [0.5430, 0.3698, 0.6078], atol=5e-5)
    xdes0 = np.full(3, 0.5) + 0.3 * np.ones(3) / np.sqrt(3)
    assert abs(np.linalg.norm(x0 - xdes0) - 0.3366) < 5e-5


def test_closed_form_forward_kinematics():
    for q, _ in _random_states(5, 1):
        rho = 0.5 * np.cos(q[1]) + 0.5 * np.cos(q[1] + q[2])
        ref = [rho * np.cos(q[0]), 0.5 + 0.5 * np.sin(q[1]) + 0.5 * np.sin(q[1] + q[2]),
               -rho * np.sin(q[0])]
        np.testing.assert_allclose(rrr.forward_kinematics(q, P), ref, atol=1e-14)


def test_inverse_kinematics_roundtrip_paper_branch():
    q0 = np.array(RRR.paper_q0_rad)
    q = rrr.inverse_kinematics(rrr.forward_kinematics(q0, P), PLANT.params)
    np.testing.assert_allclose(q, q0, atol=1e-12)
    s = PLANT.initial_state(rrr.forward_kinematics(q0, P), np.array([0.1, -0.2, 0.05]))
    x, xd = rrr.observe(s, P)
    np.testing.assert_allclose(xd, [0.1, -0.2, 0.05], atol=1e-12)
    with pytest.raises(ValueError, match="outside the workspace"):
        PLANT.initial_state(np.array([2.0, 0.5, 0.0]), np.zeros(3))


@pytest.mark.parametrize("k", range(4))
def test_energy_matches_link_sum(k):
    """½ q̇ᵀMq̇ = ½ ẋᵀD̂ẋ = Σ ½ m|v_COM|² + ½ I|ω|² (COM velocities by finite differences)."""
    q, qd = _random_states(4, 2)[k]
    M, _, _ = rrr.joint_dynamics(q, qd, P)
    ke = rrr.link_kinetic_energy(q, qd, PLANT.params)
    assert abs(0.5 * qd @ M @ qd - ke) < 1e-7 * max(ke, 1.0)
    x, xd, D, C, G = rrr.model(np.r_[q, qd], P)
    assert abs(0.5 * xd @ D @ xd - ke) < 1e-7 * max(ke, 1.0)


def test_jacobian_and_its_derivative_by_finite_differences():
    for q, qd in _random_states(5, 3):
        J = rrr.jacobian(q, P)
        Jfd = np.column_stack([(rrr.forward_kinematics(q + H * e, P)
                                - rrr.forward_kinematics(q - H * e, P)) / (2 * H) for e in np.eye(3)])
        np.testing.assert_allclose(J, Jfd, atol=1e-8)
        Jd = rrr.jacobian_and_rate(q, qd, P)[1]
        Jdfd = (rrr.jacobian(q + H * qd, P) - rrr.jacobian(q - H * qd, P)) / (2 * H)
        np.testing.assert_allclose(Jd, Jdfd, atol=1e-7)


def test_closed_form_dynamics_match_the_general_serial_chain():
    """The hot-path closed form equals the per-link (Newton–Euler) reference: M, C q̇, g,
    the regressor with θ, and (for a model-error θ) still both linear in θ."""
    rng = np.random.default_rng(11)
    for q, qd in _random_states(5, 10):
        M, C, g = rrr.joint_dynamics(q, qd, P)
        Mr, Cr, gr = rrr.joint_dynamics_ne(q, qd, P)
        np.testing.assert_allclose(M, Mr, atol=1e-12)
        np.testing.assert_allclose(C @ qd, Cr @ qd, atol=1e-12)
        np.testing.assert_allclose(g, gr, atol=1e-12)
        qr, qrr = rng.normal(size=3), rng.normal(size=3)
        th = TH * rng.uniform(0.5, 1.5, TH.shape)
        pe = PLANT.model_param_array(theta=th)
        np.testing.assert_allclose(rrr.joint_regressor(q, qd, qr, qrr, pe) @ th,
                                   rrr.joint_regressor_ne(q, qd, qr, qrr, pe) @ th
                                   + (rrr.joint_dynamics(q, qd, pe)[1] - rrr.joint_dynamics_ne(q, qd, pe)[1]) @ qr,
                                   atol=1e-10)
        J, Jd = rrr.jacobian_and_rate(q, qd, P)
        np.testing.assert_allclose(J, rrr._jacobians(q, qd, P)[6], atol=1e-12)
        np.testing.assert_allclose(Jd, rrr._jacobians(q, qd, P)[7], atol=1e-12)


@pytest.mark.parametrize("dyn", ["joint_dynamics", "joint_dynamics_ne"])
def test_mdot_minus_2c_is_skew_and_coriolis_is_lagrangian(dyn):
    jd = getattr(rrr, dyn)
    for q, qd in _random_states(5, 4):
        M, C, g = jd(q, qd, P)
        Md = (jd(q + H * qd, qd, P)[0] - jd(q - H * qd, qd, P)[0]) / (2 * H)
        S = Md - 2 * C
        assert np.abs(S + S.T).max() < 1e-7
        # Lagrange: C q̇ = Ṁ q̇ − ∂(½ q̇ᵀ M q̇)/∂q
        dT = np.array([(qd @ jd(q + H * e, qd, P)[0] @ qd
                        - qd @ jd(q - H * e, qd, P)[0] @ qd) / (4 * H) for e in np.eye(3)])
        np.testing.assert_allclose(C @ qd, Md @ qd - dT, atol=1e-7)
        # gravity = ∂U/∂q with U = Σ m g y_COM (y up)
        def U(qq):
            Pj, _, E, _ = rrr.frames(qq, P)
            return sum(9.81 * 2.0 * (Pj[i, 1] + 0.25 * E[i, 1]) for i in range(3))
        gfd = np.array([(U(q + H * e) - U(q - H * e)) / (2 * H) for e in np.eye(3)])
        np.testing.assert_allclose(g, gfd, atol=1e-7)


def test_task_space_skew():
    """Ḋ − 2Ĉ is skew in interaction coordinates too (what the region controller's V needs)."""
    for q, qd in _random_states(4, 5):
        s = np.r_[q, qd]
        _, xd, D, C, _ = rrr.model(s, P)
        sdot = rrr.deriv(s, np.zeros(3), np.zeros(3), P)
        Dd = (rrr.model(s + H * sdot, P)[2] - rrr.model(s - H * sdot, P)[2]) / (2 * H)
        S = Dd - 2 * C
        assert np.abs(S + S.T).max() < 1e-6 * max(1.0, np.abs(D).max())


def test_regressors_are_linear_in_theta():
    """Y_d θ = M q̈_r + (½Ṁ+S) q̇_r + g and Y θ = D̂ a + Ĉ v + Ĝ on random states."""
    rng = np.random.default_rng(6)
    for q, qd in _random_states(6, 6):
        qr, qrr = rng.normal(size=3), rng.normal(size=3)
        M, C, g = rrr.joint_dynamics(q, qd, P)
        np.testing.assert_allclose(rrr.joint_regressor(q, qd, qr, qrr, P) @ TH, M @ qrr + C @ qr + g,
                                   atol=1e-10)
        v, a = rng.normal(size=3), rng.normal(size=3)
        s = np.r_[q, qd]
        _, _, D, Cx, G = rrr.model(s, P)
        np.testing.assert_allclose(rrr.regressor(s, v, a, P) @ TH, D @ a + Cx @ v + G,
                                   atol=1e-8 * max(1.0, np.abs(D).max()))
    # the model follows θ in model_p: another θ gives the other model
    th2 = TH * 1.3
    mp = PLANT.model_param_array(theta=th2)
    s = np.r_[_random_states(1, 7)[0][0], np.zeros(3)]
    v, a = np.ones(3), np.ones(3)
    _, _, D, Cx, G = rrr.model(s, mp)
    np.testing.assert_allclose(rrr.regressor(s, v, a, mp) @ th2, D @ a + Cx @ v + G, atol=1e-8)


def test_actuate_limits_and_effective_force():
    s = PLANT.state_from_joints(RRR.paper_q0_rad)
    F = np.array([3.0, -2.0, 1.0])
    tau, Fe = rrr.actuate(s, F, P)
    np.testing.assert_allclose(tau, rrr.jacobian(s[:3], P).T @ F, atol=1e-12)
    np.testing.assert_allclose(Fe, F, atol=1e-10)
    tau, Fe = rrr.actuate(s, 1e5 * F, P)
    assert np.abs(tau).max() == pytest.approx(PLANT.params.torque_limit_nm)
    np.testing.assert_allclose(rrr.jacobian(s[:3], P).T @ Fe, tau, atol=1e-8)


def test_forward_dynamics_inverts_the_model():
    rng = np.random.default_rng(8)
    for q, qd in _random_states(3, 8):
        s = np.r_[q, qd]
        tau, fh = rng.normal(size=3), rng.normal(size=3)
        qdd = rrr.deriv(s, tau, fh, P)[3:]
        M, C, g = rrr.joint_dynamics(q, qd, P)
        np.testing.assert_allclose(M @ qdd + C @ qd + g, tau + rrr.jacobian(q, P).T @ fh, atol=1e-9)


def test_contains_and_protocol():
    assert isinstance(PLANT, Plant)
    assert PLANT.contains(np.array([0.5, 0.5, 0.5]))
    assert not PLANT.contains(np.array([0.0, 0.5, 1.2]))      # out of reach
    assert not PLANT.contains(np.array([0.0, 0.9, 0.005]))    # on the joint-1 axis
    assert not PLANT.contains(np.array([0.0, 0.5, 0.005]))    # folded (at the shoulder)
    assert not PLANT.contains(np.array([np.nan, 0.5, 0.5]))


@pytest.mark.parametrize("lengths", [(0.5, 0.5, 0.5), (0.5, 0.6, 0.3)])
def test_contains_is_the_reachable_set_away_from_singular_poses(lengths):
    """Against joint space, not the formula: a point is inside iff inverse kinematics reaches
    it with |sin q3| and ρ (det J = l2 l3 sin q3 · ρ) away from zero by the margin's worth —
    i.e. its distance d from joint 2 has |l2 − l3| + mg ≤ d ≤ l2 + l3 − mg and it is mg from
    the joint-1 axis. Checked on random points and on both sides of each boundary."""
    plant = RRR(lengths_m=lengths)
    l1, l2, l3 = lengths
    mg = plant.params.workspace_margin_m
    p = plant.param_array()
    rng = np.random.default_rng(4)
    inside = 0
    for x in rng.uniform([-1.2, -0.7, -1.2], [1.2, 1.7, 1.2], size=(4000, 3)):
        if plant.contains(x):
            inside += 1
            q = rrr.inverse_kinematics(x, plant.params)
            np.testing.assert_allclose(rrr.forward_kinematics(q, p), x, atol=1e-9)
            assert abs(np.linalg.det(rrr.jacobian(q, p))) > 0.0
        else:
            d = np.linalg.norm(x - [0.0, l1, 0.0])
            assert not (abs(l2 - l3) + mg <= d <= l2 + l3 - mg) or np.hypot(x[0], x[2]) < mg
    assert 200 < inside < 3800
    # boundaries along a ray from joint 2 and toward the joint-1 axis (1 µm either side)
    ray = np.array([0.6, 0.0, -0.8])
    for d, want in ((l2 + l3 - mg - 1e-6, True), (l2 + l3 - mg + 1e-6, False),
                    (abs(l2 - l3) + mg + 1e-6, True), (abs(l2 - l3) + mg - 1e-6, False)):
        assert plant.contains(np.array([0.0, l1, 0.0]) + d * ray) is want, d
    for r, want in ((mg + 1e-6, True), (mg - 1e-6, False)):
        assert plant.contains(np.array([r, l1 + 0.5, 0.0])) is want, r


@pytest.mark.parametrize("kw, match", [(dict(lengths_m=(0.5, 0.5)), "lengths_m"),
                                       (dict(masses_kg=(-1, 2, 2)), "masses_kg"),
                                       (dict(torque_limit_nm=0), "torque_limit_nm"),
                                       (dict(elbow_sign=0.5), "elbow_sign")])
def test_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        RRRParams(**kw)
    with pytest.raises(ValueError, match="allowed fields"):
        RRR(nonsense=1)


def test_mjcf_from_params_and_mujoco_agreement():
    """Mass matrix, bias forces and the end-effector site agree with MuJoCo."""
    model = PLANT.mujoco_model()
    data = mujoco.MjData(model)
    assert model.nu == 3 and model.actuator_ctrlrange[0, 1] == PLANT.params.torque_limit_nm
    for q, qd in _random_states(4, 9):
        PLANT.mujoco_reset(model, data, np.r_[q, qd])
        Mmj = np.zeros((3, 3))
        mujoco.mj_fullM(model, data, Mmj)
        M, C, g = rrr.joint_dynamics(q, qd, P)
        np.testing.assert_allclose(Mmj, M, atol=1e-9)
        np.testing.assert_allclose(data.qfrc_bias, C @ qd + g, atol=1e-8)
        x, _ = rrr.observe(np.r_[q, qd], P)
        np.testing.assert_allclose(data.site_xpos[model.site("ee").id], x, atol=1e-12)

@pytest.mark.parametrize("fh, tol", [((0.0, 0.0, 0.0), 1e-8), ((1.0, -2.0, 0.5), 2e-4)])
def test_mujoco_trajectory_agreement(fh, tol):
    """0.3 s at 1 ms with constant torques (+ hand force), analytic RK4 vs MuJoCo's RK4.

    MuJoCo holds qfrc_applied = Jᵀ f_h of the step's start through its RK4 stages, the
    analytic deriv re-evaluates Jᵀ f_h per stage: with f_h ≠ 0 they differ at O(dt).
    """
    model = PLANT.mujoco_model()
    data = mujoco.MjData(model)
    s = PLANT.state_from_joints(RRR.paper_q0_rad, [0.3, -0.2, 0.4])
    u = np.array([5.0, 25.0, 8.0])
    fh = np.array(fh)
    PLANT.mujoco_reset(model, data, s)
    dt = model.opt.timestep
    for _ in range(300):
        PLANT.mujoco_apply(model, data, u, fh)
        mujoco.mj_step(model, data)
        k1 = rrr.deriv(s, u, fh, P)
        k2 = rrr.deriv(s + 0.5 * dt * k1, u, fh, P)
        k3 = rrr.deriv(s + 0.5 * dt * k2, u, fh, P)
        k4 = rrr.deriv(s + dt * k3, u, fh, P)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(PLANT.mujoco_state(model, data), s, atol=tol)


def test_the_bare_rk4_prototype_has_the_plants_equations():
    """benchmarks/bare_rk4.py's RRR q̈ is ``deriv``'s (f_h = 0), and deriv writes in place."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import bare_rk4
    p = RRR().param_array()
    s = np.array([0.3, -0.4, 0.9, 0.5, -0.2, 0.7])
    tau = np.array([0.4, -1.2, 0.8])
    out = np.full(6, np.nan)
    assert rrr.deriv(s, tau, np.zeros(3), p, out) is out
    q = bare_rk4._rrr_qdd(*s, *tau, bare_rk4.rrr_params(p))
    np.testing.assert_allclose(q, out[3:], rtol=1e-12)


def test_the_scalar_deriv_is_the_joint_space_model():
    """``deriv``'s q̈ (scalars) is M⁻¹(τ + Jᵀ f_h − C q̇ − g) of ``joint_dynamics`` (arrays)."""
    p = RRR().param_array()
    rng = np.random.default_rng(5)
    for _ in range(100):
        s = np.concatenate([rng.uniform(-1.2, 1.2, 3), rng.normal(0.0, 1.0, 3)])
        tau, f = rng.normal(0.0, 2.0, 3), rng.normal(0.0, 5.0, 3)
        M, C, g = rrr.joint_dynamics(s[:3], s[3:], p)
        J = rrr.jacobian(s[:3], p)
        qdd = np.linalg.solve(M, tau + J.T @ f - C @ s[3:] - g)
        out = rrr.deriv(s, tau, f, p)
        np.testing.assert_array_equal(out[:3], s[3:])
        np.testing.assert_allclose(out[3:], qdd, rtol=1e-9, atol=1e-12 * np.abs(qdd).max())
