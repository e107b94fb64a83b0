"""Chen et al. reproduction (chen §V): metric helpers (fast) and the full run (slow)."""
import csv

import numpy as np
import pytest

from rehab_envs.reproduce import chen


def test_thd_of_sine_and_square_wave():
    t = np.arange(0, 4.0, 1e-3)
    assert chen.thd(np.sin(2 * np.pi * t), 4)[0] < 1e-12
    sq = np.sign(np.sin(2 * np.pi * t + 1e-9))
    # square wave: Σ_{k odd ≥ 3} 1/k² = π²/8 − 1 (harmonic powers relative to the fundamental)
    all_, harm = chen.thd(sq, 4)
    assert harm == pytest.approx(np.pi ** 2 / 8 - 1, rel=0.02)
    assert all_ >= harm - 1e-12


def test_patient_kernel_saturates_by_direction_and_adds_tremor():
    p = chen.patient_params(kp=10.0, kd=0.0, cap_pos=1.0, cap_neg=0.2, tremor_amp=0.0, m=2)
    des = np.array([1.0, -1.0, 0, 0, 0, 0])
    f, _ = chen.chen_patient_force(0.0, np.zeros(2), np.zeros(2), des, np.zeros(2),
                                   np.eye(2), p, np.zeros(0), np.zeros(0), 1e-3)
    np.testing.assert_allclose(f, [1.0, -0.2])
    p = chen.patient_params(kp=0.0, kd=0.0, cap_pos=1.0, cap_neg=1.0, tremor_amp=0.5,
                            tremor_hz=4.0, m=2)
    f, _ = chen.chen_patient_force(1 / 16, np.zeros(2), np.zeros(2), des, np.zeros(2),
                                   np.eye(2), p, np.zeros(0), np.zeros(0), 1e-3)
    np.testing.assert_allclose(f, [0.5, 0.5])


def test_chattering_is_the_torque_content_above_the_cutoff():
    dt = 1e-3
    t = np.arange(0, 4.0, dt)
    slow = 3.0 * np.sin(2 * np.pi * 0.5 * t)
    fast = 0.7 * np.sin(2 * np.pi * 100.0 * t)
    F = np.zeros((t.size, 4))
    F[:, 3] = 5.0 + slow + fast
    log = {"F_cmd": F, "dt": dt}
    # RMS of a sine is amplitude/√2; the 0.5 Hz motion and the mean are not chattering
    assert chen.chattering_rms(log, 3, cutoff_hz=20.0) == pytest.approx(0.7 / np.sqrt(2), rel=1e-9)
    assert chen.chattering_rms(log, 3, cutoff_hz=200.0) < 1e-9
    assert chen.chattering_rms({"F_cmd": F, "dt": dt / 2}, 3, cutoff_hz=150.0) == pytest.approx(
        0.7 / np.sqrt(2), rel=1e-9)     # same samples at half the step: 200 Hz now
    # ±1 N·m alternating every step: the step-to-step change is 2 N·m
    F[:, 0] = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    assert chen.torque_step_rms(log, 0) == pytest.approx(2.0)
    assert chen.chattering_rms(log, 0) == pytest.approx(1.0)


def test_work_and_rmse_helpers():
    n = 1000
    log = {"f_h": np.ones((n, 4)) * 2.0, "xdot": np.ones((n, 4)) * -0.5,
           "x": np.zeros((n, 4)), "x_des": np.full((n, 4), np.pi / 180)}
    assert chen.patient_work(log, [0, 1]) == pytest.approx(2 * 2.0 * 0.5 * n * chen.DT)
    assert chen.rmse_deg(log, 2) == pytest.approx(1.0)


