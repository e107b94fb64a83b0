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

from rehab_envs.core.components import Patient
from rehab_envs.core.linalg import mtv, solve_t
from rehab_envs.patients import layout as L
from rehab_envs.patients.fatigue import L_D_PER_S, L_R_PER_S, REST_TARGET_LOAD, three_cc_r_1d
from rehab_envs.patients.layout import MS, MV, N_DIAG, N_MS, N_MV, N_PS, D, S, V
from rehab_envs.patients.params import UNIT_LABEL, UNIT_SCALE, PatientParams
from rehab_envs.patients.slacking import effort_update
from rehab_envs.patients.spasticity import spastic_1d, spastic_factors
from rehab_envs.patients.tremor import tremor_1d
from rehab_envs.patients.voluntary import (buffer_length, clip_1d, delay_index, intent_1d,
                                           ou_factors)
from rehab_envs.patients.wrong_intent import wrong_intent_update


# impaired_force keeps τ_int and τ_vol in its diag output until the diag is written
assert 2 * L.MAX_DIM <= N_DIAG


@njit(cache=True)
def impaired_force(t, x, xdot, des, F_robot, J_h, pat_p, mem, noise, dt, f_h=None, diag=None):
    """The patient kernel (ABI of :mod:`rehab_envs.core.kernel`).

    Intent is formed in interaction coordinates; fatigue, motor noise and the capacity limit
    act on the patient's *joints* — on ``τ = J_hᵀ f`` with ``f = J_h^{-T} τ`` back at the
    hand — so on the five-bar the force a patient can produce depends on the arm's posture
    (peng eq 14). For end-point plants J_h = I and this is the per-coordinate limit.
    Tremor and reflexes act in interaction coordinates. With ``f_h`` and ``diag`` given it
    allocates nothing: the intermediate m-vectors live in the outputs until they are written
    (f_int and then f_vol in ``f_h``; τ_int and τ_vol in ``diag``, 2m <= N_DIAG).
    """
    m = x.shape[0]
    if f_h is None:
        f_h = np.empty(m)
    if diag is None:
        diag = np.empty(N_DIAG)
    f_int = f_h
    p = pat_p
    # vector-field offsets (layout.py): pat_p and mem
    o_cap, o_mass = N_PS + V.capacity * m, N_PS + V.mass * m
    o_tamp, o_sg = N_PS + V.tremor_amp * m, N_PS + V.spastic_gain * m
    o_cf = N_PS + V.catch_force * m
    o_wi = N_MS + MV.wi_vec * m
    o_noise, o_phase = N_MS + MV.noise * m, N_MS + MV.phase * m
    o_refl, o_catch, o_above = N_MS + MV.reflex * m, N_MS + MV.catch * m, N_MS + MV.above * m
    o_ma, o_mr, o_mf = N_MS + MV.MA * m, N_MS + MV.MR * m, N_MS + MV.MF * m
    o_buf = N_MS + N_MV * m

    # wrong intent: switch episodes, at onset draw the offset (noise[2m:3m], noise[3m])
    on = wrong_intent_update(mem[MS.wi_on], mem[o_wi:o_wi + m], noise[3 * m],
                             noise[2 * m:3 * m], des[m:2 * m], p[S.wi_rate],
                             p[S.wi_duration_s], p[S.wi_offset], dt)
    mem[MS.wi_on] = on

    # per-step constants of the condition modules
    buf_len = int(p[S.buf_len])
    head = int(mem[MS.head])
    r_row, nxt = delay_index(head, buf_len, p[S.delay_s], dt)
    mem[MS.head] = nxt
    effort = mem[MS.effort]
    w_i, w_v, zeta, ffg = p[S.w_intrinsic], p[S.w_feedback], p[S.damping_ratio], p[S.ff_gain]
    a_n, b_n = ou_factors(p[S.noise_tau_s], dt)
    sigma_n = p[S.noise_frac]
    dphase = 2.0 * np.pi * p[S.tremor_freq_hz] * dt
    sigma_ph = np.sqrt(2.0 * p[S.tremor_diffusion] * dt)
    a_r, a_c = spastic_factors(p[S.spastic_tau_s], p[S.catch_tau_s], dt)
    v_th = p[S.spastic_threshold]

    # 1. voluntary intent per interaction coordinate: perceived error now and τ ago
    #    (ring buffer row = [e (m), ė (m)])
    e2 = 0.0
    for i in range(m):
        e = des[i] + mem[o_wi + i] - x[i]
        ed = des[m + i] - xdot[i]
        w = o_buf + head * 2 * m
        mem[w + i] = e
        mem[w + m + i] = ed
        rd = o_buf + r_row * 2 * m
        e_del = mem[rd + i]
        ed_del = mem[rd + m + i]
        e2 += e_del * e_del
        f_int[i] = effort * intent_1d(e, ed, e_del, ed_del, des[2 * m + i], p[o_mass + i],
                                      w_i, w_v, zeta, ffg)

    # 2. at the patient's joints: target load -> 3CC-r -> residual capacity limits the
    #    torque; signal-dependent OU motor noise (noise[0:m]) on each joint's command
    tau_int = mtv(J_h, f_int, diag[:m])
    tau_vol = diag[m:2 * m]
    mf_sum = tl_sum = 0.0
    for j in range(m):
        cap = p[o_cap + j]
        tl = min(abs(tau_int[j]) / cap, 1.0) if cap > 0.0 else 0.0
        ma, mr, mf = three_cc_r_1d(mem[o_ma + j], mem[o_mr + j], mem[o_mf + j], tl,
                                   p[S.fatigue_F], p[S.fatigue_R], p[S.fatigue_r],
                                   p[S.fatigue_LD], p[S.fatigue_LR], p[S.fatigue_rest_tl], dt)
        mem[o_ma + j], mem[o_mr + j], mem[o_mf + j] = ma, mr, mf
        n = a_n * mem[o_noise + j] + b_n * noise[j]
        mem[o_noise + j] = n
        tau_vol[j] = clip_1d(tau_int[j] * (1.0 + sigma_n * n), cap * (1.0 - mf))
        mf_sum += mf
        tl_sum += tl
    f_vol = solve_t(J_h, tau_vol, f_h)

    # 3. involuntary, in interaction coordinates: tremor (noise[m:2m]) and stretch reflex
    fv2 = ft2 = fs2 = pw = pw_vol = 0.0
    for i in range(m):
        ph, f_tr = tremor_1d(mem[o_phase + i], noise[m + i], p[o_tamp + i], dphase, sigma_ph)
        mem[o_phase + i] = ph
        rf, ca, ab, f_sp = spastic_1d(xdot[i], mem[o_refl + i], mem[o_catch + i],
                                      mem[o_above + i], p[o_sg + i], v_th, a_r, a_c,
                                      p[o_cf + i])
        mem[o_refl + i], mem[o_catch + i], mem[o_above + i] = rf, ca, ab
        fv = f_vol[i]               # f_vol is f_h: read before it is overwritten
        f_h[i] = fv + f_tr + f_sp
        fv2 += fv * fv
        ft2 += f_tr * f_tr
        fs2 += f_sp * f_sp
        pw += f_h[i] * xdot[i]
        pw_vol += fv * xdot[i]

    # slacking: effort follows the perceived error (used from the next step)
    e_norm = np.sqrt(e2)
    mem[MS.effort] = effort_update(effort, e_norm, p[S.slack_error_full], p[S.slack_rate],
                                   p[S.effort_min], dt)

    diag[D.voluntary_force] = np.sqrt(fv2)
    diag[D.effort] = effort
    diag[D.capacity_frac] = 1.0 - mf_sum / m
    diag[D.tremor_force] = np.sqrt(ft2)
    diag[D.spastic_force] = np.sqrt(fs2)
    diag[D.wrong_intent] = on
    diag[D.perceived_error] = e_norm
    diag[D.target_load] = tl_sum / m
    diag[D.power_w] = pw
    diag[D.voluntary_power_w] = pw_vol
    return f_h, diag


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
    # the voluntary limit acts at the patient's joints: the plant's joint capacities where it
    # models the arm (five-bar: shoulder, elbow in N·m), else the interaction-coordinate ones
    cap_j = cap_h if plant.human_joint_capacity is None else \
        np.asarray(plant.human_joint_capacity, float).reshape(-1)
    for name, cap in (("human_capacity", cap_h), ("human_joint_capacity", cap_j)):
        if cap.shape != (m,) or not np.all(np.isfinite(cap)) or np.any(cap < 0):
            raise ValueError(f"patient: plant '{plant.name}' {name} must be {m} finite "
                             f"values >= 0, got {cap.tolist()}")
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
    vec = dict(capacity=cap_j * strength, mass=mass,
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
    info.update(capacity=(cap_j * strength).tolist(), strength_per_coord=strength.tolist(),
                internal_mass=mass.tolist(), patient_unit=UNIT_LABEL[unit])
    return p, mem, info


#: info keys build() derives from the parameters and the plant (not parameters themselves)
DERIVED_INFO = ("population", "capacity", "strength_per_coord", "internal_mass", "patient_unit")


def with_params(params: PatientParams, overrides) -> PatientParams:
    """``params`` with the fields in ``overrides`` replaced (``Patient.reset_with``), validated."""
    derived = sorted(set(overrides) & set(DERIVED_INFO))
    if derived:
        raise ValueError(f"patient_params: {derived} follow from the parameters and the plant; "
                         f"replace parameters instead: {list(PatientParams.__dataclass_fields__)}")
    return PatientParams.from_dict({**params.as_dict(), **dict(overrides)}, "patient_params")


class ImpairedPatient(Patient):
    """A fixed patient (one :class:`PatientParams`) behind the :class:`~rehab_envs.core.components.Patient` contract."""

    force = staticmethod(impaired_force)
    n_noise = L.N_NOISE
    diag_names = L.DIAG_NAMES
    voluntary_power_diag = "voluntary_power_w"

    def __init__(self, params: PatientParams | None = None, name: str = "custom"):
        self.params = params if params is not None else PatientParams()
        self.name = name

    def reset(self, rng, plant, task):
        p, mem, info = build(self.params, rng, plant, task)
        return p, mem, {"population": self.name, **info}

    def reset_with(self, rng, plant, task, params):
        p, mem, info = build(with_params(self.params, params), rng, plant, task)
        return p, mem, {"population": self.name, **info}

    def __repr__(self):
        return f"ImpairedPatient({self.name!r})"
