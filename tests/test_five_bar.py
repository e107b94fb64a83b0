"""Five-bar + arm plant (peng): energy, Lagrange, skew symmetry, Jacobians, MuJoCo."""
import mujoco
import numpy as np
import pytest

from rehab_envs.core.kernel import LogLayout, rk4_step
from rehab_envs.plants import five_bar as fb
from rehab_envs.tasks.circle import PengCircle

PLANT = fb.FiveBar()
P = PLANT.param_array()
RNG = np.random.default_rng(0)


def workspace_points(n=25):
    """Random handle positions around Peng's circle (inside the workspace)."""
    pts = []
    while len(pts) < n:
        x = np.array([RNG.uniform(-0.18, 0.18), RNG.uniform(0.22, 0.58)])
        if PLANT.contains(x):
            pts.append(x)
    return pts


def D_of(x, v=np.zeros(2)):
    return fb.task_dynamics(np.asarray(x, float), np.asarray(v, float), P)[0]


def dDdt(x, v, h=1e-6):
    return sum((D_of(x + h * e) - D_of(x - h * e)) / (2 * h) * v[k]
               for k, e in enumerate(np.eye(2)))


def test_table_i_parameters_are_the_papers():
    links = fb.FiveBarParams().links
    assert [ln.length_m for ln in links] == [0.3, 0.3, 0.4, 0.4, 0.35, 0.37]
    assert [ln.mass_kg for ln in links] == [0.629, 0.629, 0.815, 0.815, 1.96, 1.54]
    assert [ln.inertia_kgm2 for ln in links] == [0.0047, 0.0047, 0.0109, 0.0109, 0.025, 0.046]
    assert [ln.com_m for ln in links] == [0.15, 0.15, 0.2, 0.2, 0.15, 0.25]
    assert fb.FiveBarParams().bases()[:2].tolist() == [[-0.06, 0.0], [0.06, 0.0]]


@pytest.mark.parametrize("x", workspace_points(10))
def test_kinetic_energy_equals_sum_over_six_links(x):
    v = RNG.normal(size=2)
    D = D_of(x, v)
    assert 0.5 * v @ D @ v == pytest.approx(fb.link_kinetic_energy(x, v, P), rel=1e-12)
    assert np.allclose(D, D.T, atol=1e-12) and np.all(np.linalg.eigvalsh(D) > 0)


@pytest.mark.parametrize("x", workspace_points(10))
def test_coriolis_matches_task_space_lagrange_equations(x):
    """Ĉẋ = dD̂/dt ẋ − ½ ∇ₓ(ẋᵀ D̂ ẋ), by central differences (rel. tol 1e-6)."""
    v = RNG.normal(size=2)
    C = fb.task_dynamics(x, v, P)[1]
    h = 1e-6
    grad = np.array([(v @ D_of(x + h * e) @ v - v @ D_of(x - h * e) @ v) / (2 * h)
                     for e in np.eye(2)])
    lagrange = dDdt(x, v) @ v - 0.5 * grad
    assert np.allclose(C @ v, lagrange, rtol=1e-6, atol=1e-7 * np.abs(lagrange).max())


@pytest.mark.parametrize("x", workspace_points(10))
def test_dD_minus_2C_is_skew(x):
    v = RNG.normal(size=2)
    N = dDdt(x, v) - 2.0 * fb.task_dynamics(x, v, P)[1]
    assert np.allclose(N + N.T, 0.0, atol=1e-6 * np.abs(N).max())