@pytest.mark.slow
def test_full_reproduction(tmp_path):
    rows = chen.run(tmp_path)
    with open(tmp_path / "reproduction.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(rows) and set(table[0]) == {
        "paper", "quantity", "paper_value", "simulated_value", "unit", "status"}
    assert all(np.isfinite(r.simulated_value) for r in rows)
    for fig in ("fig12_passive.png", "fig13_window_path.png", "fig14_window_active.png",
                "fig15_window_assistive.png", "fig16_aan_elbow.png", "fig17_aan_rotation.png",
                "fig21_thd.png"):
        assert (tmp_path / fig).stat().st_size > 1000
    by = {r.quantity: r for r in rows}
    # AAN: assistance only while lagging (eq 24), and it does switch on and off
    for name in ("elbow", "shoulder rotation"):
        assert by[f"AAN steps assisting while at/ahead of the trajectory, {name}"].simulated_value == 0
        frac = by[f"AAN fraction of time assisting, {name}"].simulated_value
        assert 0.1 < frac < 0.9
    # amplification lowers the patient's work, by about 1/K_g for an ideal reference model
    ratio = by["window cleaning work ratio assistive / active"].simulated_value
    assert 0.7 < ratio < 0.85
    # a gravity-free arm on the 40 s spiral needs far less than the printed ±8-15 N·m
    assert by["max inertial torque of the spiral |M θ̈_d + C θ̇_d| (shoulder)"].simulated_value < 1.0
    # passive headline rows: eq 35 as printed (the sign law), at a step where one more halving
    # moves the RMSE by < CONVERGENCE_TOL_DEG; marked reproduced only if ≤ the real robot's
    h_us = by["passive eq 35 simulation step h"].simulated_value
    assert h_us < 1000.0
    for name, paper, short in (("elbow flexion/extension", 1.04, "elbow"),
                               ("shoulder internal/external rotation", 0.3, "shoulder rotation")):
        head = by[f"passive RMSE {name}"]
        assert head.paper_value == paper and head.claim == "at_most"
        assert head.status == ("reproduced" if head.simulated_value <= paper else "differs")
        assert "eq 35" in head.note and f"{h_us:g} µs" in head.note
        # the sampled sign law's error is first order in the step
        at_1k = by[f"passive RMSE {short}, eq 35 at the 1 kHz loop"].simulated_value
        assert at_1k == pytest.approx(head.simulated_value * 1000.0 / h_us, rel=0.2)
        # the project's boundary layer is a labelled extra row, with its own status
        bl = by[f"passive RMSE {name}, project's boundary layer φ = 0.1 rad/s"]
        assert bl.status == ("reproduced" if bl.simulated_value <= paper else "differs")
        assert 0.0 < bl.simulated_value < 3.0
        # the sign law chatters; the boundary layer does not
        sign_ch = by[f"passive torque chattering {short}, eq 35 sign law"].simulated_value
        bl_ch = by[f"passive torque chattering {short}, project's boundary layer"].simulated_value
        assert sign_ch > 1.0 and sign_ch > 100 * bl_ch
    # tremor makes the elbow torque less smooth (THD higher in the "session 5" patient)
    assert (by["THD elbow patient torque, session5-like patient"].simulated_value
            > by["THD elbow patient torque, session9-like patient"].simulated_value)


@pytest.mark.slow
def test_passive_sign_law_step_halving_converges():
    """eq 35 sampled at h: halving h halves the RMSE (first order) until the criterion holds."""
    from rehab_envs.plants.ntuh_arm import NTUHArm
    from rehab_envs.tasks.spline import ElbowShoulderRotation
    task = ElbowShoulderRotation(n_reps=1)
    log, hist = chen.passive_sign_law(NTUHArm(), task, chen.patient_params(**chen.PATIENTS["relaxed"]))
    assert log["dt"] == hist[-1][0] and len(hist) >= 2
    last, prev = hist[-1], hist[-2]
    assert max(abs(last[1] - prev[1]), abs(last[2] - prev[2])) < chen.CONVERGENCE_TOL_DEG
    for a, b in zip(hist, hist[1:]):
        assert b[1] == pytest.approx(a[1] / 2, rel=0.15) and b[2] == pytest.approx(a[2] / 2, rel=0.15)
    with pytest.raises(RuntimeError, match="not converged"):
        chen.passive_sign_law(NTUHArm(), task, chen.patient_params(**chen.PATIENTS["relaxed"]),
                              tol_deg=1e-6, max_halvings=1)


def test_aan_simulate_step_assists_only_while_the_patient_lags():
    """The AAN simulate step alone on one repetition: eq 24 switches k_s on only while
    θ̇_h (θ_d − θ_h) > 0, and for this weak patient it does switch on and off."""
    from rehab_envs.plants.ntuh_arm import NTUHArm
    from rehab_envs.tasks.spline import ElbowShoulderRotation
    log = chen.simulate_aan(NTUHArm(), ElbowShoulderRotation(n_reps=1)).log
    for j in (3, 2):
        ks = log["k_s"][:, j]
        lag = log["xdot"][:, j] * (log["x_des"][:, j] - log["x"][:, j])
        assert not np.any((ks > 0) & (lag <= 0))
        assert 0.1 < ks.mean() < 0.9


def test_window_simulate_step_amplification_lowers_the_patients_work():
    """The window simulate step alone on a quarter-length spiral: K_g = 1.3 divides every
    torque term of eq 10, so the patient's work falls to ≈ 1/1.3 of the active mode's."""
    from rehab_envs.plants.ntuh_arm import NTUHArm
    from rehab_envs.tasks.spline import WindowCleaning
    r = chen.simulate_window(NTUHArm(), WindowCleaning(duration_s=10.0, n_turns=0.75))
    w_act, w_ass = chen.patient_work(r.active, [0, 1]), chen.patient_work(r.assistive, [0, 1])
    assert w_act > 0 and w_ass / w_act == pytest.approx(1 / 1.3, rel=0.1)
