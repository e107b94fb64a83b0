"""Chen et al. reproduction (seed 004 §V): metric helpers (fast) and the full run (slow)."""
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
    # passive tracking within a few degrees; the sign law chatters far more
    assert by["passive RMSE elbow flexion/extension"].simulated_value < 3.0
    assert by["torque chattering elbow, sign law / boundary layer"].simulated_value > 10
    # tremor makes the elbow torque less smooth (THD higher in the "session 5" patient)
    assert (by["THD elbow patient torque, session5-like patient"].simulated_value
            > by["THD elbow patient torque, session9-like patient"].simulated_value)