@pytest.mark.parametrize("x", workspace_points(8))
def test_jacobians_match_finite_differences(x):
    h = 1e-7
    q = fb.joint_angles(x, P)
    for i, (ka, kb) in enumerate(fb._BRANCH_LINKS):
        la, lb = PLANT.params.links[ka].length_m, PLANT.params.links[kb].length_m
        base = PLANT.params.bases()[i]

        def fk(qq):
            return base + la * np.array([np.cos(qq[0]), np.sin(qq[0])]) + lb * np.array(
                [np.cos(qq[0] + qq[1]), np.sin(qq[0] + qq[1])])

        assert np.allclose(fk(q[i]), x, atol=1e-12)  # IK round trip
        J_fd = np.column_stack([(fk(q[i] + h * e) - fk(q[i] - h * e)) / (2 * h) for e in np.eye(2)])
        J = fb.as_matrix(fb.branch_jacobian(*fb.branch_geometry(x[0], x[1], P, i), la, lb))
        assert np.allclose(J, J_fd, atol=1e-7)
    # J_r (eqs 23-25, corrected A) against d(motor angles)/dX and against the branch Jacobians
    dth = np.column_stack([(fb.joint_angles(x + h * e, P)[:2, 0] - fb.joint_angles(x - h * e, P)[:2, 0])
                           / (2 * h) for e in np.eye(2)])
    Jr = fb.robot_jacobian(x, P)
    assert np.allclose(Jr, np.linalg.inv(dth), rtol=1e-6, atol=1e-8)


def test_elbows_are_on_the_documented_sides():
    x = np.array([0.0, 0.4])
    q = fb.joint_angles(x, P)
    elbows = [PLANT.params.bases()[i] + PLANT.params.links[ka].length_m
              * np.array([np.cos(q[i, 0]), np.sin(q[i, 0])])
              for i, (ka, _) in enumerate(fb._BRANCH_LINKS)]
    assert elbows[0][0] < -0.06 and elbows[1][0] > 0.06   # five-bar elbows out
    assert elbows[2][0] > 0.0                             # patient's elbow on +x side


@pytest.mark.parametrize("x", workspace_points(6))
def test_regressor_is_linear_in_base_parameters(x):
    s = np.concatenate([x, RNG.normal(size=2)])
    v, a = RNG.normal(size=2), RNG.normal(size=2)
    D, C = fb.task_dynamics(s[:2], s[2:], P)
    Y = fb.regressor(s, v, a, P)
    assert np.allclose(Y @ PLANT.theta(), D @ a + C @ v, rtol=1e-10, atol=1e-12)
    # leaving the arm out of the model = zeroing its three base parameters
    Ph = PLANT.model_param_array(exclude_human=True)
    Dh, Ch = fb.task_dynamics(s[:2], s[2:], Ph)
    assert np.allclose(Y @ PLANT.theta(exclude_human=True), Dh @ a + Ch @ v, atol=1e-12)


def test_peng_circle_is_inside_the_workspace():
    PengCircle().check_workspace(PLANT)
    assert not PLANT.contains([0.0, 0.95])       # beyond the robot's reach
    assert not PLANT.contains([0.0, 0.05])       # robot branches folded


def test_bad_parameters_are_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="elbow_signs"):
        fb.FiveBar(elbow_signs=(1.0, 1.0, 0.5))
    with pytest.raises(ValueError, match="allowed fields"):
        fb.FiveBar(shoulder=(0, 1))
    with pytest.raises(ValueError, match="motor_torque_limit_nm"):
        fb.FiveBar(motor_torque_limit_nm=-1)
    with pytest.raises(ValueError, match="outside the workspace"):
        PLANT.initial_state([0.0, 2.0], [0.0, 0.0])


# ---- MuJoCo cross-checks -----------------------------------------------------------------
@pytest.mark.parametrize("x", workspace_points(4))
def test_mujoco_mass_matrix_and_bias_equal_the_branch_dynamics(x):
    """MuJoCo's open-tree M is block-diagonal with blocks D_i in (θ_i, φ_i); bias = C_i q̇_i."""
    model = PLANT.mujoco_model()
    data = mujoco.MjData(model)
    v = RNG.normal(size=2)
    PLANT.mujoco_reset(model, data, np.concatenate([x, v]))
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    for i, (ka, kb) in enumerate(fb._BRANCH_LINKS):
        la, lsa, ma, ia = (getattr(PLANT.params.links[ka], f) for f in
                           ("length_m", "com_m", "mass_kg", "inertia_kgm2"))
        _, lsb, mb, ib = (getattr(PLANT.params.links[kb], f) for f in
                          ("length_m", "com_m", "mass_kg", "inertia_kgm2"))
        u1x, u1y, u2x, u2y = fb.branch_geometry(x[0], x[1], P, i)
        qd = data.qvel[2 * i:2 * i + 2]
        Di, Ci = fb.branch_dynamics(u1x * u2x + u1y * u2y, u1x * u2y - u1y * u2x, qd[0], qd[1],
                                    la, lsa, ma, ia, lsb, mb, ib)
        assert np.allclose(M[2 * i:2 * i + 2, 2 * i:2 * i + 2], fb.as_matrix(Di), rtol=1e-5)
        assert np.allclose(data.qfrc_bias[2 * i:2 * i + 2], fb.as_matrix(Ci) @ qd, rtol=1e-5,
                           atol=1e-9)


