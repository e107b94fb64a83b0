"""Peng et al.'s experiment (peng §III): computed from the stated parameters, never copied."""
import csv

import numpy as np
import pytest

from rehab_envs.reproduce import peng
from rehab_envs.reproduce.common import write_reproduction


@pytest.fixture(scope="module")
def log():
    return peng.run_experiment()


def test_steady_state_error_follows_the_static_disturbance_estimate(log):
    """e ≈ D̂⁻¹F_h/K_p: within 25 % of ‖F_h‖/(λ_min..max(D̂)·K_p) bounds, and above 1.2 mm."""
    from rehab_envs.plants.five_bar import FiveBar, task_dynamics
    p = FiveBar().param_array()
    ss = log["t"] >= peng.SETTLE_S
    est = [np.linalg.norm(np.linalg.solve(task_dynamics(x, np.zeros(2), p)[0], f)) / 500.0
           for x, f in zip(log["x"][ss][::50], log["f_h"][ss][::50])]
    e = np.linalg.norm(peng.steady_errors(log), axis=1)
    assert e.max() == pytest.approx(max(est), rel=0.25)
    assert e.max() > peng.ERROR_CLAIM_M            # the printed 1.2 mm does not follow


def test_torques_saturate_only_during_the_approach(log):
    sat = np.any(np.abs(log["u"]) >= 5.0 - 1e-9, axis=1)
    assert sat.any() and not sat[log["t"] >= 0.5].any()
    assert np.abs(log["u"]).max() == pytest.approx(5.0)


def test_disturbance_is_perpendicular_to_the_desired_velocity(log):
    assert np.abs(np.einsum("ij,ij->i", log["f_h"], log["xdot_des"])).max() < 1e-9
    assert np.linalg.norm(log["f_h"], axis=1).max() == pytest.approx(5.0, rel=1e-3)


@pytest.mark.slow
def test_reproduction_csv_and_figure(tmp_path):
    rows = peng.run(tmp_path)
    write_reproduction(rows, tmp_path)
    with open(tmp_path / "reproduction.csv") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == ["paper", "quantity", "paper_value", "simulated_value", "unit", "status"]
    status = {r["quantity"]: r["status"] for r in table}
    assert status["steady-state max tracking error |e| (t >= 2 s)"] == "differs"
    assert status["peak motor torque"] == "reproduced"
    need = float(next(r["simulated_value"] for r in table if r["quantity"].startswith("K_p needed")))
    assert 500 < need < 8000
    assert (tmp_path / "peng_figs5-7.png").stat().st_size > 10_000


def test_simulate_step_bisects_kp_to_the_claim_and_the_error_scales_as_one_over_kp():
    """The simulate step alone, with a 6-step bisection: e ≈ D̂⁻¹F_h/K_p, so the K_p that
    brings max |e| to 1.2 mm is ≈ 500·e(500)/1.2 mm; it is bracketed (meets the claim, one
    bracket below does not); and leaving the arm out of the model adds an unmodelled load."""
    iters = 6
    res = peng.simulate_experiment(bisection_iters=iters)

    def max_err(log):
        return np.linalg.norm(peng.steady_errors(log), axis=1).max()

    e500 = max_err(res.log)
    assert res.kp_needed == pytest.approx(500.0 * e500 / peng.ERROR_CLAIM_M, rel=0.25)
    width = (8000.0 - 500.0) / 2 ** iters
    assert max_err(peng.run_experiment(kp=res.kp_needed)) <= peng.ERROR_CLAIM_M
    assert max_err(peng.run_experiment(kp=res.kp_needed - width)) > peng.ERROR_CLAIM_M
    assert max_err(res.log_no_arm) > 1.5 * e500
