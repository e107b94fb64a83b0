"""Reproduce Chen et al.'s experiments (chen §V) with the simulated NTUH-ARM + arm.

Experiments (figures named after the paper's):

- **Passive mode** (§V-A, Fig. 12): elbow flexion/extension with shoulder internal/external
  rotation (:class:`~rehab_envs.tasks.spline.ElbowShoulderRotation`), K_g = 0, K_s = I, a
  relaxed patient (zero voluntary torque). RMSE of θ_h vs θ_d. The paper's 1.04° / 0.3°
  are from the real robot; here the only disturbance is the joint friction the controller's
  model leaves out (τ_dis of eq 31). The headline rows use eq 35 as printed,
  ``u = e_r2 + ρ sgn(e_r1 + e_r2)`` (``phi = 0``; ρ = 50 rad/s² is ours, the paper gives
  none). Sampled with a zero-order hold at step h, the sign law chatters in a band
  |s| ~ ρh, so its RMSE is first order in h (0.45° at 1 ms, halving with every halving
  of h) and the continuous-time law of eqs 36–38 tracks exactly once on the surface.
  :func:`passive_sign_law` therefore halves h from 1 ms until one more halving changes
  both RMSEs by less than :data:`CONVERGENCE_TOL_DEG` and reports the finer step's value
  and the step. The project's boundary-layer variant (sat(s/φ), φ = 0.1 rad/s, the
  controller's default) is reported as extra rows: it converges at 1 ms but leaves
  s ≈ φ ξ/ρ inside the layer, hence a friction-set error. Chattering of each:
  :func:`chattering_rms` (N·m).
- **Window cleaning** (§V-B, Figs 13–15): the 40 s spiral in active mode (K_g = I) and in
  assistive mode (k_sh = k_sv = 1.3), K_s = 0, with the same simulated patient. The
  patient's work ``W = ∫ Σ_i |τ_hi θ̇_hi| dt`` over the two shoulder joints (τ_h the
  gravity-compensated voluntary torque, which the noise-free sensors of eqs 2–5 recover
  exactly). The paper's 131.72 J / 109.98 J come from a real patient; a gravity-free arm
  moved along the spiral needs only ``|M θ̈_d + C θ̇_d|`` ≈ 0.2 N·m (computed), so the
  printed ±8–15 N·m torques cannot be the inertial torques of eq 10 — they must carry
  residual gravity, co-contraction or the robot's friction, which no model in the paper
  states. We report our values and the ratio; with an ideal amplification every torque
  term of eq 10 is divided by K_g, so the ratio tends to 1/1.3 = 0.77 for a patient who
  tracks the same path (paper 0.835).
- **Assist-as-needed** (§V-C, Figs 16–17): the elbow + rotation task in AAN mode (eq 24)
  with a patient who is weak in elbow flexion and limited in rotation: k_s switches on only
  while the patient lags in his direction of motion (checked: never while at/ahead).
- **Smoothness** (§V-D, Figs 20–21): THD of the elbow angle in the 90° → 10° exercise
  (AAN mode) for a patient with strong tremor ("session 5") and with mild tremor
  ("session 9"). THD per §V-D: power of all components except the fundamental divided by
  the fundamental's power, one-sided spectrum of the mean-removed angle over an integer
  number of repetitions (the paper does not say whether non-harmonic components count;
  :func:`thd` reports both). The simulated THD is set by the assumed tremor amplitudes
  (ours), so it is an illustration of the metric, not a reproduction of 555.65e-3 /
  232.06e-3.

The patient (``chen_patient_force``) is a small kernel written here because the paper
publishes no patient model: a PD follower of the task (gains ``kp``, ``kd``) whose torque
is saturated by a direction-dependent capacity (``cap_pos`` for positive, ``cap_neg`` for
negative torque; N·m) plus a sinusoidal tremor (amplitude per joint, frequency in Hz); it
aims at ``θ_d + lead·θ̇_d`` (an anticipating patient is ahead where strong enough).
M_a of eq 19 is the diagonal of the model's D at the start, so τ_a is a torque of the
arm's scale (the paper gives no value; M_a cancels in eq 21).
All its numbers are *ours* and listed in :data:`PATIENTS`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from rehab_envs.controllers.aan import AANController
from rehab_envs.core.components import Patient
from rehab_envs.core.simulation import Simulation
from rehab_envs.io import save_figure
from rehab_envs.plants.ntuh_arm import NTUHArm, arm_dynamics, frames
from rehab_envs.reproduce.common import Row, write_reproduction
from rehab_envs.tasks.spline import ClinicalElbow, ElbowShoulderRotation, WindowCleaning

PAPER = "chen"
DEG = 180.0 / np.pi
DT = 0.001
#: passive mode, eq 35: halve the step until one more halving moves both RMSEs by less (deg)
CONVERGENCE_TOL_DEG = 0.05
#: chattering = RMS of the commanded torque's content above this frequency (Hz)
CHATTER_CUTOFF_HZ = 20.0


@njit(cache=True)
def chen_patient_force(t, x, xd, des, F_robot, J_h, pat_p, mem, noise, dt, f=None,
                       diag=None):
    """``pat_p = [kp (m), kd (m), cap_pos (m), cap_neg (m), tremor_amp (m), tremor_hz,
    lead_s]``: PD toward the anticipated target ``θ_d + lead·θ̇_d``."""
    m = x.shape[0]
    if f is None:
        f = np.empty(m)
    if diag is None:
        diag = np.empty(0)
    w = 2.0 * np.pi * pat_p[5 * m]
    lead = pat_p[5 * m + 1]
    for i in range(m):
        target = des[i] + lead * des[m + i]
        u = pat_p[i] * (target - x[i]) + pat_p[m + i] * (des[m + i] - xd[i])
        u = min(max(u, -pat_p[3 * m + i]), pat_p[2 * m + i])
        f[i] = u + pat_p[4 * m + i] * np.sin(w * t)
    return f, diag


def patient_params(kp, kd, cap_pos, cap_neg, tremor_amp=0.0, tremor_hz=0.0, lead_s=0.0, m=4):
    v = [np.broadcast_to(np.asarray(a, float), (m,)) for a in (kp, kd, cap_pos, cap_neg, tremor_amp)]
    return np.concatenate(v + [[float(tremor_hz), float(lead_s)]])


#: simulated patients (*ours*): gains N·m/rad and N·m·s/rad, capacities N·m
PATIENTS = {
    "relaxed": dict(kp=0.0, kd=0.0, cap_pos=0.0, cap_neg=0.0),
    "window": dict(kp=20.0, kd=4.0, cap_pos=15.0, cap_neg=15.0),
    # weak elbow flexion (+) and external rotation (−, sign ours): lags in those phases
    # anticipates by 0.3 s (ahead where strong enough); very weak in elbow flexion (+) and
    # limited to 2 N·m in shoulder rotation: lags while flexing / rotating outward
    "aan": dict(kp=20.0, kd=4.0, cap_pos=(15.0, 15.0, 2.0, 0.03),
                cap_neg=(15.0, 15.0, 2.0, 2.0), lead_s=0.3),
    "session5": dict(kp=20.0, kd=4.0, cap_pos=15.0, cap_neg=15.0,
                     tremor_amp=(0, 0, 0, 0.8), tremor_hz=4.0),
    "session9": dict(kp=20.0, kd=4.0, cap_pos=15.0, cap_neg=15.0,
                     tremor_amp=(0, 0, 0, 0.3), tremor_hz=4.0),
}


class ChenPatient(Patient):
    """The reproduction's simulated patient: :func:`chen_patient_force` with the fixed
    parameters ``pat_p`` (:func:`patient_params`; *ours*)."""

    name = "chen_pd"
    force = staticmethod(chen_patient_force)
    n_noise = 0
    diag_names: tuple[str, ...] = ()

    def __init__(self, pat_p):
        self.pat_p = np.asarray(pat_p, dtype=float)

    def reset(self, rng, plant, task):
        return self.pat_p.copy(), np.zeros(0), {"profile": self.name}


def simulate(plant, controller, task, pat_p, assist=None, model_p=None, duration_s=None,
             dt=None):
    """Run one episode in a :class:`~rehab_envs.core.simulation.Simulation` at step ``dt``
    (s; default :data:`DT`: control period = RK4 step, zero-order hold), without noise;
    returns the named log columns."""
    dt = DT if dt is None else float(dt)
    sim = Simulation(plant, controller.bind(plant), ChenPatient(pat_p), task, dt_s=dt,
                     model_params=model_p)
    sim.reset(0, assist=None if assist is None else np.asarray(assist, float))
    n = int(round((duration_s or task.duration_s) / dt))
    block = sim.run(n, sim.state.assist)
    if block.n_done < n:
        raise RuntimeError(f"chen: simulation became non-finite after {block.n_done} of {n} "
                           f"steps")
    out = block.as_dict()
    m = plant.dim
    cd = out["cdiag"]
    out["k_s"], out["theta_ref"] = cd[:, :m], cd[:, m:2 * m]
    out["tau_a"], out["s_r"] = cd[:, 3 * m:4 * m], cd[:, 4 * m:5 * m]
    out["dt"] = dt
    return out


def _ma(plant, task) -> np.ndarray:
    """diag of the controller model's D at the task start (M_a of eq 22, ours)."""
    x0, v0 = task.start()
    D = plant.kernels.model(plant.initial_state(x0, v0), plant.model_param_array())[2]
    return np.diag(D).copy()


