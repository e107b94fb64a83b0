"""Region controller (zhang2015 eqs 3-25): pieces, the paper's guarantees, bad input."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rehab_envs.controllers import region
from rehab_envs.controllers.region import RegionController, region_radii
from rehab_envs.core.components import Controller
from rehab_envs.plants import rrr
from rehab_envs.plants.rrr import RRR
from rehab_envs.reproduce.zhang import simulate
from rehab_envs.tasks.zhang import ZhangCircle

PLANT = RRR()
P = PLANT.param_array()
TASK = ZhangCircle()
TP = TASK.param_array()
# the §V-A controller with k1 lowered 250x: the sampled loop is far inside its stability
# limit at 1 kHz (α·max k_p·dt = 0.015) and the torques stay below the 150 N·m limit (a
# saturated actuator breaks passivity); everything else is the paper's
GENTLE = dict(k1=200.0)


def names(ctrl):
    return {n: i for i, n in enumerate(ctrl.diag_names)}


# ---- radii, stiffness, potential, weight ----------------------------------------------

def test_radii_paper_experiment_units():
    """a_i = 0.0191 m for a_h = 0 only with δx in cm (the issue's unit note)."""
    a_i, _ = region_radii(0.5, 0.3, 0.0, 1e-3, length_unit_m=0.01)
    assert a_i == pytest.approx(0.0191, abs=5e-5)
    a_i_m, _ = region_radii(0.5, 0.3, 0.0, 1e-3, length_unit_m=1.0)
    assert a_i_m == pytest.approx(1.9136, abs=1e-3)      # metres: an absurd 1.9 m


@settings(max_examples=60, deadline=None)
@given(a_h=st.floats(0.0, 0.1), a=st.floats(50.0, 400.0), k1=st.floats(1e2, 1e5),
       unit=st.sampled_from([1.0, 0.01]))
def test_radii_are_the_stiffness_peak_and_threshold(a_h, a, k1, unit):
    p = 0.1
    if unit == 0.01:
        a = a / 1000.0      # per cm²
    a_i, a_r = region_radii(k1, a, a_h, p, unit)
    assert a_h < a_i < a_r

    def kp(r):  # k_p in the unit of k1 (N per length unit), eq 17
        return region.kp_value(r * r, a_h, a, k1, unit, 1e9, False)[0] * unit

    eps = 1e-6 * a_i
    assert kp(a_i) >= kp(a_i - eps) and kp(a_i) >= kp(a_i + eps)
    assert kp(a_r) == pytest.approx(p, rel=1e-6)


@settings(max_examples=200, deadline=None)
@given(r=st.floats(0.0, 0.5), a_h=st.floats(0.0, 0.1))
def test_kp_zero_in_hdr_and_ssr_positive_in_rdr(r, a_h):
    """k_p = 0 in H-DR and S-SR (quantised beyond a_r), > 0 in R-DR (§III-A †2)."""
    _, a_r = region_radii(5e4, 200.0, a_h, 0.1)
    k = region.kp_value(r * r, a_h, 200.0, 5e4, 1.0, a_r, True)[0]
    if r <= a_h or r > a_r:
        assert k == 0.0
    elif r > a_h + 1e-4:          # closer to a_h, k_p ~ k1 (a(r² − a_h²))² underflows
        assert k > 0.0


@pytest.mark.parametrize("unit, a", [(1.0, 200.0), (0.01, 0.3)])
def test_potential_gradient_is_the_stiffness_force(unit, a):
    """∂P_t/∂δx = k_p δx (eq 29), and dk_p/d‖δx‖² by finite differences."""
    a_h, k1 = 0.02, 5e2
    _, a_r = region_radii(k1, a, a_h, 1e-3, unit)
    for r in np.linspace(a_h * 1.01, a_r * 0.999, 25):
        d2 = r * r
        h = 1e-7 * d2
        k, dk, _ = region.kp_value(d2, a_h, a, k1, unit, a_r, True)
        Pp = region.kp_value(d2 + h, a_h, a, k1, unit, a_r, True)
        Pm = region.kp_value(d2 - h, a_h, a, k1, unit, a_r, True)
        assert (Pp[2] - Pm[2]) / (2 * h) == pytest.approx(0.5 * k, rel=1e-5, abs=1e-9)
        assert (Pp[0] - Pm[0]) / (2 * h) == pytest.approx(dk, rel=1e-4, abs=1e-6 * max(k, 1))
    # beyond a_r the potential is saturated (Fig. 5) and continuous at a_r
    P_in = region.kp_value(a_r ** 2 * (1 - 1e-12), a_h, a, k1, unit, a_r, True)[2]
    P_out = region.kp_value(4 * a_r ** 2, a_h, a, k1, unit, a_r, True)[2]
    assert P_out == pytest.approx(P_in, rel=1e-9)


def test_weight_matches_printed_eq10_and_its_derivatives():
    a_r, h_t = 0.26, 0.01
    a_t = a_r + h_t
    b = a_r ** 2 / a_t ** 2 - 1
    for r in np.linspace(a_r + 1e-4, a_t - 1e-4, 30):
        printed = 1 - ((r ** 2 / a_t ** 2 - 1) ** 4 - b ** 4) ** 4 / b ** 16
        w, w1, w2 = region.weight(r * r, a_r, h_t)
        assert w == pytest.approx(printed, abs=1e-9)
        h = 1e-9
        wp, w1p, _ = region.weight(r * r + h, a_r, h_t)
        wm, w1m, _ = region.weight(r * r - h, a_r, h_t)
        assert (wp - wm) / (2 * h) == pytest.approx(w1, rel=1e-5, abs=1e-3)
        assert (w1p - w1m) / (2 * h) == pytest.approx(w2, rel=1e-4, abs=10.0)
    assert region.weight(a_r ** 2, a_r, h_t)[0] == 1.0
    assert region.weight(a_t ** 2, a_r, h_t)[0] == 0.0
    ws = [region.weight(r * r, a_r, h_t)[0] for r in np.linspace(0, 0.3, 300)]
    assert np.all(np.diff(ws) <= 0)
    assert region.weight((a_r + 1e-6) ** 2, a_r, 0.0)[0] == 0.0     # hard switch


# ---- interaction controller (eqs 21-25) -------------------------------------------------

vec = st.lists(st.floats(-10, 10, allow_nan=False), min_size=4, max_size=4)


@settings(max_examples=400, deadline=None)
@given(f=vec, s=vec, m=st.integers(2, 4), reg=st.integers(0, 2), mu_x=st.floats(0, 1),
       beta=st.floats(0, math.pi / 2), sigma=st.floats(0, math.pi / 2), w_s=st.floats(1e-3, 1.0))
def test_interaction_never_adds_energy(f, s, m, reg, mu_x, beta, sigma, w_s):
    """s_xᵀ (C_x + f_h) ≤ 0 always (eqs 24-25), and ‖C_x + f_h‖ ≤ ‖f_h‖."""
    f, s = np.array(f[:m]), np.array(s[:m])
    res, mode = region.interaction_result(f, s, reg, mu_x, beta, sigma, w_s)
    assert s @ res <= 1e-9 * (1 + np.linalg.norm(s) * np.linalg.norm(f))
    assert np.linalg.norm(res) <= np.linalg.norm(f) * (1 + 1e-12) + 1e-12
    if reg == 2:
        assert mode == 3.0 and not res.any()


def test_interaction_modes():
    s = np.array([-1.0, 0.0, 0.0])          # −s_x points along +x
    beta, sigma = np.pi / 6, np.pi / 2
    f_rr = np.array([1.0, 0.3, 0.0])        # γ = 16.7° ≤ β: retained
    res, mode = region.interaction_result(f_rr, s, 0, 1.0, beta, sigma, 0.01)
    assert mode == 0.0 and np.allclose(res, f_rr)
    f_pr = np.array([1.0, 1.5, 0.0])        # γ = 56°: projected on the cone edge at 30°
    res, mode = region.interaction_result(f_pr, s, 0, 1.0, beta, sigma, 0.01)
    gam = np.arctan2(1.5, 1.0)
    assert mode == 1.0
    assert np.degrees(np.arctan2(res[1], res[0])) == pytest.approx(30.0)
    assert np.linalg.norm(res) == pytest.approx(np.linalg.norm(f_pr) * np.cos((gam - beta) * np.pi / (2 * sigma)) ** 2)
    res, mode = region.interaction_result(np.array([-1.0, 0.1, 0.0]), s, 0, 1.0, beta, sigma, 0.01)
    assert mode == 2.0 and not res.any()    # canceled
    # μ_s smooths at s_x → 0 and μ_x scales in the R-DR
    res, _ = region.interaction_result(f_rr, s * 1e-3, 1, 0.5, beta, sigma, 0.01)
    assert np.allclose(res, 0.5 * np.sin(0.5 * np.pi * 1e-3 / 0.01) ** 2 * f_rr)


# ---- the kernel on the RRR --------------------------------------------------------------

def _kernel_inputs(ctrl, s, t):
    des = TASK.desired(t, TP)
    x, xd, D, C, G = rrr.model(s, P)
    cp = ctrl.param_array(PLANT)
    return des, x, xd, D, C, G, cp


def _state_at(dx, xd=(0.0, 0.0, 0.0), t=0.0):
    des = TASK.desired(t, TP)
    return PLANT.initial_state(des[:3] + np.asarray(dx), np.asarray(xd, float))


def test_controller_protocol_and_diag_length():
    ctrl = RegionController()
    assert isinstance(ctrl, Controller)
    s = _state_at([-0.1, 0.0, 0.0])
    des, x, xd, D, C, G, cp = _kernel_inputs(ctrl, s, 0.0)
    mem = ctrl.initial_memory(PLANT, s)
    assert mem.shape == (13,) and np.allclose(mem[:12], PLANT.theta())
    v, a = ctrl.reference(0.0, x, xd, des, np.zeros(3), ctrl.assist_default, cp, mem, 1e-3)
    Y = rrr.regressor(s, v, a, P)
    F, diag = ctrl.control(0.0, x, xd, D, C, G, Y, des, np.zeros(3), ctrl.assist_default, cp, mem, 1e-3)
    assert F.shape == (3,) and diag.shape == (len(ctrl.diag_names),)
    n = names(ctrl)
    assert diag[n["region"]] == 1 and diag[n["a_r"]] == pytest.approx(ctrl.radii()[1])
    assert ctrl.assist_default[0] == 0.05 and ctrl.assist_names == ("a_h",)


def test_exact_model_reduction_with_L_zero():
    """With L = 0 and θ̂ = θ the adaptive term equals D̂ẍ_r + Ĉẋ_r + Ĝ (no-regressor branch)."""
    ctrl = RegionController(L=0.0)
    for dx, t in (([-0.1, 0.05, -0.02], 1.0), ([0.03, 0.0, 0.0], 5.0), ([0.0, 0.0, -0.265], 2.0)):
        s = _state_at(dx, [0.1, 0.2, -0.1], t)
        des, x, xd, D, C, G, cp = _kernel_inputs(ctrl, s, t)
        fm = np.array([0.3, -0.2, 0.5])
        mem = ctrl.initial_memory(PLANT, s)
        v, a = ctrl.reference(t, x, xd, des, fm, ctrl.assist_default, cp, mem, 1e-3)
        F1, _ = ctrl.control(t, x, xd, D, C, G, rrr.regressor(s, v, a, P), des, fm,
                             ctrl.assist_default, cp, mem, 1e-3)
        np.testing.assert_array_equal(mem[:12], PLANT.theta())       # L = 0: no update
        F2, _ = ctrl.control(t, x, xd, D, C, G, np.zeros((3, 0)), des, fm, ctrl.assist_default,
                             cp, mem.copy(), 1e-3)
        np.testing.assert_allclose(F1, F2, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("dx", [[-0.1, 0.05, -0.02],              # R-DR
                                [0.03, 0.01, 0.0],                # H-DR
                                [-0.1524, -0.1524, -0.1524],      # band, det < 0, k_p > 0
                                [0.1524, -0.1524, -0.1524],       # band, det < 0, k_p = 0
                                [0.1524, 0.1524, 0.1524]])        # band, det > 0
def test_reference_acceleration_is_the_time_derivative(dx):
    """ẍ_r (no measured acceleration) = d/dt ẋ_r along x(t) = x + ẋ t, x_des(t)."""
    ctrl = RegionController(band_speed_cap=1e12, band_accel_cap=1e12)
    cp = ctrl.param_array(PLANT)
    t0, xd0 = 3.0, np.array([0.05, -0.1, 0.07])
    des0 = TASK.desired(t0, TP)
    x0 = des0[:3] + np.array(dx)
    ah = ctrl.assist_default

    def xr(t):
        return region._core(x0 + xd0 * (t - t0), xd0, TASK.desired(t, TP), ah, cp)

    out = xr(t0)
    h = 1e-6
    fd = (xr(t0 + h)[11] - xr(t0 - h)[11]) / (2 * h)
    np.testing.assert_allclose(out[12], fd, rtol=2e-5, atol=1e-6 * (1 + np.abs(fd).max()))
    if abs(np.linalg.norm(dx) - 0.264) < 1e-2:
        assert 0.0 < out[3] < 1.0          # the point is inside the band


@pytest.mark.parametrize("adapt", [False, True])
def test_storage_function_never_increases_without_human_force(adapt):
    """f_h = 0: V = ½ s_xᵀD̂s_x + P_t (+ ½ΔθᵀL⁻¹Δθ) is non-increasing along a run (eq 36),
    also with adaptation on (L > 0) and a wrong initial estimate θ̂(0) = 0.6 θ.

    Run step by step (1 ms, zero-order hold) to read θ̂ after every update.
    """
    L = 0.5 if adapt else 0.0
    ctrl = RegionController(L=L, theta0=0.6 * PLANT.theta() if adapt else "model", **GENTLE)
    s = _state_at([-0.09, -0.05, -0.06], [0.05, 0.0, -0.1])
    mem = ctrl.initial_memory(PLANT, s)
    th = PLANT.theta()
    n = names(ctrl)
    dt = 1e-3
    V, th_hist, Vm = [], [], []
    for k in range(1500):
        dth = th - mem[:12]
        res = simulate(PLANT, ctrl, TASK, s, np.zeros(3), dt, dt_s=dt, mem=mem, t0=k * dt)
        s = res["s_final"]
        v = res["cdiag"][0, n["V_kinetic"]] + res["cdiag"][0, n["V_potential"]]
        Vm.append(v)
        if adapt:
            v += 0.5 * dth @ dth / L
        V.append(v)
        th_hist.append(mem[:12].copy())
        assert np.abs(res["u"]).max() < PLANT.params.torque_limit_nm
    V = np.array(V)
    inc = np.diff(V)
    assert Vm[-1] < 0.1 * Vm[0]           # the motion part dissipates
    # the explicit-Euler update of θ̂ adds ½dt²L‖Yᵀs_x‖² ≥ 0 per step (2nd order in dt)
    tol = 2e-4 * V[0] if adapt else 1e-6 * V[0]
    assert inc.max() <= tol, f"V increased by {inc.max():.3g} (V0 = {V[0]:.3g})"
    if adapt:
        assert np.abs(th_hist[-1] - 0.6 * th).max() > 1e-3        # the estimate moved


def test_converges_from_robot_dominant_into_human_dominant_region():
    """Theorem 2: from the R-DR, ‖Δx‖ → the H-DR (k_p δx → 0). Without human force the
    approach to the boundary ‖Δx‖ = a_h is asymptotic (k_p vanishes quadratically there)."""
    ctrl = RegionController(**GENTLE)
    s0 = _state_at([-0.09, -0.05, -0.06])
    res = simulate(PLANT, ctrl, TASK, s0, np.zeros(3), 3.0, dt_s=1e-3)
    e_r = res["diag"]["e_r"]
    assert res["diag"]["region"][0] == 1 and res["n_done"] == 3000
    assert e_r[0] > 0.06 and e_r[-1] < 1e-3
    assert np.all(np.diff(e_r[300:]) <= 1e-9)              # monotone after the pull-in


def test_safety_stop_damps_motion_to_rest():
    """Stable safety-stop region: k_p = 0, ẋ_d = 0, the motion is damped to rest (§IV-B.2)."""
    ctrl = RegionController()
    a_r = ctrl.radii()[1]
    out = -np.array([1.0, 1.0, 1.0]) / np.sqrt(3)           # toward the origin, away from the path
    s0 = _state_at(0.33 * out, 0.3 * out)
    res = simulate(PLANT, ctrl, TASK, s0, np.array([0.8, 0.8, 0.8]), 1.0, dt_s=1e-3)
    n = names(ctrl)
    dg = res["cdiag"]
    assert np.all(dg[:, n["dx_norm"]] > a_r + 0.01) and np.all(dg[:, n["w"]] == 0)
    assert np.all(dg[:, n["k_p"]] == 0) and np.all(dg[:, n["region"]] == 2)
    speed = np.linalg.norm(res["xdot"], axis=1)
    assert speed[0] == pytest.approx(0.3, rel=1e-6) and speed[-1] < 1e-3
    ke = dg[:, n["V_kinetic"]]                               # s_x = ẋ here
    assert np.all(np.diff(ke) <= 1e-9)
    # the human force is cancelled (C_x = −f_h): the arm does not drift
    assert np.all(dg[:, n["interaction_mode"]] == 3)


@pytest.mark.parametrize("h_t", [0.01, 0.0])
def test_no_blow_up_in_the_transitional_band(h_t):
    """The paper's start in the S-SR: the path sweeps the arm through the band at ≈ 2.75 s (R-DR by 2.9 s)
    (where det(I − A) crosses 0); the saturated inverse (and the hard switch) stay bounded."""
    ctrl = RegionController(h_t=h_t)
    s0 = PLANT.state_from_joints(RRR.paper_q0_rad)
    res = simulate(PLANT, ctrl, TASK, s0, np.array([0.8, 0.8, 0.8]), 3.2, dt_s=1e-3)
    n = names(ctrl)
    dg = res["cdiag"]
    assert res["n_done"] == 3200
    assert (dg[:, n["region"]] == 1).any()                  # it got through into the R-DR
    speed = np.linalg.norm(res["xdot"], axis=1)
    if h_t > 0:
        band = (dg[:, n["w"]] > 0) & (dg[:, n["w"]] < 1)
        assert band.sum() >= 10 and (dg[band, n["det_modifier"]] < -1).any()
        assert np.linalg.norm(res["F_cmd"][band], axis=1).max() < 5e3
        assert speed[band].max() < 1.0
    else:
        assert not ((dg[:, n["w"]] > 0) & (dg[:, n["w"]] < 1)).any()
        assert np.all(dg[:, n["det_modifier"]] == 1)


def test_safety_event_flag_counts_entries():
    ctrl = RegionController()
    s = _state_at([-0.1, 0.0, 0.0])
    mem = ctrl.initial_memory(PLANT, s)
    n = names(ctrl)
    flags = []
    for dx in ([-0.1, 0, 0], [-0.4, 0, 0], [-0.4, 0, 0], [-0.1, 0, 0], [-0.4, 0, 0]):
        s = _state_at(dx)
        des, x, xd, D, C, G, cp = _kernel_inputs(ctrl, s, 0.0)
        _, diag = ctrl.control(0.0, x, xd, D, C, G, np.zeros((3, 0)), des, np.zeros(3),
                               ctrl.assist_default, cp, mem, 1e-3)
        flags.append(diag[n["safety"]])
    assert flags == [0, 1, 0, 0, 1]


def test_width_action_changes_a_r():
    ctrl = RegionController(adjust_width=True)
    assert ctrl.assist_names == ("a_h", "a")
    assert ctrl.assist_low[1] == 50.0 and ctrl.assist_high[1] == 800.0
    s = _state_at([-0.1, 0.0, 0.0])
    des, x, xd, D, C, G, cp = _kernel_inputs(ctrl, s, 0.0)
    mem = ctrl.initial_memory(PLANT, s)
    for a in (100.0, 400.0):
        _, diag = ctrl.control(0.0, x, xd, D, C, G, np.zeros((3, 0)), des, np.zeros(3),
                               np.array([0.05, a]), cp, mem, 1e-3)
        assert diag[names(ctrl)["a_r"]] == pytest.approx(region_radii(5e4, a, 0.05, 0.1)[1])


@pytest.mark.parametrize("kw, match", [(dict(preset="x"), "preset"), (dict(k1=-1), "k1"),
                                       (dict(beta=2.0), "beta"), (dict(foo=1), "unknown"),
                                       (dict(a_h_m=0.5), "a_h_m"), (dict(K_s=0.0), "K_s"),
                                       (dict(modifier_damping=0.0), "modifier_damping")])
def test_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        RegionController(**kw)
    with pytest.raises(ValueError, match="p/k1"):
        region_radii(1.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="L must be"):
        RegionController(L=[1.0, 2.0]).param_array(PLANT)


# ---- H-DR speed-regulation weight (hdr_speed_weight, *ours*) ----------------------------

def test_hdr_speed_weight_reference_and_its_derivative():
    """λ_0 = 0: ẋ_r = λẋ_des with λ = 1 − (1 − ‖Δx‖²/a_h²)² inside the H-DR (k_p = 0 there),
    the paper's reference outside; ẍ_r is the time derivative of ẋ_r."""
    paper = RegionController(band_speed_cap=1e12, band_accel_cap=1e12)
    free = RegionController(hdr_speed_weight=0.0, band_speed_cap=1e12, band_accel_cap=1e12)
    cp, cp0 = free.param_array(PLANT), paper.param_array(PLANT)
    ah = free.assist_default
    t0, xd0 = 3.0, np.array([0.05, -0.1, 0.07])
    des0 = TASK.desired(t0, TP)
    for dx in ([0.0, 0.0, 0.0], [0.02, 0.01, -0.01], [0.03, 0.02, 0.025], [-0.1, 0.05, -0.02]):
        x0 = des0[:3] + np.array(dx)
        out = region._core(x0, xd0, des0, ah, cp)
        r2 = float(np.dot(dx, dx))
        if r2 < ah[0] ** 2:
            lam = 1.0 - (1.0 - r2 / ah[0] ** 2) ** 2
            np.testing.assert_allclose(out[11], lam * des0[3:6], atol=1e-12)
            assert out[5] == 0.0                                     # k_p = 0 in the H-DR
        else:
            ref = region._core(x0, xd0, des0, ah, cp0)
            np.testing.assert_array_equal(out[11], ref[11])
            np.testing.assert_array_equal(out[12], ref[12])

        def xr(t):
            return region._core(x0 + xd0 * (t - t0), xd0, TASK.desired(t, TP), ah, cp)[11]

        h = 1e-6
        fd = (xr(t0 + h) - xr(t0 - h)) / (2 * h)
        np.testing.assert_allclose(out[12], fd, rtol=2e-5, atol=1e-6 * (1 + np.abs(fd).max()))


def test_hdr_speed_weight_reference_is_continuous_at_a_h():
    free = RegionController(hdr_speed_weight=0.0)
    cp = free.param_array(PLANT)
    des = TASK.desired(2.0, TP)
    e = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    a_h = free.assist_default[0]
    xd = np.array([0.1, 0.0, -0.05])
    inside = region._core(des[:3] + (a_h - 1e-9) * e, xd, des, free.assist_default, cp)
    outside = region._core(des[:3] + (a_h + 1e-9) * e, xd, des, free.assist_default, cp)
    np.testing.assert_allclose(inside[11], outside[11], atol=1e-6)
    np.testing.assert_allclose(inside[12], outside[12], atol=1e-4)


def test_hdr_speed_weight_storage_function_never_increases_without_human_force():
    """f_h = 0, λ_0 = 0: V = ½ s_xᵀD̂s_x + P_t non-increasing from the H-DR (moving off the
    path) through the R-DR and back (the H-DR reference keeps eq 36's dissipation)."""
    ctrl = RegionController(hdr_speed_weight=0.0, interaction=False, **GENTLE)
    s = _state_at([-0.03, 0.02, -0.02], [-0.2, 0.1, -0.15])
    mem = ctrl.initial_memory(PLANT, s)
    n = names(ctrl)
    dt = 1e-3
    V, reg = [], []
    for k in range(1500):
        res = simulate(PLANT, ctrl, TASK, s, np.zeros(3), dt, dt_s=dt, mem=mem, t0=k * dt)
        s = res["s_final"]
        V.append(res["cdiag"][0, n["V_kinetic"]] + res["cdiag"][0, n["V_potential"]])
        reg.append(res["cdiag"][0, n["region"]])
    V = np.array(V)
    assert 0 in reg and 1 in reg                    # both regions visited
    assert np.diff(V).max() <= 1e-6 * V[0], f"V increased by {np.diff(V).max():.3g}"


def test_hdr_speed_weight_default_is_the_paper_and_bad_values_raise():
    assert RegionController().hdr_speed_weight == 1.0
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="hdr_speed_weight"):
            RegionController(hdr_speed_weight=bad)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_scalar_reference_is_the_vector_form_bit_for_bit(m):
    """The kernels' per-coordinate ẋ_r, ẍ_r (`_core_scalars` + `_ref_elem`, allocation-free)
    equal the vector form `_core` exactly, in every region, in the capped band and with the
    H-DR speed weight (the same operations in the same order)."""
    from types import SimpleNamespace
    rng = np.random.default_rng(m)
    plant = SimpleNamespace(dim=m, coord_unit="m", name="point", theta=lambda: np.zeros(0))
    n_band = 0
    for lam0 in (1.0, 0.0, 0.4):
        ctrl = RegionController(hdr_speed_weight=lam0, band_speed_cap=0.3, band_accel_cap=2.0)
        cp = ctrl.param_array(plant)
        a_r = ctrl.radii()[1]
        for n in range(300):
            des = rng.normal(size=3 * m) * 0.3
            d = rng.normal(size=m)
            r = rng.uniform(0, a_r + 0.02) if n % 2 else rng.uniform(a_r - 1e-3, a_r + 0.011)
            x = des[:m] + r * d / np.linalg.norm(d)
            xd = rng.normal(size=m) * 0.3
            assist = np.array([rng.uniform(0, 0.1)])
            ref = region._core(x, xd, des, assist, cp)
            n_band += 0.0 < ref[3] < 1.0
            v, a = region.region_reference(0.0, x, xd, des, np.zeros(m), assist, cp,
                                           np.zeros(1), 1e-3)
            np.testing.assert_array_equal(v, ref[11])
            np.testing.assert_array_equal(a, ref[12])
    assert n_band > 100


def test_more_than_four_coordinates_is_a_clear_error():
    from types import SimpleNamespace
    plant = SimpleNamespace(dim=5, coord_unit="m", name="five", theta=lambda: np.zeros(0))
    with pytest.raises(ValueError, match="dimensions 1 to 4; plant five has 5"):
        RegionController().param_array(plant)
