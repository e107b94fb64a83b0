"""Reproduction of Peng, Hou & Wang's circular passive-training simulation (peng §III).

The experiment as printed: five-bar + arm of Table I, PD computed torque (eq 22) with the
full model (all three branches) in the controller, K_p = 500·I, K_d = 150·I, motor torques
saturated at ±5 N·m, the circle of eq 26 (R = 0.15 m, T_d = 8 s, centre (0, 0.4) m) twice,
starting at rest at the centre, the perpendicular 5 N human disturbance of eqs 27-28,
RK4 at 1 ms. "Steady state" is t ≥ 2 s (after the saturated approach from the centre).

Why the paper's "≤ 1.2 mm" does not follow from its own parameters: computed torque
cancels the modelled dynamics but not the human force, so with the disturbance F_h the
error obeys ë + K_d ė + K_p e = −D̂⁻¹ F_h. F_h varies slowly (period 4 s) compared with the
closed loop (poles −3.4 and −147 s⁻¹), so e ≈ −D̂⁻¹F_h / K_p: with ‖F_h‖ ≤ 5 N and the task-space
inertia D̂ ≈ 3 kg along the circle, ‖e‖ reaches 5/(3·500) ≈ 3.3 mm — the simulation gives
3.5 mm. Reaching 1.2 mm needs K_p ≈ 1,600 s⁻² (bisection below, K_d = 150 kept), or a
disturbance ~3× smaller, or feedback of the measured human force; none is stated in the
paper, so the row is marked ``differs`` and nothing is tuned.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from rehab_envs.controllers.computed_torque import ComputedTorque
from rehab_envs.io import save_figure
from rehab_envs.patients.published import PengDisturbance
from rehab_envs.plants.five_bar import FiveBar
from rehab_envs.reproduce.common import Row, simulate
from rehab_envs.tasks.circle import PengCircle

PAPER = "peng"
SETTLE_S = 2.0
ERROR_CLAIM_M = 1.2e-3


def run_experiment(kp: float = 500.0, kd: float = 150.0, exclude_human: bool = False):
    """The paper's simulation; returns the full 1 kHz log."""
    plant, task = FiveBar(), PengCircle(n_periods=2.0, start="centre")
    return simulate(plant, ComputedTorque(kp=kp, kd=kd), task, PengDisturbance(), [1.0],
                    task.duration_s, model_p=plant.model_param_array(exclude_human=exclude_human))


def steady_errors(log) -> np.ndarray:
    return (log["x_des"] - log["x"])[log["t"] >= SETTLE_S]


def kp_needed(target_m: float = ERROR_CLAIM_M, kd: float = 150.0, iters: int = 12) -> float:
    """Smallest K_p (K_d fixed) whose steady-state max error is ≤ target, by bisection."""
    lo, hi = 500.0, 8000.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(steady_errors(run_experiment(kp=mid, kd=kd)), axis=1).max() <= target_m:
            hi = mid
        else:
            lo = mid
    return hi


class PengResult(NamedTuple):
    """What :func:`simulate_experiment` produces (1 kHz logs as from :func:`simulate`)."""

    log: dict               # the printed experiment: full model (arm included) in the CT law
    log_no_arm: dict        # the same with the arm left out of the controller's model
    kp_needed: float        # 1/s², :func:`kp_needed` at K_d = 150


def simulate_experiment(bisection_iters: int = 12) -> PengResult:
    """The printed experiment, its variant without the arm in the model, and the K_p
    bisection (``bisection_iters`` steps from [500, 8000] s⁻²)."""
    return PengResult(run_experiment(), run_experiment(exclude_human=True),
                      kp_needed(iters=bisection_iters))