def rmse_deg(log, j) -> float:
    e = log["x_des"][:, j] - log["x"][:, j]
    return float(np.sqrt(np.mean(e * e)) * DEG)


def patient_work(log, joints) -> float:
    """``∫ Σ |τ_h θ̇_h| dt`` over ``joints`` (J)."""
    p = np.abs(log["f_h"][:, joints] * log["xdot"][:, joints]).sum(axis=1)
    return float(p.sum() * DT)


def thd(signal, n_periods: int) -> tuple[float, float]:
    """(THD over all non-fundamental components, THD over harmonics only), power ratios.

    ``signal`` must span exactly ``n_periods`` periods of the fundamental, so the
    fundamental is FFT bin ``n_periods`` and harmonic k is bin ``k·n_periods``.
    """
    x = np.asarray(signal, float) - np.mean(signal)
    P = np.abs(np.fft.rfft(x)) ** 2
    P[0] = 0.0
    p1 = P[n_periods]
    harmonics = P[2 * n_periods::n_periods].sum()
    return float((P.sum() - p1) / p1), float(harmonics / p1)


def spiral_inertial_torque(plant, task) -> float:
    """max over the path of |M θ̈_d + C θ̇_d| on the two shoulder joints (N·m)."""
    p = plant.param_array()
    best = 0.0
    for d in task.sample(np.arange(0.0, task.duration_s, 0.01)):
        q, qd, qdd = d[:4], d[4:8], d[8:12]
        M, C, _ = arm_dynamics(q, qd, p)
        tau = M @ qdd + C @ qd
        best = max(best, float(np.abs(tau[:2]).max()))
    return best


