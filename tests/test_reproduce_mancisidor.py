"""Reproduction of Mancisidor et al. §5 (mancisidor2017): rows, figures and the estimator pieces."""
import csv

import numpy as np
import pytest

from rehab_envs.plants import uhp as U
from rehab_envs.reproduce import mancisidor as M
from rehab_envs.reproduce.common import write_reproduction


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mancisidor")
    rows = M.run(out, duration_s=3.0)
    return out, {r.quantity: r for r in rows}


def test_rows_figures_and_csv(short_run):
    out, rows = short_run
    for k in (15, 16, 17, 18, 19):
        assert len(list(out.glob(f"fig{k}_*.png"))) == 1
    path = write_reproduction(list(rows.values()), out)
    with open(path) as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(rows) and set(table[0]) == {"paper", "quantity", "paper_value",
                                                          "simulated_value", "unit", "status"}
    amp = rows["test 1: motion amplification ptp(x_Cn)/ptp(x_Tr)"]
    assert amp.simulated_value == pytest.approx(0.58 / 0.18, abs=1e-6) and amp.status == "reproduced"
    # the locked-motor contact stiffness exceeds the paper's 400 N/m safety limit
    k = rows["contact stiffness, motors locked (min eig)"]
    assert 600 < k.simulated_value < 900 and k.status == "differs"
    bw = rows["SEA force loop -3 dB bandwidth at P_Cn (10 N, locked pantograph)"].simulated_value
    assert 10.0 < bw < 16.0


def test_estimator_errors_are_noise_sized_and_within_the_papers_bounds(short_run):
    _, rows = short_run
    for name, lo, hi in (("test 1: mean P_Cn estimation error", 0.1, 1.5),     # mm
                         ("test 4: mean P_Cn estimation error", 0.1, 1.5),
                         ("test 3: mean F_Tr error (springs vs sensor+dynamics)", 0.2, 5.0),
                         ("test 2: mean |F_S| error (motor model vs potentiometer)", 0.05, 2.0)):
        r = rows[name]
        assert lo < r.simulated_value < hi, (name, r.simulated_value)
        assert r.status == "reproduced"
    assert rows["test 3: max |spring extension|"].simulated_value < 30.0      # within travel
    assert rows["test 3: peak contact force |F_Cn|"].simulated_value < 60.0


def test_noise_free_estimates_are_exact_on_a_simulated_trajectory():
    """Without sensor noise eqs 5-9 + 29 return the simulated P_Cn (round trip on test 1)."""
    plant = U.UHP(encoder_noise_rad=0.0, potentiometer_noise_m=0.0)
    p = plant.param_array()
    S, Uu, F = M._simulate(plant.initial_state(np.zeros(2), np.zeros(2)), p, 1500, M.DT_S, 0,
                           0.5, 0.0, 0.0, 0.0, M.PERIOD_S)
    qm, nA, nB = M._sensors(S, p, np.random.default_rng(0))
    true, est, _ = M._contact_estimates(S, p, qm, nA, nB)
    assert np.abs(true - est).max() < 1e-9
    assert np.abs(true).max() > 0.03          # it moved


def test_locked_tests_respect_their_locks():
    p = U.UHP(lock_motors=True).param_array()
    s0 = U.UHP().initial_state(np.zeros(2), np.zeros(2))
    S, _, F = M._simulate(s0, p, 500, M.DT_S, 1, 0.0, 1500.0, 50.0, 0.055, M.PERIOD_S)
    np.testing.assert_array_equal(S[:, 0:2], np.broadcast_to(s0[0:2], (500, 2)))
    assert np.abs(S[-1, 2:4]).max() > 1e-3


def test_bad_duration_raises(tmp_path):
    with pytest.raises(ValueError, match="duration_s"):
        M.run(tmp_path, duration_s=0.1)


def test_simulate_step_hand_and_springs_divide_the_motion_as_series_stiffnesses():
    """The simulate step alone on 1 s. Test 2's lock holds while its springs are loaded;
    in test 4 the motors (stiff position loops) drive P_Cn through the locked-motor
    stiffness K_c against the user's 1000 N/m hand, so quasi-statically
    P_Cn,4 = (K_c + K_h)⁻¹ K_c · (0.3/0.5) P_Cn,1 — about 45 % of the free motion."""
    v = M.simulate_validation(1.0)
    assert v.t_s.shape[0] == 1000 and v.sea_gains[0] == pytest.approx(1.0, abs=0.05)
    assert np.abs(v.test2.states[:, 2:4]).max() == 0.0
    assert np.ptp(v.test2.f_pot_n, axis=0).min() > 10.0
    plant = U.UHP()
    Ks, Kg = M.locked_stiffness(plant)
    Kc = (Ks + Kg) / plant.params.amplification ** 2
    Kc = 0.5 * (Kc + Kc.T)
    free = 0.3 / 0.5 * v.test1.pcn_true_m
    pred = np.linalg.solve(Kc + 1000.0 * np.eye(2), Kc @ free.T).T
    held = v.test4.pcn_true_m
    s = M.SKIP

    def rms(a):
        return np.sqrt(np.mean(np.sum(a[s:] ** 2, axis=1)))

    assert rms(held - pred) < 0.15 * rms(held)
    assert 0.3 < rms(held) / rms(free) < 0.6
