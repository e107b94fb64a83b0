"""NTUH-ARM + 4-DOF arm plant (chen §II-III): kinematics, dynamics, mapping, sensors."""
import numpy as np
import pytest

from rehab_envs.plants import ntuh_arm as na

PLANT = na.NTUHArm()
P = PLANT.param_array()
RNG = np.random.default_rng(0)


def states(n=5, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = P[na.P_LO:na.P_LO + 4], P[na.P_HI:na.P_HI + 4]
    for _ in range(n):
        yield rng.uniform(lo * 0.9, hi * 0.9), rng.uniform(-1.5, 1.5, 4)


def test_home_posture_and_conventions_of_table_ii():
    """θ_h = 0: arm straight and horizontal along +y₀; θ_sv < 0 lowers it; θ_e > 0 lifts the
    forearm; shoulder at the origin, elbow at L_u, wrist at L_u + L_f."""
    lu, lf = PLANT.params.lengths()
    O, R, RB = na.frames(np.zeros(4), P)
    np.testing.assert_allclose(O[3], [0, lu, 0], atol=1e-12)
    np.testing.assert_allclose(O[4], [0, lu + lf, 0], atol=1e-12)
    O, _, _ = na.frames(np.array([0, -np.pi / 4, 0, 0]), P)
    assert O[4][2] < 0
    O, _, _ = na.frames(np.array([0, 0, 0, np.pi / 2]), P)
    np.testing.assert_allclose(O[4], [0, lu, lf], atol=1e-12)
    # at the home posture (arm horizontal) gravity loads shoulder flexion and the elbow
    G = na.gravity_torque(np.zeros(4), P)
    seg = PLANT.params.segments()
    g = PLANT.params.gravity_m_s2
    expect = g * (seg["upper_arm"]["mass_kg"] * seg["upper_arm"]["com_m"]
                  + seg["forearm_hand"]["mass_kg"] * (lu + seg["forearm_hand"]["com_m"]))
    elbow = g * seg["forearm_hand"]["mass_kg"] * seg["forearm_hand"]["com_m"]
    np.testing.assert_allclose(G, [0, expect, 0, elbow], atol=1e-12)


def test_anthropometry_from_winter_table():
    par = na.NTUHArmParams(body_height_m=1.75, body_mass_kg=80.0)
    lu, lf = par.lengths()
    assert lu == pytest.approx(0.186 * 1.75) and lf == pytest.approx(0.146 * 1.75)
    seg = par.segments()
    assert seg["upper_arm"]["mass_kg"] == pytest.approx(0.028 * 80)
    assert seg["forearm_hand"]["com_m"] == pytest.approx(0.682 * lf)
    # the cylinder's density is Dempster's
    ua = seg["upper_arm"]
    rho = ua["mass_kg"] / (np.pi * ua["radius_m"] ** 2 * lu)
    assert rho == pytest.approx(1070.0)


@pytest.mark.parametrize("kw", [dict(upper_arm_m=0.40), dict(forearm_m=0.20),
                                dict(body_height_m=2.2), dict(torque_limit_nm=(1, 2, 3)),
                                dict(cuff_position_fraction=1.5), dict(body_mass_kg=-1.0)])
def test_bad_parameters_raise(kw):
    with pytest.raises(ValueError):
        na.NTUHArm(**kw)


def test_energy_equals_sum_of_link_kinetic_energies():
    for q, qd in states(6):
        s = np.concatenate([q, qd])
        D = na.model(s, P)[2]
        ke = na.kinetic_energy_links(q, qd, P)
        assert 0.5 * qd @ D @ qd == pytest.approx(ke, rel=1e-7)


def test_mdot_minus_2c_is_skew_and_dM_matches_finite_differences():
    h = 1e-6
    for q, qd in states(6, seed=1):
        M, dM, _, _ = na.mass_matrix_and_derivs(q, P, True)
        for k in range(4):
            e = np.zeros(4)
            e[k] = h
            fd = (na.mass_matrix_and_derivs(q + e, P, False)[0]
                  - na.mass_matrix_and_derivs(q - e, P, False)[0]) / (2 * h)
            np.testing.assert_allclose(dM[k], fd, atol=1e-8)
        _, C, _ = na.arm_dynamics(q, qd, P)
        Mdot = np.einsum("kij,k->ij", dM, qd)
        N = Mdot - 2 * C
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12)
        assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


