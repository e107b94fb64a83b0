"""Episode metrics (docs/architecture.md), accumulated block by block from the 1 kHz log.

Names carry their unit, derived from the plant's coordinate and force units, so a result
table says what it holds: ``rms_error_m`` on the five-bar, ``rms_error_rad`` on NTUH-ARM.
Work is the mechanical work on the interaction coordinates: the patient's
``∫ f_hᵀ ẋ dt`` and the robot's ``∫ F_effᵀ ẋ dt`` (joules in both unit systems). The robot's
*assistive* work ``∫ (F_eff − Ĝ)ᵀ ẋ dt`` leaves out the gravity support Ĝ of the
controller's model: the simulated patient does not carry the arm's weight (every
controller compensates gravity), so on the gravity-loaded plants (RRR, NTUH-ARM, UHP) the
total robot work is mostly weight support and says nothing about how much the robot
*assists*. The patient's work share is taken against the assistive work.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from rehab_envs.core.layout import LOG_M_BLOCK as _B

UNIT_SUFFIX = {"m": "m", "rad": "rad", "N": "n", "N·m": "nm"}


def unit_suffix(unit: str) -> str:
    if unit not in UNIT_SUFFIX:
        raise ValueError(f"unknown unit {unit!r}; allowed: {sorted(UNIT_SUFFIX)}")
    return UNIT_SUFFIX[unit]


def sparc(speed: np.ndarray, fs_hz: float, fc_hz: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al. 2015); closer to 0 is smoother."""
    speed = np.asarray(speed, float)
    if speed.size < 4 or not np.any(speed > 0):
        return float("nan")
    nfft = int(2 ** (np.ceil(np.log2(speed.size)) + 4))
    f = np.arange(nfft) * fs_hz / nfft
    mag = np.abs(np.fft.fft(speed, nfft))
    mag = mag / mag.max()
    sel = f <= fc_hz
    f, mag = f[sel], mag[sel]
    above = np.nonzero(mag >= amp_th)[0]
    f, mag = f[: above[-1] + 1], mag[: above[-1] + 1]
    df = np.diff(f) / (f[-1] - f[0]) if f[-1] > f[0] else np.zeros(1)
    return float(-np.sum(np.sqrt(df ** 2 + np.diff(mag) ** 2)))


# slots of block_stats' output
(_N, _SQE, _MAXE, _PH, _PHP, _PR, _PRP, _NSAT, _MAXFH, _MAXFR, _SUMFR, _OVER, _PA, _PAP, _SUMFA,
 _NSTAT) = range(16)


@njit(cache=True)
def block_stats(log, m, tol):
    """One pass over a log block (columns as in LogLayout): sums, maxima and counts.

    Per row: tracking error ‖x_d − x‖, patient power f_hᵀẋ, robot power F_effᵀẋ, robot force
    ‖F_eff‖, saturation (F_cmd ≠ F_eff), the error beyond the tolerance band ``tol``, and the
    robot's assistive power (F_eff − Ĝ)ᵀẋ and force ‖F_eff − Ĝ‖ (gravity support left out).
    """
    out = np.zeros(_NSTAT)
    # column offsets from the one log declaration (core/layout.py): 1 (t) + block·m
    ox, oxd, odes = 1 + _B.x * m, 1 + _B.xdot * m, 1 + _B.x_des * m
    ofh = 1 + _B.f_h * m
    ofc, ofe, og = 1 + _B.F_cmd * m, 1 + _B.F_eff * m, 1 + _B.G_model * m
    for k in range(log.shape[0]):
        e2 = 0.0
        ph = 0.0
        pr = 0.0
        fh2 = 0.0
        fr2 = 0.0
        dc2 = 0.0
        fc2 = 0.0
        pa = 0.0
        fa2 = 0.0
        for i in range(m):
            d = log[k, odes + i] - log[k, ox + i]
            e2 += d * d
            v = log[k, oxd + i]
            ph += log[k, ofh + i] * v
            pr += log[k, ofe + i] * v
            fh2 += log[k, ofh + i] ** 2
            fr2 += log[k, ofe + i] ** 2
            dc2 += (log[k, ofc + i] - log[k, ofe + i]) ** 2
            fc2 += log[k, ofc + i] ** 2
            fa = log[k, ofe + i] - log[k, og + i]
            pa += fa * v
            fa2 += fa * fa
        e = np.sqrt(e2)
        out[_N] += 1.0
        out[_SQE] += e2
        out[_MAXE] = max(out[_MAXE], e)
        out[_PH] += ph
        out[_PHP] += max(ph, 0.0)
        out[_PR] += pr
        out[_PRP] += max(pr, 0.0)
        if np.sqrt(dc2) > 1e-6 * (1.0 + np.sqrt(fc2)):
            out[_NSAT] += 1.0
        out[_MAXFH] = max(out[_MAXFH], np.sqrt(fh2))
        out[_MAXFR] = max(out[_MAXFR], np.sqrt(fr2))
        out[_SUMFR] += np.sqrt(fr2)
        out[_OVER] += max(e - tol, 0.0)
        out[_PA] += pa
        out[_PAP] += max(pa, 0.0)
        out[_SUMFA] += np.sqrt(fa2)
    return out


