"""Episode metrics (docs/architecture.md), accumulated block by block from the 1 kHz log.

:func:`summarise_block` turns one block of a :class:`~rehab_envs.core.simulation.Simulation`
into a :class:`BlockSummary` (the per-step means the observation and reward use, the
safety events, the sums an :class:`EpisodeAccumulator` adds up).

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
from typing import NamedTuple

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
    # a real profile: the half spectrum of rfft holds every magnitude (|X(k)| = |X(N − k)|),
    # at a third of fft's cost (equal to it within 1e-15 relative); only f ≤ fc is kept
    spec = np.abs(np.fft.rfft(speed, nfft))
    keep = int(np.floor(fc_hz * nfft / fs_hz)) + 2
    f = np.arange(min(keep, spec.size)) * fs_hz / nfft
    mag = spec[:f.size] / spec.max()
    sel = f <= fc_hz
    f, mag = f[sel], mag[sel]
    above = np.nonzero(mag >= amp_th)[0]
    f, mag = f[: above[-1] + 1], mag[: above[-1] + 1]
    df = np.diff(f) / (f[-1] - f[0]) if f[-1] > f[0] else np.zeros(1)
    return float(-np.sum(np.sqrt(df ** 2 + np.diff(mag) ** 2)))


# slots of block_stats' output
(_N, _SQE, _MAXE, _PH, _PHP, _PR, _PRP, _NSAT, _MAXFH, _MAXFR, _SUMFR, _OVER, _PA, _PAP, _SUMFA,
 _NSTAT) = range(16)


@njit(cache=True, nogil=True)
def _add_row_stats(log, k, m, tol, out):
    """Row ``k``'s terms of :func:`block_stats`, added into ``out``; returns ‖f_h‖² (the
    safety events of :func:`block_summary` reuse it)."""
    # column offsets from the one log declaration (core/layout.py): 1 (t) + block·m
    ox, oxd, odes = 1 + _B.x * m, 1 + _B.xdot * m, 1 + _B.x_des * m
    ofh = 1 + _B.f_h * m
    ofc, ofe, og = 1 + _B.F_cmd * m, 1 + _B.F_eff * m, 1 + _B.G_model * m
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
    return fh2


@njit(cache=True)
def block_stats(log, m, tol):
    """One pass over a log block (columns as in LogLayout): sums, maxima and counts.

    Per row: tracking error ‖x_d − x‖, patient power f_hᵀẋ, robot power F_effᵀẋ, robot force
    ‖F_eff‖, saturation (F_cmd ≠ F_eff), the error beyond the tolerance band ``tol``, and the
    robot's assistive power (F_eff − Ĝ)ᵀẋ and force ‖F_eff − Ĝ‖ (gravity support left out).
    """
    out = np.zeros(_NSTAT)
    for k in range(log.shape[0]):
        _add_row_stats(log, k, m, tol, out)
    return out


#: the speed profile of the smoothness metric keeps every 10th 1 kHz row (100 Hz)
SPEED_DECIMATION = 10


# ---- the block summary in compiled code (what the env computes every step) ----------------
# :func:`block_summary` writes into ``out`` the block_stats slots and, after them:
(_NSAFE, _VOLPOS, _LEVEL, _NSPEED) = range(_NSTAT, _NSTAT + 4)
#: then the per-step means of ``BlockSummary.stats``, in this order
STAT_NAMES = ("rms_error", "over_tolerance", "patient_power", "patient_pos_power",
              "robot_power", "robot_pos_power", "robot_force", "robot_assist_pos_power",
              "robot_assist_force")
_MEANS = _NSPEED + 1
N_SUMMARY = _MEANS + len(STAT_NAMES)
# slots of its ``roles`` argument (SummaryRoles.array): the columns and limits a summary reads
(_R_M, _R_TOL, _R_SAFETY_COL, _R_STIFF_COL, _R_FORCE_LIMIT, _R_K_LIMIT, _R_VOL_COL,
 _R_K) = range(8)
N_ROLES = 8


@njit(cache=True, nogil=True)
def _pairwise_block(a, lo, n):
    # numpy's pairwise_sum for n <= 128: sequential below 8, else 8 accumulators
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, nogil=True)
def pairwise_sum(a, lo, n):
    """``a[lo:lo+n].sum()`` with numpy's pairwise summation (8 accumulators per block of
    ≤ 128, halves above, the left half a multiple of 8), so a mean computed here has numpy's
    bits. Above 128 the halving tree is walked with an explicit stack (a recursive function
    crashed when numba loaded it from its cache)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    s_lo = np.empty(64, np.int64)
    s_n = np.empty(64, np.int64)
    s_stage = np.empty(64, np.int64)
    res = np.empty(64)
    top, rtop = 0, 0
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    while top >= 0:
        first, k, stage = s_lo[top], s_n[top], s_stage[top]
        if k <= 128:
            res[rtop] = _pairwise_block(a, first, k)
            rtop += 1
            top -= 1
            continue
        n2 = k // 2
        n2 -= n2 % 8
        if stage == 0:             # the left half next
            s_stage[top] = 1
            top += 1
            s_lo[top], s_n[top], s_stage[top] = first, n2, 0
        elif stage == 1:           # then the right half
            s_stage[top] = 2
            top += 1
            s_lo[top], s_n[top], s_stage[top] = first + n2, k - n2, 0
        else:                      # both done: left + right
            res[rtop - 2] = res[rtop - 2] + res[rtop - 1]
            rtop -= 1
            top -= 1
    return res[0]