def test_gravity_is_gradient_of_potential():
    h = 1e-6
    for q, _ in states(5, seed=2):
        fd = [(na.potential_energy(q + h * e, P) - na.potential_energy(q - h * e, P)) / (2 * h)
              for e in np.eye(4)]
        np.testing.assert_allclose(na.gravity_torque(q, P), fd, atol=1e-7)
        np.testing.assert_allclose(na.arm_dynamics(q, np.zeros(4), P)[2], fd, atol=1e-7)


def test_wrist_jacobian_matches_finite_differences():
    h = 1e-6
    for q, qd in states(5, seed=3):
        J = na.wrist_jacobian(q, P)
        O1, R1, _ = na.frames(q + h * qd, P)
        O0, R0, _ = na.frames(q - h * qd, P)
        _, R, _ = na.frames(q, P)
        v = (O1[4] - O0[4]) / (2 * h)
        W = (R1[4] - R0[4]) / (2 * h) @ R[4].T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(J @ qd, np.concatenate([v, w]), atol=1e-7)


def test_deriv_solves_the_model_equation():
    """(M_h + J_r) θ̈ + C θ̇ + G + F = τ_robot + f_h inside the range of motion."""
    for q, qd in states(4, seed=4):
        s = np.concatenate([q, qd])
        tau = RNG.normal(size=4)
        fh = RNG.normal(size=4)
        u, F_eff = na.actuate(s, tau, P)
        qdd = na.deriv(s, u, fh, P)[4:]
        _, _, D, C, G = na.model(s, P)
        np.testing.assert_allclose(D @ qdd + C @ qd + G + na.friction(qd, P), F_eff + fh,
                                   atol=1e-10)


def test_energy_is_conserved_without_friction_and_input():
    par = na.NTUHArmParams(human_viscous_nms_per_rad=(0,) * 4, human_coulomb_nm=(0,) * 4,
                           robot_viscous_nms_per_rad=(0,) * 4, robot_coulomb_nm=(0,) * 4)
    p = na.param_array(par)
    s = np.array([0.2, -0.3, 0.4, 0.8, 0.5, -0.4, 1.0, -0.8])

    def energy(s):
        D = na.model(s, p)[2]
        return 0.5 * s[4:] @ D @ s[4:] + na.potential_energy(s[:4], p)

    e0 = energy(s)
    u, z = np.zeros(7), np.zeros(4)
    dt = 1e-3
    for _ in range(300):
        k1 = na.deriv(s, u, z, p)
        k2 = na.deriv(s + 0.5 * dt * k1, u, z, p)
        k3 = na.deriv(s + 0.5 * dt * k2, u, z, p)
        k4 = na.deriv(s + dt * k3, u, z, p)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(energy(s) - e0) < 1e-8 * max(1.0, abs(e0))


def test_joint_mapping_eq1_is_consistent_with_tables_i_and_ii():
    """Robot joints from the inverse mapping put the robot's elbow and wrist exactly on the
    human's (human base = robot base yawed by +90° at the GH centre), and eq 1 inverts it."""
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    for q, _ in states(6, seed=5):
        th_r = na.human_to_robot(q, PLANT.params)
        np.testing.assert_allclose(na.robot_to_human(th_r), q, atol=1e-12)
        np.testing.assert_allclose(na.MAPPING_A @ th_r + [-np.pi / 2, 0, 0, 0], q, atol=1e-12)
        T = na.robot_fk(th_r, PLANT.params)
        gh = T[3][:3, 3]
        gx, gy = PLANT.params.robot_gh_xy_m      # given in frame {1} (after the π/2 yaw)
        np.testing.assert_allclose(gh, Rz @ [gx, gy, PLANT.params.robot_gh_height_m], atol=1e-12)
        O, _, _ = na.frames(q, P)
        np.testing.assert_allclose(T[5][:3, 3] - gh, Rz @ O[3], atol=1e-12)
        np.testing.assert_allclose(T[6][:3, 3] - gh, Rz @ O[4], atol=1e-12)


def test_gh_out_of_reach_raises():
    with pytest.raises(ValueError, match="out of reach"):
        na.human_to_robot(np.zeros(4), na.NTUHArmParams(robot_gh_xy_m=(2.0, 0.0)))


def test_actuate_maps_through_a_transpose_and_saturates():
    s = np.zeros(8)
    u, F = na.actuate(s, np.array([1.0, -2.0, 3.0, 100.0]), P)
    np.testing.assert_allclose(F, [1, -2, 3, P[na.P_TL + 3]])
    np.testing.assert_allclose(u, na.MAPPING_A.T @ F)
    np.testing.assert_allclose(na.robot_to_human_torque(u), F)