def compare(res: PengResult) -> list[Row]:
    """The paper-vs-ours rows: the "≤ 1.2 mm" claim (Fig. 6), the torques (Fig. 7)."""
    log = res.log
    e = steady_errors(log)
    en = np.linalg.norm(e, axis=1)
    lim = FiveBar().params.motor_torque_limit_nm
    sat = np.any(np.abs(log["u"]) >= lim - 1e-9, axis=1)
    en_nh = np.linalg.norm(steady_errors(res.log_no_arm), axis=1)
    need = res.kp_needed
    why = ("CT does not cancel the human force: e ≈ D̂⁻¹F_h/K_p ≈ 5 N/(3 kg·500 s⁻²) ≈ 3.3 mm; "
           f"1.2 mm would need K_p ≈ {need:.0f} s⁻² with K_d = 150 (not stated in the paper)")
    return [
        Row(PAPER, "steady-state max tracking error |e| (t >= 2 s)", ERROR_CLAIM_M,
            float(en.max()), "m", claim="at_most", note=why),
        Row(PAPER, "steady-state max |e_x| (t >= 2 s)", ERROR_CLAIM_M, float(np.abs(e[:, 0]).max()),
            "m", claim="at_most", note="per-axis reading of Fig. 6; same cause"),
        Row(PAPER, "steady-state max |e_y| (t >= 2 s)", ERROR_CLAIM_M, float(np.abs(e[:, 1]).max()),
            "m", claim="at_most", note="per-axis reading of Fig. 6; same cause"),
        Row(PAPER, "steady-state RMS tracking error |e| (t >= 2 s)", None,
            float(np.sqrt(np.mean(en ** 2))), "m"),
        Row(PAPER, "peak motor torque", lim, float(np.abs(log["u"]).max()), "N·m", rel_tol=1e-6,
            note="the approach from the centre saturates both motors (Fig. 7)"),
        Row(PAPER, "time with a motor in saturation", None, float(sat.sum() * 1e-3), "s"),
        Row(PAPER, "steady-state max |e| with the arm left out of the controller's model", None,
            float(en_nh.max()), "m",
            note="the arm's inertia then acts as an unmodelled load as well"),
        Row(PAPER, "K_p needed for max |e| <= 1.2 mm (K_d = 150)", None, need, "1/s²"),
    ]


def run(out_dir: Path) -> list[Row]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = simulate_experiment()
    rows = compare(res)
    _figure(res.log, res.log_no_arm, out_dir / "peng_figs5-7.png")
    return rows


def _figure(log, log_nh, path: Path) -> None:
    """Figs. 5-7 of the paper (path, errors, torques) and the eqs 27-28 disturbance."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["t"]
    e = log["x_des"] - log["x"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    ax[0, 0].plot(log["x_des"][:, 0], log["x_des"][:, 1], "k--", lw=1, label="desired")
    ax[0, 0].plot(log["x"][:, 0], log["x"][:, 1], "C0", lw=1, label="actual")
    ax[0, 0].set(xlabel="x (m)", ylabel="y (m)", title="Fig. 5: circular path from the centre",
                 aspect="equal")
    ax[0, 0].legend()
    ax[0, 1].plot(t, e[:, 0] * 1e3, label="e_x")
    ax[0, 1].plot(t, e[:, 1] * 1e3, label="e_y")
    e_nh = log_nh["x_des"] - log_nh["x"]
    ax[0, 1].plot(log_nh["t"], np.linalg.norm(e_nh, axis=1) * 1e3, "C3", lw=0.8,
                  label="|e|, arm not in model")
    ax[0, 1].axhline(1.2, color="k", ls=":", lw=1, label="paper: 1.2 mm")
    ax[0, 1].axhline(-1.2, color="k", ls=":", lw=1)
    ax[0, 1].set(xlabel="t (s)", ylabel="error (mm)", ylim=(-10, 10),
                 title="Fig. 6: tracking errors (t ≥ 2 s is steady state)")
    ax[0, 1].legend(fontsize=8)
    ax[1, 0].plot(t, log["u"][:, 0], label="τ1")
    ax[1, 0].plot(t, log["u"][:, 1], label="τ2")
    ax[1, 0].set(xlabel="t (s)", ylabel="motor torque (N·m)", title="Fig. 7: torques (±5 N·m)")
    ax[1, 0].legend()
    ax[1, 1].plot(t, log["f_h"][:, 0], label="F_hx")
    ax[1, 1].plot(t, log["f_h"][:, 1], label="F_hy")
    ax[1, 1].set(xlabel="t (s)", ylabel="human force (N)", title="eqs 27-28: disturbance")
    ax[1, 1].legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