@njit(cache=True, nogil=True)
def block_summary(log, roles, cdiag0, pdiag0, assist, lo, span, out, speed, work):
    """:func:`summarise_block` of the rows ``log`` in compiled code (its reference is that
    Python function: a property test holds them equal, bit for bit).

    ``roles``: :class:`SummaryRoles` as an array (dimension, tolerance, the diag columns and
    limits of the safety events, −1 / inf where a plant or controller declares none);
    ``cdiag0``/``pdiag0``: the first column of the controller's / patient's diags; ``assist``
    the assistance held, ``lo``/``span`` its range. Writes ``out`` (N_SUMMARY slots:
    block_stats', the safety steps, the voluntary positive power's mean, the assistance
    level, the speed rows, then the means of STAT_NAMES), ``speed[:out[_NSPEED]]`` (‖ẋ‖ every
    SPEED_DECIMATION-th row) and uses ``work`` (≥ rows) as scratch. Allocates nothing.
    """
    m = int(roles[_R_M])
    tol = roles[_R_TOL]
    for j in range(out.shape[0]):
        out[j] = 0.0
    oxd, ofc = 1 + _B.xdot * m, 1 + _B.F_cmd * m
    c_safe = int(roles[_R_SAFETY_COL])
    c_stiff = int(roles[_R_STIFF_COL])
    f_lim = roles[_R_FORCE_LIMIT]
    k_lim = roles[_R_K_LIMIT]
    c_vol = int(roles[_R_VOL_COL])
    n = log.shape[0]
    n_safe = 0
    for k in range(n):
        fh2 = _add_row_stats(log, k, m, tol, out)
        # the safety events of safety_event_steps (its norms: the sums of squares in order)
        flag = c_safe >= 0 and log[k, cdiag0 + c_safe] > 0.5
        if f_lim < np.inf:
            fc = 0.0
            for i in range(m):
                fc += log[k, ofc + i] * log[k, ofc + i]
            flag = flag or np.sqrt(fh2) > f_lim or np.sqrt(fc) > f_lim
        if c_stiff >= 0 and log[k, cdiag0 + c_stiff] > k_lim:
            flag = True
        if flag:
            n_safe += 1
        if c_vol >= 0:
            work[k] = max(log[k, pdiag0 + c_vol], 0.0)
    out[_NSAFE] = n_safe
    kk = max(n, 1)
    out[_VOLPOS] = pairwise_sum(work, 0, n) / n if (c_vol >= 0 and n > 0) else (
        0.0 if c_vol >= 0 else out[_PHP] / kk)
    # the assistance level: numpy's mean of (assist − lo)/span (sequential below 8 values)
    na = assist.shape[0]
    lev = 0.0
    for j in range(na):
        lev += (assist[j] - lo[j]) / span[j]
    out[_LEVEL] = (assist[0] - lo[0]) / span[0] if na == 1 else lev / na
    ns = 0
    for k in range(0, n, SPEED_DECIMATION):
        v2 = 0.0
        for i in range(m):
            v2 += log[k, oxd + i] * log[k, oxd + i]
        speed[ns] = np.sqrt(v2)
        ns += 1
    out[_NSPEED] = ns
    out[_MEANS + 0] = np.sqrt(out[_SQE] / kk)
    out[_MEANS + 1] = out[_OVER] / kk
    out[_MEANS + 2] = out[_PH] / kk
    out[_MEANS + 3] = out[_VOLPOS]
    out[_MEANS + 4] = out[_PR] / kk
    out[_MEANS + 5] = out[_PRP] / kk
    out[_MEANS + 6] = out[_SUMFR] / kk
    out[_MEANS + 7] = out[_PAP] / kk
    out[_MEANS + 8] = out[_SUMFA] / kk