def test_measured_torque_round_trip_eqs_2_to_5():
    """Sensor wrenches synthesised from τ_int and processed by eqs 2-5 give τ_int back."""
    for q, qd in states(6, seed=6):
        s = np.concatenate([q, qd])
        fh = RNG.normal(size=4) * 5
        tau_int = fh - na.gravity_torque(q, P)
        np.testing.assert_allclose(na.measure(s, fh, P, np.zeros(12)), tau_int, atol=1e-10)
        # the full path (measure skips it for ideal sensors): synthesise, then eqs 2-5
        w = na.sensor_wrenches(q, tau_int, P)
        np.testing.assert_allclose(na.torque_from_sensors(q, w, P), tau_int, atol=1e-10)
        # both sensors carry load (not a trivial split)
        assert np.linalg.norm(w[:6]) > 1e-6 and np.linalg.norm(w[6:]) > 1e-6


def test_paper_path_gives_a_cuff_wrench_an_elbow_torque():
    """Eqs 3-5 move the upper-arm wrench to the wrist: a general cuff force gets an elbow
    torque (its moment about the elbow axis) that a cuff cannot exert."""
    q = np.array([0.1, -0.4, 0.3, 1.0])
    err = na.cuff_elbow_error(q, np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0]), P)
    assert abs(err) > 0.1


def test_sensor_bias_and_noise_enter_the_measurement():
    par = na.NTUHArmParams(sensor_force_noise_n=0.5, sensor_torque_noise_nm=0.02,
                           sensor_bias=(1.0,) + (0.0,) * 11)
    p = na.param_array(par)
    s = np.array([0.1, -0.4, 0.3, 1.0, 0, 0, 0, 0])
    clean = na.measure(s, np.ones(4), P, np.zeros(12))
    biased = na.measure(s, np.ones(4), p, np.zeros(12))
    assert np.abs(biased - clean).max() > 1e-3
    n = np.random.default_rng(1).normal(size=12)
    # zero bias and noise through the full path equals the ideal shortcut
    p0 = na.param_array(na.NTUHArmParams(sensor_force_noise_n=0.5))
    np.testing.assert_allclose(na.measure(s, np.ones(4), p0, np.zeros(12)), clean, atol=1e-10)
    d1 = na.measure(s, np.ones(4), p, n) - biased
    d2 = na.measure(s, np.ones(4), p, 2 * n) - biased
    np.testing.assert_allclose(d2, 2 * d1, atol=1e-12)      # linear in the noise
    assert np.abs(d1).max() > 1e-3


def test_range_of_motion_and_initial_state():
    assert PLANT.contains(np.zeros(4))
    assert not PLANT.contains(np.array([0, 0, 0, -0.2]))      # elbow hyperextension
    with pytest.raises(ValueError, match="range of motion"):
        PLANT.initial_state(np.array([0, 2.0, 0, 0]), np.zeros(4))
    with pytest.raises(ValueError):
        PLANT.initial_state(np.zeros(3), np.zeros(3))
    s = np.array([0, 0, 0, 160 * np.pi / 180, 0, 0, 0, 0.0])   # beyond elbow limit
    assert na.limit_torque(s[:4], s[4:], P)[3] > 0


def test_model_variants():
    s = np.array([0.1, -0.4, 0.3, 1.0, 0.3, 0.2, -0.1, 0.4])
    D = na.model(s, PLANT.model_param_array())[2]
    Dh = na.model(s, PLANT.model_param_array(robot_reflected=False))[2]
    np.testing.assert_allclose(D - Dh, np.diag(PLANT.params.robot_inertia_kgm2), atol=1e-12)
    Gf = na.model(s, PLANT.model_param_array(friction=True))[4]
    G = na.model(s, PLANT.model_param_array())[4]
    np.testing.assert_allclose(Gf - G, na.friction(s[4:], P), atol=1e-12)
    D2 = na.model(s, PLANT.model_param_array(mass_scale=2.0, robot_reflected=False))[2]
    np.testing.assert_allclose(D2, 2 * Dh, atol=1e-12)
    assert na.regressor(s, s[4:], s[4:], P).shape == (4, 0)
    with pytest.raises(ValueError, match="unknown variant"):
        PLANT.model_param_array(bogus=True)


