"""The env step's summary, reward and observation in one compiled call.

:func:`step_outputs` is what :meth:`AssistEnv.end_step` runs after the loop: the block
summary (:func:`rehab_envs.metrics.block_summary`), the reward terms and their weighted
sum (:mod:`rehab_envs.envs.reward`) and the observation vector (:mod:`rehab_envs.envs.observation`),
from the period's log and the state at its end, into preallocated arrays, GIL-free. The
readable specification stays in Python — ``summarise_block``, ``reward_terms`` /
``weighted_reward`` and ``AssistEnv._obs`` — and ``tests/test_step_kernel.py`` holds this
kernel equal to them, bit for bit, on random logs and on every registered id.
:func:`step_outputs_batch` runs it over a range of instances of a vector env (one call per
thread).

The per-step inputs are one float64 row ``io`` (:class:`StepIO` gives its slices):
``t`` (s, the time at the period's end), ``n_steps`` asked for, ``blown``, ``outside``
(1.0 / 0.0), then ``x_end`` (m), ``xdot_end`` (m), ``des`` = [x_d, ẋ_d, ẍ_d] at ``t`` (3m),
the assistance held (k) and the measured force at the last step (m). The constants are one
``cfg`` row (:class:`StepConstants`). Outputs: ``out`` (the summary's slots, then the
unweighted terms, the weighted terms, the reward and the episode's safety count), ``obs64``
(the observation in float64, before the cast), ``obs`` (float32) and ``speed``.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.envs.observation import OBS_LIMIT, OBSERVATION
from rehab_envs.envs.reward import POWER_FLOOR_W, TERM_CAP
from rehab_envs.metrics import (N_ROLES, N_SUMMARY, SPEED_DECIMATION, _MEANS, _NSAFE,
                                block_summary)

#: the observation order this kernel writes (checked against the one declaration at import)
_OBS_ORDER = ("error", "error_rate", "desired_velocity", "measured_force", "assist_normalised",
              "phase_sin_cos", "progress", "last_rms_error", "last_patient_power",
              "last_robot_power")
if tuple(e.name for e in OBSERVATION) != _OBS_ORDER:     # a new entry needs the kernel too
    raise ImportError(f"envs/step_kernel.py writes the observation {_OBS_ORDER}; "
                      f"envs/observation.py declares {tuple(e.name for e in OBSERVATION)}")

TERM_NAMES = ("tracking", "assistance", "patient", "safety")
# out: the summary, then these
O_TERMS = N_SUMMARY                  #: 4 unweighted terms (TERM_NAMES)
O_WEIGHTED = O_TERMS + 4             #: 4 weighted terms
O_REWARD = O_WEIGHTED + 4            #: their sum
O_SAFETY = O_REWARD + 1              #: safety steps + blown + outside (BlockSummary.safety_events)
O_ERROR = O_SAFETY + 1               #: ‖x_d − x‖ at the period's end (info's error_<unit>)
O_FINITE = O_ERROR + 1               #: 1.0 if every value of the float32 observation is finite
N_OUT = O_FINITE + 1

# cfg: the roles of the summary, then these
(C_CAP, C_PERIOD, C_DURATION, C_W_TRACK, C_W_ASSIST, C_W_PATIENT, C_W_SAFETY, C_CDIAG0,
 C_PDIAG0) = range(N_ROLES, N_ROLES + 9)
N_CFG = N_ROLES + 9

# io: t, n_steps, blown, outside, then the arrays
I_T, I_N, I_BLOWN, I_OUTSIDE = range(4)
I_ARRAYS = 4


class StepIO:
    """Slices of the ``io`` row for interaction dimension ``m`` and ``k`` assistance values."""

    def __init__(self, m: int, k: int):
        o = I_ARRAYS
        self.x = slice(o, o + m)
        self.xd = slice(o + m, o + 2 * m)
        self.des = slice(o + 2 * m, o + 5 * m)
        self.assist = slice(o + 5 * m, o + 5 * m + k)
        self.f_meas = slice(o + 5 * m + k, o + 6 * m + k)
        self.size = o + 6 * m + k


def step_constants(roles, capacity: float, task, weights) -> np.ndarray:
    """The ``cfg`` row: the summary's roles (:class:`rehab_envs.metrics.SummaryRoles`), the
    patient's capacity ‖human_capacity‖, the task's phase period and duration (s), the
    reward weights and the diag offsets."""
    c = np.zeros(N_CFG)
    c[:N_ROLES] = roles.array
    c[C_CAP] = capacity
    c[C_PERIOD] = task.phase_period_s
    c[C_DURATION] = task.duration_s
    c[C_W_TRACK] = weights.tracking
    c[C_W_ASSIST] = weights.assistance
    c[C_W_PATIENT] = weights.patient
    c[C_W_SAFETY] = weights.safety
    c[C_CDIAG0] = roles.cdiag0
    c[C_PDIAG0] = roles.pdiag0
    return c


@njit(cache=True, nogil=True)
def _clip32(v):
    # np.minimum(np.maximum(v, −L), L) then float32: NaN passes unchanged
    if v < -OBS_LIMIT:
        v = -OBS_LIMIT
    elif v > OBS_LIMIT:
        v = OBS_LIMIT
    return v


@njit(cache=True, nogil=True)
def step_outputs(log, cfg, io, lo, span, out, obs64, obs, speed, work):
    """One env step's summary, reward and observation (module docstring); ``log`` the
    period's rows (``n_done`` of them), ``lo``/``span`` the assistance range. Returns the
    reward."""
    m = int(cfg[0])
    k = lo.shape[0]
    o = I_ARRAYS
    ox, oxd, odes = o, o + m, o + 2 * m
    oa, of = o + 5 * m, o + 5 * m + k
    block_summary(log, cfg[:N_ROLES], int(cfg[C_CDIAG0]), int(cfg[C_PDIAG0]),
                  io[oa:oa + k], lo, span, out, speed, work)
    tol = cfg[1]
    # reward_terms: the same operations in the same order
    over = out[_MEANS + 1]
    tracking = -min(over / tol, TERM_CAP)
    assistance = -min(out[_MEANS + 8] / cfg[C_CAP], TERM_CAP)
    pp = out[_MEANS + 3]
    patient = pp / (pp + out[_MEANS + 7] + POWER_FLOOR_W)
    n_events = out[_NSAFE] + io[I_BLOWN] + io[I_OUTSIDE]
    safety = -1.0 if n_events > 0 else -0.0
    out[O_SAFETY] = n_events
    out[O_TERMS] = tracking
    out[O_TERMS + 1] = assistance
    out[O_TERMS + 2] = patient
    out[O_TERMS + 3] = safety
    w0 = cfg[C_W_TRACK] * tracking
    w1 = cfg[C_W_ASSIST] * assistance
    w2 = cfg[C_W_PATIENT] * patient
    w3 = cfg[C_W_SAFETY] * safety
    out[O_WEIGHTED] = w0
    out[O_WEIGHTED + 1] = w1
    out[O_WEIGHTED + 2] = w2
    out[O_WEIGHTED + 3] = w3
    # Python's sum() starts from 0
    reward = 0.0 + w0 + w1 + w2 + w3
    out[O_REWARD] = reward
    # the observation (AssistEnv._obs), in the declared order
    j = 0
    for i in range(m):
        obs64[j] = io[odes + i] - io[ox + i]
        j += 1
    for i in range(m):
        obs64[j] = io[odes + m + i] - io[oxd + i]
        j += 1
    for i in range(m):
        obs64[j] = io[odes + m + i]
        j += 1
    for i in range(m):
        obs64[j] = io[of + i]
        j += 1
    for i in range(k):
        obs64[j] = 2.0 * (io[oa + i] - lo[i]) / span[i] - 1.0
        j += 1
    t = io[I_T]
    ph = 2.0 * np.pi * t / cfg[C_PERIOD]
    obs64[j] = np.sin(ph)
    obs64[j + 1] = np.cos(ph)
    obs64[j + 2] = t / cfg[C_DURATION]
    obs64[j + 3] = out[_MEANS + 0]
    obs64[j + 4] = out[_MEANS + 2]
    obs64[j + 5] = out[_MEANS + 4]
    finite = 1.0
    for i in range(obs64.shape[0]):
        v = np.float32(_clip32(obs64[i]))
        obs[i] = v
        if not np.isfinite(v):
            finite = 0.0
    out[O_FINITE] = finite
    e2 = 0.0
    for i in range(m):
        d = io[odes + i] - io[ox + i]
        e2 += d * d
    out[O_ERROR] = np.sqrt(e2)
    return reward


@njit(cache=True, nogil=True)
def step_outputs_batch(LOG, N_DONE, CFG, IO, lo, span, OUT, OBS64, OBS, SPEED, WORK, a, b):
    """:func:`step_outputs` of instances ``a <= i < b`` (rows of the stacked arrays;
    instance ``i``'s log is ``LOG[i, :N_DONE[i]]``)."""
    for i in range(a, b):
        if IO[i, I_N] <= 0:
            continue
        step_outputs(LOG[i, :N_DONE[i]], CFG, IO[i], lo, span, OUT[i], OBS64[i], OBS[i],
                     SPEED[i], WORK[i])


__all__ = ["step_outputs", "step_outputs_batch", "step_constants", "StepIO", "TERM_NAMES",
           "N_OUT", "N_CFG", "SPEED_DECIMATION"]