def chattering_rms(log, j, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> float:
    """Chattering of the commanded torque on coordinate j: the RMS (N·m) of its content
    above ``cutoff_hz`` (one-sided spectrum of the whole run, Parseval).

    The passive task's references lie below 2 Hz, so everything above 20 Hz is the
    control law's own switching. Unlike the step-to-step change :func:`torque_step_rms`
    it does not depend on the step for the sign law (its torque jumps by ≈ 2ρ D_jj at
    any rate).
    """
    F = np.asarray(log["F_cmd"][:, j], float)
    n = F.shape[0]
    X = np.fft.rfft(F - F.mean())
    f = np.fft.rfftfreq(n, float(log.get("dt", DT)))
    w = np.full(X.shape[0], 2.0)        # one-sided: each bin stands for ±f ...
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0                      # ... except DC and Nyquist
    hi = f > cutoff_hz
    return float(np.sqrt(np.sum(w[hi] * np.abs(X[hi]) ** 2)) / n)


def torque_step_rms(log, j) -> float:
    """RMS of the commanded torque's change between consecutive steps (N·m per step)."""
    return float(np.sqrt(np.mean(np.diff(log["F_cmd"][:, j]) ** 2)))


def passive_sign_law(plant, task, pat_p, dt0: float = DT, tol_deg: float = CONVERGENCE_TOL_DEG,
                     max_halvings: int = 6):
    """Passive mode with eq 35 as printed (``phi = 0``): halve the step from ``dt0`` until
    one more halving changes the elbow and shoulder-rotation RMSEs by less than ``tol_deg``.

    Returns ``(log at the finer step, history)``; ``history`` lists
    ``(dt, rmse elbow, rmse rotation)`` for every step tried (deg).
    """
    ctrl = AANController(mode="passive", phi=0.0)
    dt = float(dt0)
    log = simulate(plant, ctrl, task, pat_p, dt=dt)
    hist = [(dt, rmse_deg(log, 3), rmse_deg(log, 2))]
    for _ in range(max_halvings):
        dt *= 0.5
        log = simulate(plant, ctrl, task, pat_p, dt=dt)
        hist.append((dt, rmse_deg(log, 3), rmse_deg(log, 2)))
        if max(abs(hist[-1][1] - hist[-2][1]), abs(hist[-1][2] - hist[-2][2])) < tol_deg:
            return log, hist
    raise RuntimeError(f"chen: eq 35 passive RMSE not converged to {tol_deg} deg after "
                       f"{max_halvings} halvings: {hist}")


# ---- simulate the four experiments -------------------------------------------------------

class PassiveRuns(NamedTuple):
    """§V-A passive mode (Fig. 12), relaxed patient, on :class:`ElbowShoulderRotation`."""

    sign: dict              # eq 35 as printed (phi = 0) at the converged step
    history: list           # (dt s, RMSE elbow deg, RMSE rotation deg) for every step tried
    boundary: dict          # the project's boundary layer (phi = 0.1 rad/s) at DT
    boundary_half: dict     # the same at DT / 2


class WindowRuns(NamedTuple):
    """§V-B window cleaning (Figs. 13-15) with the "window" patient."""

    active: dict            # K_g = I
    assistive: dict         # k_sh = k_sv = 1.3
    inertial_torque_nm: float   # max |M θ̈_d + C θ̇_d| on the shoulder along the path


class AANRun(NamedTuple):
    """§V-C assist-as-needed (Figs. 16-17) with the "aan" patient."""

    log: dict


class SmoothnessRuns(NamedTuple):
    """§V-D THD of the 90° → 10° elbow exercise (Figs. 20-21) in AAN mode."""

    logs: dict              # "session5" / "session9" → log
    n_reps: int             # repetitions = periods of the fundamental in each log
    ideal_elbow: np.ndarray  # the defined trajectory's elbow angle (rad) at DT


class ChenRuns(NamedTuple):
    passive: PassiveRuns
    window: WindowRuns
    aan: AANRun
    smoothness: SmoothnessRuns


def simulate_passive(plant, task=None) -> PassiveRuns:
    """eq 35 with the step halved to convergence (:func:`passive_sign_law`) and the
    boundary-layer variant at 1 ms and 0.5 ms; ``task`` defaults to the paper's."""
    task = ElbowShoulderRotation() if task is None else task
    relaxed = patient_params(**PATIENTS["relaxed"])
    sign, hist = passive_sign_law(plant, task, relaxed)
    bl = simulate(plant, AANController(mode="passive"), task, relaxed)
    bl_half = simulate(plant, AANController(mode="passive"), task, relaxed, dt=DT / 2)
    return PassiveRuns(sign, hist, bl, bl_half)


def simulate_window(plant, task=None) -> WindowRuns:
    """The spiral (default :class:`WindowCleaning`) in active and in assistive mode."""
    win = WindowCleaning() if task is None else task
    pw = patient_params(**PATIENTS["window"])
    act = simulate(plant, AANController(mode="active"), win, pw)
    ass = simulate(plant, AANController(mode="assistive"), win, pw)
    return WindowRuns(act, ass, spiral_inertial_torque(plant, win))


def simulate_aan(plant, task=None) -> AANRun:
    """AAN mode (eq 24) on ``task`` (default :class:`ElbowShoulderRotation`)."""
    task = ElbowShoulderRotation() if task is None else task
    return AANRun(simulate(plant, AANController(mode="aan", m_a=_ma(plant, task)), task,
                           patient_params(**PATIENTS["aan"])))


def simulate_smoothness(plant, n_reps: int = 6) -> SmoothnessRuns:
    """The clinical elbow exercise (``n_reps`` repetitions) for the two tremor patients."""
    elbow = ClinicalElbow(n_reps=n_reps)
    ideal = elbow.sample(np.arange(0.0, elbow.duration_s, DT))[:, 3]
    logs = {sess: simulate(plant, AANController(mode="aan", m_a=_ma(plant, elbow)), elbow,
                           patient_params(**PATIENTS[sess]))
            for sess in ("session5", "session9")}
    return SmoothnessRuns(logs, n_reps, ideal)


def simulate_experiments(plant) -> ChenRuns:
    return ChenRuns(simulate_passive(plant), simulate_window(plant), simulate_aan(plant),
                    simulate_smoothness(plant))


# ---- compare: the paper-vs-ours rows ------------------------------------------------------

_REAL = ("the paper's value is from the real robot (backlash, sensor noise, its own loop "
         "rate, unmodelled dynamics); a simulation of it should do at least as well")
_PASSIVE_JOINTS = ((3, "elbow flexion/extension", 1.04),
                   (2, "shoulder internal/external rotation", 0.3))


def passive_rows(r: PassiveRuns) -> list[Row]:
    """eq 35's RMSEs (headline), the boundary layer's (extra), and both laws' chattering."""
    sign, hist = r.sign, r.history
    h, h_prev = hist[-1][0], hist[-2][0]
    d_el, d_rot = abs(hist[-1][1] - hist[-2][1]), abs(hist[-1][2] - hist[-2][2])
    sign_1k = hist[0]
    trail = ", ".join(f"{dt * 1e6:g} µs: {e:.3f}°/{r_:.3f}°" for dt, e, r_ in hist)
    note_sign = (f"eq 35 as printed, u = e_r2 + ρ·sgn(e_r1 + e_r2) (λ = 1/s as printed, "
                 f"ρ = 50 rad/s² ours); simulated at step h = {h * 1e6:g} µs (control period = "
                 f"RK4 step, zero-order hold): halving from {h_prev * 1e6:g} µs changed the RMSE "
                 f"by {d_el:.3f}° (elbow) / {d_rot:.3f}° (rotation), below the "
                 f"{CONVERGENCE_TOL_DEG}° criterion. The sign law's error is a sampling artefact, "
                 f"first order in h (elbow/rotation RMSE by step: {trail}); the continuous law "
                 f"tracks exactly on the surface. The only disturbance simulated is the joint "
                 f"friction left out of the controller's model; {_REAL}")
    rows = [Row(PAPER, f"passive RMSE {name}", pv, rmse_deg(sign, j), "deg", claim="at_most",
                note=note_sign) for j, name, pv in _PASSIVE_JOINTS]
    rows.append(Row(PAPER, "passive eq 35 simulation step h", None, h * 1e6, "µs"))
    for j, name, v in ((3, "elbow", sign_1k[1]), (2, "shoulder rotation", sign_1k[2])):
        rows.append(Row(PAPER, f"passive RMSE {name}, eq 35 at the 1 kHz loop", None, v, "deg"))
    passive = r.boundary
    bl_d = max(abs(rmse_deg(passive, j) - rmse_deg(r.boundary_half, j)) for j in (2, 3))
    note_bl = ("the project's boundary-layer variant, sgn(s) replaced by sat(s/φ) with "
               "φ = 0.1 rad/s (the controller's default, ours), at h = 1 ms (halving the step "
               f"changes the RMSE by {bl_d:.4f}°): inside the layer the law is a gain ρ/φ = 500/s "
               "on s, so the friction disturbance ξ leaves s ≈ φξ/ρ and e_r1 follows it "
               "(ė_r1 = −λe_r1 + s, λ = 1/s): the error is set by φ and our friction, not by "
               f"the paper's law; {_REAL}")
    for j, name, pv in _PASSIVE_JOINTS:
        v = rmse_deg(passive, j)
        why = "" if v <= pv else f"; {v:.2f}° > {pv}°: φ too wide for this joint's friction"
        rows.append(Row(PAPER, f"passive RMSE {name}, project's boundary layer φ = 0.1 rad/s",
                        pv, v, "deg", claim="at_most", note=note_bl + why))
    note_ch = (f"chattering = RMS of the commanded joint torque's content above "
               f"{CHATTER_CUTOFF_HZ:g} Hz (N·m, one-sided spectrum of the whole 24 s run; the "
               "references lie below 2 Hz)")
    for j, name in ((3, "elbow"), (2, "shoulder rotation")):
        rows.append(Row(PAPER, f"passive torque chattering {name}, eq 35 sign law", None,
                        chattering_rms(sign, j), "N·m",
                        note=note_ch + f"; at h = {h * 1e6:g} µs; RMS step-to-step change "
                                       f"{torque_step_rms(sign, j):.3g} N·m per step"))
        rows.append(Row(PAPER, f"passive torque chattering {name}, project's boundary layer",
                        None, chattering_rms(passive, j), "N·m",
                        note=note_ch + f"; at h = 1 ms; RMS step-to-step change "
                                       f"{torque_step_rms(passive, j):.3g} N·m per step"))
    return rows


def window_rows(r: WindowRuns) -> list[Row]:
    """The patient's work in both modes, their ratio, peak torques and RMSEs (Figs. 13-15)."""
    act, ass, inert = r.active, r.assistive, r.inertial_torque_nm
    w_act, w_ass = patient_work(act, [0, 1]), patient_work(ass, [0, 1])
    note_w = (f"simulated patient (PD follower, ours); a gravity-free arm needs at most "
              f"{inert:.3f} N·m to move along the 40 s spiral (eq 10), so the paper's joules "
              "(and its ±8-15 N·m torques) must include loads the paper's model does not "
              "contain; only the ratio is comparable")
    rows = [
        Row(PAPER, "window cleaning patient work, active mode (K_g = I)", 131.72, w_act,
            "J", note=note_w),
        Row(PAPER, "window cleaning patient work, assistive mode (k_sh = k_sv = 1.3)",
            109.98, w_ass, "J", note=note_w),
        Row(PAPER, "window cleaning work ratio assistive / active", 109.98 / 131.72,
            w_ass / w_act, "1", rel_tol=0.05,
            note="ideal amplification divides each torque term of eq 10 by K_g, so a "
                 "patient tracking the same path needs ≈1/1.3 = 0.77 of the torque; "
                 "the real patient's 0.835 reflects his own strategy"),
    ]
    for lab, log, pv in (("active", act, (8.0, 15.0)), ("assistive", ass, (8.0, 10.0))):
        for j, name in ((0, "horizontal ab/adduction"), (1, "flexion/extension")):
            rows.append(Row(PAPER, f"window cleaning peak |patient torque| {name}, {lab}", pv[j],
                            float(np.abs(log["f_h"][:, j]).max()), "N·m", note=note_w))
    rows += [
        Row(PAPER, "max inertial torque of the spiral |M θ̈_d + C θ̇_d| (shoulder)",
            None, inert, "N·m"),
        Row(PAPER, "window cleaning RMSE shoulder (sh, sv), active", None,
            math.hypot(rmse_deg(act, 0), rmse_deg(act, 1)), "deg"),
        Row(PAPER, "window cleaning RMSE shoulder (sh, sv), assistive", None,
            math.hypot(rmse_deg(ass, 0), rmse_deg(ass, 1)), "deg"),
    ]
    return rows


def aan_rows(r: AANRun) -> list[Row]:
    """eq 24: how often k_s = 1, and that it never is while the patient is at/ahead."""
    aan = r.log
    rows: list[Row] = []
    for j, name in ((3, "elbow"), (2, "shoulder rotation")):
        ks = aan["k_s"][:, j]
        lag = aan["xdot"][:, j] * (aan["x_des"][:, j] - aan["x"][:, j])
        rows.append(Row(PAPER, f"AAN fraction of time assisting, {name}", None,
                        float(ks.mean()), "1"))
        rows.append(Row(PAPER, f"AAN steps assisting while at/ahead of the trajectory, {name}",
                        0.0, float(np.sum((ks > 0) & (lag <= 0))), "steps", abs_tol=0.0,
                        note="eq 24: k_s = 1 only if θ̇_h (θ_d − θ_h) > 0"))
        rows.append(Row(PAPER, f"AAN RMSE {name}", None, rmse_deg(aan, j), "deg"))
    return rows


def smoothness_rows(r: SmoothnessRuns) -> list[Row]:
    """§V-D THD of the elbow torque and angle per tremor patient, and of the trajectory."""
    n_rep = r.n_reps
    thd_ideal = thd(r.ideal_elbow, n_rep)
    rows: list[Row] = []
    for sess, pv in (("session5", 555.65e-3), ("session9", 232.06e-3)):
        lg = r.logs[sess]
        t_all, t_harm = thd(lg["x"][:, 3], n_rep)
        q_all, _ = thd(lg["f_h"][:, 3], n_rep)
        rows.append(Row(PAPER, f"THD elbow patient torque, {sess}-like patient", pv, q_all, "1",
                        note="the paper transforms angle and torque; which one its THD is of "
                             "is not stated"))
        rows.append(Row(PAPER, f"THD elbow angle, {sess}-like patient", pv, t_all, "1",
                        note=f"tremor amplitude {PATIENTS[sess]['tremor_amp'][3]} N·m at "
                             f"{PATIENTS[sess]['tremor_hz']} Hz (ours); harmonics-only THD "
                             f"{t_harm:.4g}; the defined trajectory itself has THD "
                             f"{thd_ideal[0]:.4g}"))
    rows.append(Row(PAPER, "THD elbow angle, defined trajectory (no patient)", None,
                    thd_ideal[0], "1"))
    return rows


def compare(runs: ChenRuns) -> list[Row]:
    return (passive_rows(runs.passive) + window_rows(runs.window) + aan_rows(runs.aan)
            + smoothness_rows(runs.smoothness))


def figures(out_dir: Path, plant, runs: ChenRuns) -> None:
    """Figs. 12-17 and 21."""
    _fig_passive(out_dir, runs.passive.boundary, runs.passive.sign)
    _fig_window(out_dir, plant, runs.window.active, runs.window.assistive)
    _fig_aan(out_dir, runs.aan.log)
    _fig_thd(out_dir, runs.smoothness.logs, runs.smoothness.n_reps)


def run(out_dir: Path) -> list[Row]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = NTUHArm()
    runs = simulate_experiments(plant)
    rows = compare(runs)
    figures(out_dir, plant, runs)
    write_reproduction(rows, out_dir)
    return rows


# ---- figures ------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _fig_passive(out_dir, log, sign):
    plt = _plt()
    fig, ax = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    t = log["t"]
    for c, (j, name) in enumerate(((3, "elbow flexion/extension"), (2, "shoulder int/ext rotation"))):
        ax[0, c].plot(t, log["x_des"][:, j] * DEG, "r")
        ax[0, c].set_title(f"{name}: defined trajectory")
        ax[1, c].plot(t, log["x"][:, j] * DEG, "k")
        ax[1, c].set_title("measured")
        ax[2, c].plot(t, (log["x_des"][:, j] - log["x"][:, j]) * DEG,
                      label="boundary layer (project's), 1 ms")
        k = max(1, int(round(DT / sign["dt"])))    # plot the fine-step run at 1 ms
        ax[2, c].plot(sign["t"][::k], (sign["x_des"][::k, j] - sign["x"][::k, j]) * DEG, alpha=0.6,
                      label=f"eq 35 sign law, {sign['dt'] * 1e6:g} µs")
        ax[2, c].set_title("error (deg)")
        ax[2, c].set_xlabel("t (s)")
    ax[2, 0].legend()
    fig.tight_layout()
    save_figure(fig, out_dir / "fig12_passive.png", dpi=100)
    plt.close(fig)


def _hand_xz(plant, q):
    p = plant.param_array()
    return np.array([frames(qi, p)[0][4][[0, 2]] for qi in q[::50]])


def _fig_window(out_dir, plant, act, ass):
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(9, 4))
    for a, log, lab in ((ax[0], act, "(a) active"), (ax[1], ass, "(b) assistive")):
        h = _hand_xz(plant, log["x"])
        d = _hand_xz(plant, log["x_des"])
        a.plot(d[:, 0], d[:, 1], "r--", label="defined")
        a.plot(h[:, 0], h[:, 1], "k", label="hand")
        a.set_title(lab)
        a.set_xlabel("x (m, patient's right +)")
        a.set_ylabel("z (m)")
        a.axis("equal")
    ax[0].legend()
    fig.tight_layout()
    save_figure(fig, out_dir / "fig13_window_path.png", dpi=100)
    plt.close(fig)
    for log, name in ((act, "fig14_window_active.png"), (ass, "fig15_window_assistive.png")):
        fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
        for c, (j, lab) in enumerate(((0, "shoulder horizontal ab/ad"), (1, "shoulder flex/ext"))):
            ax[0, c].plot(log["t"], log["x_des"][:, j] * DEG, "r", label="defined")
            ax[0, c].plot(log["t"], log["x"][:, j] * DEG, "k", label="measured")
            ax[0, c].set_title(f"{lab} (deg)")
            ax[1, c].plot(log["t"], log["f_h"][:, j], "k")
            ax[1, c].set_title("patient torque (N·m)")
            ax[1, c].set_xlabel("t (s)")
        ax[0, 0].legend()
        fig.tight_layout()
        save_figure(fig, out_dir / name, dpi=100)
        plt.close(fig)