def test_mujoco_and_analytic_trajectories_agree():
    """Same torques and hand force for 0.5 s: handle paths agree within 0.5 mm.

    Measured: max difference ≈ 0.05 mm over a 0.2 m motion, connect-constraint violation
    ≈ 4e-5 mm (solref 2 ms): MuJoCo's soft constraints are the whole difference.
    """
    model = PLANT.mujoco_model()
    data = mujoco.MjData(model)
    s = PLANT.initial_state([0.05, 0.42], [0.3, -0.2])
    PLANT.mujoco_reset(model, data, s)
    sa = s.copy()
    worst = viol = 0.0
    dt = model.opt.timestep
    for k in range(500):
        t = k * dt
        u = np.array([0.5 + 0.2 * np.sin(5 * t), -0.3])
        f_h = np.array([1.0 + np.cos(4 * t), 2.0])
        sa = rk4_step(fb.deriv, sa, u, f_h, P, dt)
        PLANT.mujoco_apply(model, data, u, f_h)
        mujoco.mj_step(model, data)
        worst = max(worst, np.linalg.norm(PLANT.mujoco_state(model, data)[:2] - sa[:2]))
        viol = max(viol, np.abs(data.efc_pos[:data.nefc]).max())
    assert np.linalg.norm(sa[:2] - s[:2]) > 0.05      # it really moved
    assert worst < 5e-4, f"max handle difference {worst * 1e3:.3f} mm"
    assert viol < 1e-5, f"constraint violation {viol * 1e3:.4f} mm"


def test_log_layout_width_matches_components():
    lay = LogLayout(m=2, n_u=2, n_cdiag=2, n_pdiag=0)
    # t, 10 m-blocks (x, ẋ, 3 des, f_h, f_meas, F_cmd, F_eff, G_model), u, cdiag
    assert lay.width == 1 + 10 * 2 + 2 + 2
    assert lay.slices()["F_eff"] == slice(17, 19)
    assert lay.slices()["G_model"] == slice(19, 21)


def test_the_fast_deriv_is_the_matrix_form_to_rounding():
    """``deriv`` (fewest operations) against ``deriv_reference`` (D̂, Ĉ, J_r as matrices)
    at random states across the workspace, and the out-parameter form writes in place."""
    plant = fb.FiveBar()
    p = plant.param_array()
    rng = np.random.default_rng(3)
    n = 0
    while n < 200:
        x0 = np.array([rng.uniform(-0.15, 0.15), rng.uniform(0.3, 0.6)])
        if not plant.contains(x0):
            continue
        n += 1
        s = np.concatenate([x0, rng.normal(0.0, 0.5, 2)])
        u, f = rng.normal(0.0, 2.0, 2), rng.normal(0.0, 10.0, 2)
        ref = fb.deriv_reference(s, u, f, p)
        out = np.full(4, np.nan)
        assert fb.deriv(s, u, f, p, out) is out
        np.testing.assert_allclose(out, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_the_bare_rk4_prototype_has_the_plants_equations():
    """benchmarks/bare_rk4.py's five-bar acceleration is ``deriv``'s with τ = J_rᵀ F, f_h = 0."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import bare_rk4
    p = fb.FiveBar().param_array()
    s = np.array([0.02, 0.47, 0.3, -0.2])
    F = np.array([4.0, -2.5])
    tau = fb.robot_jacobian(s[:2], p).T @ F
    a = bare_rk4._fb_accel(s[0], s[1], s[2], s[3], F[0], F[1], bare_rk4.five_bar_params(p))
    np.testing.assert_allclose(a, fb.deriv(s, tau, np.zeros(2), p)[2:], rtol=1e-10)