def test_mujoco_agrees_with_the_analytic_model():
    import mujoco
    m = PLANT.mujoco_model()
    d = mujoco.MjData(m)
    for q, qd in states(5, seed=7):
        s = np.concatenate([q, qd])
        PLANT.mujoco_reset(m, d, s)
        M = np.zeros((4, 4))
        mujoco.mj_fullM(m, M, d.qM) if hasattr(d, "qM") else mujoco.mj_fullM(m, d, M)
        _, _, D, C, G = na.model(s, P)
        np.testing.assert_allclose(M, D, atol=1e-8)
        np.testing.assert_allclose(d.qfrc_bias, C @ qd + G, atol=1e-8)
        np.testing.assert_allclose(PLANT.mujoco_state(m, d), s)


@pytest.mark.parametrize("frictionless", [True, False])
def test_mujoco_trajectory_agrees(frictionless):
    """0.5 s with a constant patient torque. Without Coulomb friction and limits both
    integrate the same ODE (MuJoCo RK4, joint damping = viscous): < 1e-6 rad. With them
    MuJoCo holds the tanh Coulomb term over a step: < 5e-3 rad."""
    import mujoco
    kw = dict(human_coulomb_nm=(0,) * 4, robot_coulomb_nm=(0,) * 4) if frictionless else {}
    plant = na.NTUHArm(**kw)
    p = plant.param_array()
    m = plant.mujoco_model()
    d = mujoco.MjData(m)
    s = np.array([0.1, -0.3, 0.2, 0.8, 0, 0, 0, 0.0])
    plant.mujoco_reset(m, d, s)
    u, fh = na.actuate(s, np.array([0.2, 3.0, -0.1, 1.0]), p)[0], np.array([0.5, 1.0, -0.2, 0.3])
    dt = 1e-3
    for _ in range(500):
        plant.mujoco_apply(m, d, u, fh)
        mujoco.mj_step(m, d)
        k1 = na.deriv(s, u, fh, p)
        k2 = na.deriv(s + 0.5 * dt * k1, u, fh, p)
        k3 = na.deriv(s + 0.5 * dt * k2, u, fh, p)
        k4 = na.deriv(s + dt * k3, u, fh, p)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    err = np.abs(plant.mujoco_state(m, d)[:4] - s[:4]).max()
    assert err < (1e-6 if frictionless else 5e-3)
    assert np.abs(s[:4] - [0.1, -0.3, 0.2, 0.8]).max() > 0.05     # it really moved


def test_plant_protocol():
    from rehab_envs.core.components import Plant
    assert isinstance(PLANT, Plant)
    assert PLANT.human_capacity.shape == (4,) and np.all(PLANT.human_capacity > 0)
    assert "<mujoco" in PLANT.mjcf()


@pytest.mark.slow
def test_env_backends_agree_on_ntuh_arm():
    """NTUHArmAAN-v0 on the analytic RK4 and on MuJoCo: same controller and patient
    kernels, 5 s of the window-cleaning game, joint angles within 1e-4 rad."""
    from rehab_envs.envs.assist_env import AssistEnv
    out = {}
    for be in ("analytic", "mujoco"):
        env = AssistEnv(plant="ntuh_arm", controller="aan", task="chen_window", backend=be)
        env.reset(seed=3)
        xs = []
        for _ in range(50):
            env.step(np.zeros(env.action_space.shape, np.float32))
            xs.append(env.simulation.state.s[:4].copy())
        out[be] = np.array(xs)
    assert np.abs(out["analytic"] - out["mujoco"]).max() < 1e-4
    assert np.ptp(out["analytic"][:, :2], axis=0).min() > 0.05        # the arm moved


# ---- the package by section: what the compiled-code cache keys on ---------------------------

def test_every_kernel_is_imported_from_the_kernels_section():
    """The generated loop imports each kernel by (module, name): the sections, not the
    package's re-exports, so its name hashes only the sections the kernels use."""
    from rehab_envs.core import kernel
    for slot, fn in zip(("observe", "model", "regressor", "actuate", "deriv", "measure",
                         "human_jacobian"), na.NTUHArm.kernels):
        assert kernel.kernel_import_path(fn, slot) == ("rehab_envs.plants.ntuh_arm.kernels", slot)
    assert [f.py_func.__module__ for f in na.NTUHArm().mujoco_kernels()] == \
        ["rehab_envs.plants.ntuh_arm.kernels"] * 2


