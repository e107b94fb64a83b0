"""The impaired patient: one njit ``force`` kernel composed of the condition modules.

Per control step (all in interaction coordinates, m = plant.dim)::

    wrong_intent   target = x_d + offset (offset ≠ 0 during an episode)
    voluntary      e = target − x, ė = ẋ_d − ẋ; (e, ė) delayed by τ through the ring buffer
                   f_int = γ · [ff D0 ẍ_d + intrinsic(e, ė) + voluntary PD(e(t−τ), ė(t−τ))]
    fatigue        TL = min(|f_int| / capacity, 1) drives the 3CC-r; limit = capacity (1 − M_F)
    voluntary      f_vol = clip(f_int (1 + σ n_OU), ±limit)
    slacking       γ ← adapt(γ, ‖e(t−τ)‖)                       (used from the next step)
    tremor         f_tr = A sin φ
    spasticity     f_sp = reflex(ẋ) + catch
    f_h = f_vol + f_tr + f_sp

``F_robot`` (what the patient feels) is not used: Emken's slacking model adapts to the
error the robot leaves, not to the robot force itself. The ``pat_p``/``mem`` layouts are in
:mod:`rehab_envs.patients.layout`; the diag outputs are :data:`layout.DIAG_NAMES`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.patients import layout as L
from rehab_envs.patients.fatigue import L_D_PER_S, L_R_PER_S, REST_TARGET_LOAD, three_cc_r_step
from rehab_envs.patients.layout import MS, MV, N_DIAG, N_MS, N_MV, N_PS, D, S, V
from rehab_envs.patients.params import UNIT_LABEL, UNIT_SCALE, PatientParams
from rehab_envs.patients.slacking import effort_update
from rehab_envs.patients.spasticity import spastic_force
from rehab_envs.patients.tremor import tremor_force
from rehab_envs.patients.voluntary import (buffer_length, intent_force, motor_noise,
                                           perceive_delayed, saturate)
from rehab_envs.patients.wrong_intent import wrong_intent_update


@njit(cache=True)
def _blk(a, base, k, m):
    """View of vector field ``k`` (length m) of a layout whose scalars end at ``base``."""
    return a[base + k * m:base + (k + 1) * m]


@njit(cache=True)
def impaired_force(t, x, xdot, des, F_robot, pat_p, mem, noise, dt):
    """The patient kernel (ABI of :mod:`rehab_envs.core.kernel`)."""
    m = x.shape[0]
    p = pat_p

    x_d = des[0:m]
    xd_d = des[m:2 * m]
    xdd_d = des[2 * m:3 * m]
    xi_motor = noise[0:m]
    xi_tremor = noise[m:2 * m]
    xi_dir = noise[2 * m:3 * m]
    xi_u = noise[3 * m]

    # wrong intent -> the target the patient pushes toward
    wi_vec = _blk(mem, N_MS, MV.wi_vec, m)
    on = wrong_intent_update(mem[MS.wi_on], wi_vec, xi_u, xi_dir, xd_d, p[S.wi_rate],
                             p[S.wi_duration_s], p[S.wi_offset], dt)
    mem[MS.wi_on] = on
    e = x_d + wi_vec - x
    ed = xd_d - xdot

    # reaction delay
    buf_len = int(p[S.buf_len])
    buf = mem[N_MS + N_MV * m:N_MS + N_MV * m + 2 * m * buf_len]
    e_del, ed_del, head = perceive_delayed(e, ed, buf, int(mem[MS.head]), buf_len,
                                           p[S.delay_s], dt)
    mem[MS.head] = head

    # voluntary intent scaled by effort
    effort = mem[MS.effort]
    f_int = effort * intent_force(e, ed, e_del, ed_del, xdd_d, _blk(p, N_PS, V.mass, m),
                                  p[S.w_intrinsic], p[S.w_feedback], p[S.damping_ratio],
                                  p[S.ff_gain])

    # fatigue: target load -> 3CC-r -> residual capacity
    cap = _blk(p, N_PS, V.capacity, m)
    TL = np.zeros(m)
    for i in range(m):
        if cap[i] > 0.0:
            TL[i] = min(abs(f_int[i]) / cap[i], 1.0)
    MF = _blk(mem, N_MS, MV.MF, m)
    three_cc_r_step(_blk(mem, N_MS, MV.MA, m), _blk(mem, N_MS, MV.MR, m), MF, TL,
                    p[S.fatigue_F], p[S.fatigue_R], p[S.fatigue_r], p[S.fatigue_LD],
                    p[S.fatigue_LR], p[S.fatigue_rest_tl], dt)
    noisy = motor_noise(f_int, _blk(mem, N_MS, MV.noise, m), xi_motor, p[S.noise_frac],
                        p[S.noise_tau_s], dt)
    f_vol = saturate(noisy, cap * (1.0 - MF))

    # slacking: effort follows the perceived error (greedy error-effort trade-off)
    e_norm = np.sqrt(np.sum(e_del * e_del))
    mem[MS.effort] = effort_update(effort, e_norm, p[S.slack_error_full], p[S.slack_rate],
                                   p[S.effort_min], dt)

    # involuntary components
    f_tr = tremor_force(_blk(mem, N_MS, MV.phase, m), xi_tremor, _blk(p, N_PS, V.tremor_amp, m),
                        p[S.tremor_freq_hz], p[S.tremor_diffusion], dt)
    f_sp = spastic_force(xdot, _blk(mem, N_MS, MV.reflex, m), _blk(mem, N_MS, MV.catch, m),
                         _blk(mem, N_MS, MV.above, m), _blk(p, N_PS, V.spastic_gain, m),
                         p[S.spastic_threshold], p[S.spastic_tau_s],
                         _blk(p, N_PS, V.catch_force, m), p[S.catch_tau_s], dt)
    f_h = f_vol + f_tr + f_sp

    diag = np.empty(N_DIAG)
    diag[D.voluntary_force] = np.sqrt(np.sum(f_vol * f_vol))
    diag[D.effort] = effort
    diag[D.capacity_frac] = 1.0 - np.mean(MF)
    diag[D.tremor_force] = np.sqrt(np.sum(f_tr * f_tr))
    diag[D.spastic_force] = np.sqrt(np.sum(f_sp * f_sp))
    diag[D.wrong_intent] = on
    diag[D.perceived_error] = e_norm
    diag[D.target_load] = np.mean(TL)
    diag[D.power_w] = np.sum(f_h * xdot)
    diag[D.voluntary_power_w] = np.sum(f_vol * xdot)
    return f_h, diag


def _flush_if_dependencies_changed() -> None:
    """Numba keys a function's disk cache on its *own* file only, so an edit to a condition
    module (or to the layout, whose offsets are compiled in) would leave a stale
    ``impaired_force``. Keep a digest of those sources beside the cache and flush the
    cache when it changes."""
    import hashlib
    import sys
    from pathlib import Path
    names = ("layout", "voluntary", "slacking", "tremor", "spasticity", "fatigue",
             "wrong_intent", "impaired")
    h = hashlib.sha256()
    for n in names:
        h.update(Path(sys.modules[f"rehab_envs.patients.{n}"].__file__).read_bytes())
    digest = h.hexdigest()
    cache = getattr(impaired_force, "_cache", None)
    locator = getattr(getattr(cache, "_impl", None), "locator", None)
    if cache is None or locator is None:   # numba internals changed: nothing to do
        return
    stamp = Path(locator.get_cache_path()) / "impaired_force.deps"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        cache.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass


_flush_if_dependencies_changed()


def internal_model_mass(plant, task) -> np.ndarray:
    """diag of the plant's task-space inertia at the task's start (the patient's D0)."""
    x0, xd0 = task.start()
    s0 = plant.initial_state(np.asarray(x0, float), np.asarray(xd0, float))
    out = plant.kernels.model(s0, plant.param_array())
    Dm = np.asarray(out[2], float)
    mass = np.abs(np.diag(Dm)).copy()
    if mass.shape != (plant.dim,) or not np.all(np.isfinite(mass)):
        raise ValueError(f"patient: plant '{plant.name}' model() gave an invalid inertia "
                         f"{Dm.tolist()} at the task start")
    return mass


def build(params: PatientParams, rng: np.random.Generator, plant, task):
    """Concrete ``(pat_p, mem, info)`` of ``params`` on ``plant``/``task``.

    Draws from ``rng`` in a fixed order (per-coordinate strength spread, then tremor
    phases), whatever the parameter values, so equal seeds give equal patients.
    """
    m = int(plant.dim)
    if not 1 <= m <= L.MAX_DIM:
        raise ValueError(f"patient: plant '{plant.name}' has m = {m}; the impaired patient "
                         f"supports 1..{L.MAX_DIM} interaction coordinates")
    unit = plant.coord_unit
    if unit not in UNIT_SCALE:
        raise ValueError(f"patient: plant '{plant.name}' coord_unit {unit!r} not supported; "
                         f"allowed: {sorted(UNIT_SCALE)}")
    pu = UNIT_SCALE[unit]
    cap_h = np.asarray(plant.human_capacity, float).reshape(-1)
    if cap_h.shape != (m,) or not np.all(np.isfinite(cap_h)) or np.any(cap_h < 0):
        raise ValueError(f"patient: plant '{plant.name}' human_capacity must be {m} finite "
                         f"values >= 0, got {cap_h.tolist()}")
    u = rng.uniform(-1.0, 1.0, m)
    phase0 = rng.uniform(0.0, 2.0 * np.pi, m)
    strength = np.clip(params.strength * (1.0 + params.strength_spread * u), 0.0, 1.0)
    mass = internal_model_mass(plant, task)
    buf_len = buffer_length(params.delay_s)

    p = np.zeros(L.pat_size(m))
    sc = dict(
        delay_s=params.delay_s, buf_len=buf_len, damping_ratio=params.damping_ratio,
        w_intrinsic=2 * np.pi * params.intrinsic_hz, w_feedback=2 * np.pi * params.feedback_hz,
        ff_gain=params.ff_gain, noise_frac=params.motor_noise_frac,
        noise_tau_s=params.motor_noise_tau_s, effort_min=params.effort_min,
        slack_rate=params.slack_rate_per_s, slack_error_full=params.slack_error_full * pu,
        tremor_freq_hz=params.tremor_freq_hz, tremor_diffusion=np.pi * params.tremor_bandwidth_hz,
        spastic_threshold=params.spastic_threshold * pu, spastic_tau_s=params.spastic_tau_s,
        catch_tau_s=params.catch_tau_s, fatigue_F=params.fatigue_F_per_s,
        fatigue_R=params.fatigue_R_per_s, fatigue_r=params.fatigue_r, fatigue_LD=L_D_PER_S,
        fatigue_LR=L_R_PER_S, fatigue_rest_tl=REST_TARGET_LOAD,
        wi_rate=params.wrong_intent_rate_per_s, wi_duration_s=params.wrong_intent_duration_s,
        wi_offset=params.wrong_intent_offset * pu)
    vec = dict(capacity=cap_h * strength, mass=mass,
               tremor_amp=params.tremor_amplitude_frac * cap_h,
               spastic_gain=params.spastic_gain * cap_h / pu,
               catch_force=params.catch_frac * cap_h)
    if set(sc) != set(S._fields) or set(vec) != set(V._fields):
        raise AssertionError("patient layout and build() disagree")  # pragma: no cover
    for k, v in sc.items():
        p[getattr(S, k)] = v
    for k, v in vec.items():
        p[L.pat_vec(k, m)] = v

    mem = np.zeros(L.mem_size(m, buf_len))
    mem[MS.effort] = params.effort_initial
    mem[L.mem_vec("phase", m)] = phase0
    mem[L.mem_vec("MF", m)] = params.fatigue_initial
    mem[L.mem_vec("MR", m)] = 1.0 - params.fatigue_initial

    info = {f"{k}": v for k, v in params.as_dict().items()}
    info.update(capacity=(cap_h * strength).tolist(), strength_per_coord=strength.tolist(),
                internal_mass=mass.tolist(), patient_unit=UNIT_LABEL[unit])
    return p, mem, info


class ImpairedPatient:
    """A fixed patient (one :class:`PatientParams`) behind the Patient protocol."""

    force = staticmethod(impaired_force)
    n_noise = L.N_NOISE
    diag_names = L.DIAG_NAMES

    def __init__(self, params: PatientParams | None = None, name: str = "custom"):
        self.params = params if params is not None else PatientParams()
        self.name = name

    def reset(self, rng, plant, task):
        p, mem, info = build(self.params, rng, plant, task)
        return p, mem, {"patient": self.name, **info}

    def __repr__(self):
        return f"ImpairedPatient({self.name!r})"