class SummaryRoles:
    """What a block summary needs of the fixed components, as the ``roles`` array of
    :func:`block_summary` (and the diag offsets and assistance range beside it)."""

    def __init__(self, plant, controller, patient, tolerance: float, layout):
        sl = layout.slices()
        lim = plant.safety_force_limit
        k_lim = plant.impedance_limit_n_per_m
        stiff = controller.stiffness_index if k_lim is not None else None
        vol = patient.voluntary_power_index()
        r = np.zeros(N_ROLES)
        r[_R_M] = plant.dim
        r[_R_TOL] = tolerance
        r[_R_SAFETY_COL] = -1 if controller.safety_index is None else controller.safety_index
        r[_R_STIFF_COL] = -1 if stiff is None else stiff
        r[_R_FORCE_LIMIT] = np.inf if lim is None else float(lim)
        r[_R_K_LIMIT] = np.inf if k_lim is None else float(k_lim)
        r[_R_VOL_COL] = -1 if vol is None else vol
        r[_R_K] = controller.assistance.low.shape[0]
        self.array = r
        self.cdiag0 = sl["cdiag"].start
        self.pdiag0 = sl["pdiag"].start
        self.lo = np.array(controller.assistance.low, dtype=float)
        self.span = np.array(controller.assistance.span, dtype=float)


class BlockSummary(NamedTuple):
    """What one :class:`~rehab_envs.core.simulation.Block` amounts to (:func:`summarise_block`)."""

    n_steps: int                 #: steps the block holds (``block.n_done``)
    sums: list                   #: :func:`block_stats` of the block (Python floats, its slots)
    stats: dict                  #: per-step means: rms_error, over_tolerance, patient_power,
    #: patient_pos_power (voluntary, where the patient reports it), robot_power,
    #: robot_pos_power, robot_force, robot_assist_pos_power, robot_assist_force
    safety_events: int           #: steps with a safety event, + 1 blow-up, + 1 outside
    blown: bool                  #: the state became non-finite
    outside: bool                #: the end point left the plant's workspace
    assist: np.ndarray           #: the assistance held
    assist_level: float          #: its mean over the parameters, normalised to [0, 1]
    diag_sums: dict              #: the controller's ``summarise_diag`` sums ({} if empty)
    speed: np.ndarray | None     #: ‖ẋ‖ every SPEED_DECIMATION-th row (None if empty)


def safety_event_steps(block, plant, controller) -> int:
    """1 ms steps of ``block`` with a safety event.

    Counted: the controller's declared safety diag above 0.5 (``safety_diag``, e.g.
    entering the safety-stop region); for plants with ``safety_force_limit``, the patient's
    force or the controller's commanded force above it (the plant enforces the limit on the
    latter); for plants with ``impedance_limit_n_per_m``, the controller's declared
    rendered stiffness (``stiffness_diag``) above it.
    """
    n = block.n_done
    if n == 0:
        return 0
    flag = np.zeros(n, dtype=bool)
    if controller.safety_index is not None:
        flag |= block.cdiag[:, controller.safety_index] > 0.5
    limit = plant.safety_force_limit
    if limit is not None:
        flag |= np.linalg.norm(block.f_h, axis=1) > limit
        flag |= np.linalg.norm(block.F_cmd, axis=1) > limit
    k_lim = plant.impedance_limit_n_per_m
    if k_lim is not None and controller.stiffness_index is not None:
        flag |= block.cdiag[:, controller.stiffness_index] > k_lim
    return int(np.count_nonzero(flag))