@pytest.mark.parametrize("rel, same", [
    ("plants/ntuh_arm/params.py", False),
    ("plants/ntuh_arm/kinematics.py", False),
    ("plants/ntuh_arm/dynamics.py", False),
    ("plants/ntuh_arm/sensors.py", False),
    ("plants/ntuh_arm/kernels.py", False),
    ("plants/ntuh_arm/mjcf.py", True),          # no kernel imports the MJCF, the plant class,
    ("plants/ntuh_arm/plant.py", True),         # the test references or the re-exports
    ("plants/ntuh_arm/energy.py", True),
    ("plants/ntuh_arm/__init__.py", True),
])
def test_a_loops_name_follows_the_ntuh_arm_sections_its_kernels_use(tmp_path, monkeypatch, rel,
                                                                     same):
    import shutil

    from rehab_envs.core import cache, kernel

    def graph(dst, edit):
        pkg = dst / "rehab_envs"
        shutil.copytree(cache.PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
        if edit:
            (pkg / rel).write_text((pkg / rel).read_text() + "\n_EXTRA = 1.0\n")
        return cache.SourceGraph(pkg)

    where = [(f.py_func.__module__, f.py_func.__name__) for f in na.NTUHArm.kernels] + \
        [("rehab_envs.plants.ntuh_arm.kernels", "observe")] * (len(kernel._SLOTS) - 7)
    monkeypatch.setattr(kernel, "GRAPH", graph(tmp_path / "base", False))
    base = kernel.loop_module(where)
    monkeypatch.setattr(kernel, "GRAPH", graph(tmp_path / "edited", True))
    assert (kernel.loop_module(where) == base) is same


def test_fast_deriv_is_the_christoffel_form_to_rounding():
    """deriv (Newton–Euler velocity products, no ∂M/∂q_k) = deriv_reference (the
    Christoffel contraction of the 64 partials) within 1e-11 relative, inside and beyond the
    range of motion, at speeds up to 3 rad/s (measured max 8e-14)."""
    rng = np.random.default_rng(7)
    lo, hi = P[na.P_LO:na.P_LO + 4], P[na.P_HI:na.P_HI + 4]
    from rehab_envs.plants.ntuh_arm import kernels
    for _ in range(300):
        s = np.concatenate([rng.uniform(lo - 0.2, hi + 0.2), rng.uniform(-3, 3, 4)])
        u, fh = rng.normal(size=7) * 5, rng.normal(size=4) * 3
        fast, ref = kernels.deriv(s, u, fh, P), kernels.deriv_reference(s, u, fh, P)
        np.testing.assert_array_equal(fast[:4], s[4:])
        np.testing.assert_allclose(fast[4:], ref[4:], rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_bias_is_c_qdot_plus_g():
    """mass_matrix_and_bias: M equals mass_matrix_and_derivs' M and h = C q̇ + G of
    arm_dynamics (the Christoffel C) to rounding."""
    for q, qd in states(20, seed=9):
        M = np.empty((4, 4))
        h = np.array(na.mass_matrix_and_bias(q, qd, P, M))
        M_ref, C, G = na.arm_dynamics(q, qd, P)
        np.testing.assert_allclose(M, M_ref, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(h, C @ qd + G, rtol=1e-12, atol=1e-13)


def test_measure_computes_the_frames_once_with_the_same_result():
    """The loop's measure = the readable path (interaction_torque → sensor_wrenches + bias
    + noise → torque_from_sensors) bit for bit, with noisy, biased sensors."""
    from rehab_envs.plants.ntuh_arm import kernels
    p = P.copy()
    p[na.P_NF], p[na.P_NT] = 0.5, 0.05
    p[na.P_BIAS:na.P_BIAS + 12] = np.linspace(-0.2, 0.3, 12)
    rng = np.random.default_rng(3)
    for q, qd in states(10, seed=5):
        s, fh, noise = np.concatenate([q, qd]), rng.normal(size=4), rng.normal(size=12)
        w = na.sensor_wrenches(q, na.interaction_torque(s, fh, p), p)
        for k in range(12):
            w[k] += p[na.P_BIAS + k] + (p[na.P_NF] if k % 6 < 3 else p[na.P_NT]) * noise[k]
        np.testing.assert_array_equal(kernels.measure(s, fh, p, noise),
                                      na.torque_from_sensors(q, w, p))
        np.testing.assert_array_equal(kernels.measure(s, fh, P, noise),
                                      na.interaction_torque(s, fh, P))