def _fig_aan(out_dir, log):
    plt = _plt()
    for j, name, fn in ((3, "elbow flexion/extension", "fig16_aan_elbow.png"),
                        (2, "shoulder int/ext rotation", "fig17_aan_rotation.png")):
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        t = log["t"]
        ax[0].plot(t, log["x_des"][:, j] * DEG, "r", label="defined")
        ax[0].plot(t, log["x"][:, j] * DEG, "k", label="measured")
        ax[0].fill_between(t, *ax[0].get_ylim(), where=log["k_s"][:, j] > 0, color="g",
                           alpha=0.15, label="k_s = 1")
        ax[0].set_ylabel("deg")
        ax[0].set_title(name)
        ax[0].legend()
        ax[1].plot(t, log["k_s"][:, j] * log["tau_a"][:, j], "r", label="assistive k_s·τ_a")
        ax[1].plot(t, log["f_h"][:, j], "k", label="patient")
        ax[1].set_ylabel("N·m")
        ax[1].set_xlabel("t (s)")
        ax[1].legend()
        fig.tight_layout()
        save_figure(fig, out_dir / fn, dpi=100)
        plt.close(fig)


def _fig_thd(out_dir, logs, n_rep):
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(10, 6))
    for c, (sess, log) in enumerate(logs.items()):
        x = log["x"][:, 3] * DEG
        ax[0, c].plot(log["t"], x, "k")
        ax[0, c].set_title(f"{sess}: elbow angle (deg)")
        X = np.abs(np.fft.rfft(x - x.mean()))
        f = np.fft.rfftfreq(len(x), DT)
        ax[1, c].plot(f[:400], X[:400])
        ax[1, c].set_xlabel("Hz")
        ax[1, c].set_title(f"spectrum, THD = {thd(log['x'][:, 3], n_rep)[0]:.3f}")
    fig.tight_layout()
    save_figure(fig, out_dir / "fig21_thd.png", dpi=100)
    plt.close(fig)