def short_mean(v: np.ndarray) -> float:
    """``float(np.mean(v))`` of a short vector, bit for bit, at a fraction of the cost:
    numpy reduces one or two elements exactly as ``v[0]`` and ``v[0] + v[1]``."""
    if v.shape[0] == 1:
        return float(v[0])
    if v.shape[0] == 2:
        return float((v[0] + v[1]) / 2.0)
    return float(np.mean(v))


def summarise_block(block, plant, controller, patient, tolerance: float) -> BlockSummary:
    """The metrics and safety events of one block of 1 kHz rows (a pure function of the
    block and the fixed components; ``controller`` bound, ``tolerance`` the tracking band
    in the plant's coordinate unit)."""
    n = block.n_done
    m = plant.dim
    log = block.log
    st = block_stats(log, m, tolerance).tolist()   # Python floats: cheaper arithmetic, same values
    k = max(n, 1)
    stats = {"rms_error": math.sqrt(st[_SQE] / k), "over_tolerance": st[_OVER] / k,
             "patient_power": st[_PH] / k, "patient_pos_power": st[_PHP] / k,
             "robot_power": st[_PR] / k, "robot_pos_power": st[_PRP] / k,
             "robot_force": st[_SUMFR] / k, "robot_assist_pos_power": st[_PAP] / k,
             "robot_assist_force": st[_SUMFA] / k}
    # the patient's *own* work: a patient that reports its voluntary power (without tremor
    # and spastic reflex) is credited with that, otherwise with f_hᵀẋ
    vol = patient.voluntary_power_index()
    if vol is not None:
        stats["patient_pos_power"] = (float(np.clip(block.pdiag[:, vol], 0.0, None).mean())
                                      if n else 0.0)
    outside = not plant.contains(block.x_end)
    safety = safety_event_steps(block, plant, controller) + int(block.blown) + int(outside)
    a = controller.assistance
    level = short_mean((block.assist - a.low) / a.span)
    if n:
        diag = controller.summarise_diag(block, block.assist)
        xd = log[::SPEED_DECIMATION, 1 + _B.xdot * m:1 + (_B.xdot + 1) * m]
        # a row's squares summed in order (as block_summary does; einsum pairs them
        # differently for m = 4)
        speed = np.sqrt((xd * xd).sum(axis=1))
    else:
        diag, speed = {}, None
    return BlockSummary(n, st, stats, safety, bool(block.blown), outside, block.assist, level,
                        diag, speed)


class EpisodeAccumulator:
    """Running sums for one episode, block summary by block summary; :meth:`summary` gives
    the named metrics."""

    def __init__(self, coord_unit: str, force_unit: str, dt_s: float):
        self.u = unit_suffix(coord_unit)
        self.fu = unit_suffix(force_unit)
        self.dt = dt_s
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
        self.diag_sums: dict[str, float] = {}   # the controller's summarise_diag sums

    def add(self, b: BlockSummary) -> None:
        """Add one block's summary."""
        st = b.sums
        n = b.n_steps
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
        self.assist_level_sum += b.assist_level * n
        a = np.asarray(b.assist, float) * n
        self.assist_sum = a if self.assist_sum is None else self.assist_sum + a
        self.safety_events += int(b.safety_events)
        if b.speed is not None:
            self.speed.append(b.speed)
        for key, v in b.diag_sums.items():
            self.diag_sums[key] = self.diag_sums.get(key, 0.0) + v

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
                           1.0 / (self.dt * SPEED_DECIMATION)),
        }
        total = self.patient_pos_work + self.robot_assist_pos_work
        out["patient_work_share"] = self.patient_pos_work / total if total > 0 else float("nan")
        if self.assist_sum is not None:
            for name, v in zip(assist_names, self.assist_sum / n):
                out[f"mean_{name}"] = float(v)
        return {k: float(v) for k, v in out.items()}