class EpisodeAccumulator:
    """Running sums for one episode; :meth:`summary` gives the named metrics."""

    def __init__(self, coord_unit: str, force_unit: str, dt_s: float, speed_decimation: int = 10):
        self.u = unit_suffix(coord_unit)
        self.fu = unit_suffix(force_unit)
        self.dt = dt_s
        self.dec = speed_decimation
        self.n = 0
        self.sq_err = 0.0
        self.max_err = 0.0
        self.patient_work = 0.0
        self.patient_pos_work = 0.0
        self.robot_work = 0.0
        self.robot_pos_work = 0.0
        self.robot_assist_work = 0.0
        self.robot_assist_pos_work = 0.0
        self.saturated_steps = 0
        self.peak_patient_force = 0.0
        self.peak_robot_force = 0.0
        self.assist_level_sum = 0.0
        self.assist_sum: np.ndarray | None = None
        self.safety_events = 0
        self.speed: list[np.ndarray] = []

    def add(self, log: np.ndarray, m: int, tol: float, assist: np.ndarray,
            assist_level: float, safety_events: int) -> dict[str, float]:
        """Add one block of log rows; returns the block's own means (observation, reward)."""
        st = block_stats(log, m, tol).tolist()   # Python floats: cheaper arithmetic, same values
        n = int(st[_N])
        self.n += n
        self.sq_err += st[_SQE]
        self.max_err = max(self.max_err, st[_MAXE])
        self.patient_work += st[_PH] * self.dt
        self.patient_pos_work += st[_PHP] * self.dt
        self.robot_work += st[_PR] * self.dt
        self.robot_pos_work += st[_PRP] * self.dt
        self.robot_assist_work += st[_PA] * self.dt
        self.robot_assist_pos_work += st[_PAP] * self.dt
        self.saturated_steps += int(st[_NSAT])
        self.peak_patient_force = max(self.peak_patient_force, st[_MAXFH])
        self.peak_robot_force = max(self.peak_robot_force, st[_MAXFR])
        self.assist_level_sum += assist_level * n
        a = np.asarray(assist, float) * n
        self.assist_sum = a if self.assist_sum is None else self.assist_sum + a
        self.safety_events += int(safety_events)
        if n:
            xd = log[:: self.dec, 1 + _B.xdot * m:1 + (_B.xdot + 1) * m]
            self.speed.append(np.sqrt(np.einsum("ij,ij->i", xd, xd)))
        k = max(n, 1)
        return {"rms_error": math.sqrt(st[_SQE] / k), "over_tolerance": st[_OVER] / k,
                "patient_power": st[_PH] / k, "patient_pos_power": st[_PHP] / k,
                "robot_power": st[_PR] / k, "robot_pos_power": st[_PRP] / k,
                "robot_force": st[_SUMFR] / k, "robot_assist_pos_power": st[_PAP] / k,
                "robot_assist_force": st[_SUMFA] / k}

    def summary(self, assist_names: tuple[str, ...]) -> dict[str, float]:
        n = max(self.n, 1)
        u, fu = self.u, self.fu
        out = {
            f"rms_error_{u}": float(np.sqrt(self.sq_err / n)),
            f"max_error_{u}": self.max_err,
            "patient_work_j": self.patient_work,
            "patient_positive_work_j": self.patient_pos_work,
            "robot_work_j": self.robot_work,
            "robot_positive_work_j": self.robot_pos_work,
            "robot_assist_work_j": self.robot_assist_work,
            "robot_assist_positive_work_j": self.robot_assist_pos_work,
            "time_saturated_s": self.saturated_steps * self.dt,
            f"peak_patient_force_{fu}": self.peak_patient_force,
            f"peak_robot_force_{fu}": self.peak_robot_force,
            "mean_assist": self.assist_level_sum / n,
            "safety_events": float(self.safety_events),
            "duration_s": self.n * self.dt,
            "sparc": sparc(np.concatenate(self.speed) if self.speed else np.zeros(0),
                           1.0 / (self.dt * self.dec)),
        }
        total = self.patient_pos_work + self.robot_assist_pos_work
        out["patient_work_share"] = self.patient_pos_work / total if total > 0 else float("nan")
        if self.assist_sum is not None:
            for name, v in zip(assist_names, self.assist_sum / n):
                out[f"mean_{name}"] = float(v)
        return {k: float(v) for k, v in out.items()}
