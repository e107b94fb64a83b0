"""Flat float64 layouts of the impaired patient's ``pat_p`` and ``mem`` (the one place).

The kernel ABI passes the patient's parameters and memory as 1-D float64 arrays. Their
layout is generated here from two field lists, never typed twice: a block of scalars
followed by blocks of per-coordinate vectors (length m, the plant's interaction
dimension), in list order. For ``pat_p``::

    pat_p[S.<name>]                                     scalar field
    pat_p[n_scalar + V.<name>*m : n_scalar + (V.<name>+1)*m]   vector field

``S`` and ``V`` are module-level namedtuples of ints, so numba freezes them as compile-time
constants inside the kernels. ``mem`` has the same structure (``MS``/``MV``) followed by the
reaction-delay ring buffer (``buf_len`` rows × 2m: perceived error and error rate).
:func:`describe` renders the tables used in the docs.
"""
from __future__ import annotations

from rehab_envs.core.layout import Entry, Layout, block_index

# (name, unit, meaning) -- the order IS the layout
PAT_SCALARS = (
    ("delay_s", "s", "reaction (sensory-motor) delay of the voluntary feedback"),
    ("buf_len", "rows", "capacity of the delay ring buffer in mem"),
    ("damping_ratio", "1", "damping ratio of both impedance loops"),
    ("w_intrinsic", "rad/s", "natural frequency of the undelayed intrinsic impedance"),
    ("w_feedback", "rad/s", "natural frequency of the delayed voluntary PD"),
    ("ff_gain", "1", "feed-forward gain on D0·ẍ_d (1 = exact internal model)"),
    ("noise_frac", "1", "signal-dependent motor noise, std as a fraction of the force"),
    ("noise_tau_s", "s", "correlation time of the motor noise (OU process)"),
    ("effort_min", "1", "floor of the effort gain"),
    ("slack_rate", "1/s", "effort adaptation rate (0 = no slacking)"),
    ("slack_error_full", "coord", "perceived error at which steady effort reaches 1"),
    ("tremor_freq_hz", "Hz", "tremor centre frequency"),
    ("tremor_diffusion", "rad²/s", "tremor phase diffusion D (Lorentzian HWHM D rad/s)"),
    ("spastic_threshold", "coord/s", "stretch-reflex velocity threshold"),
    ("spastic_tau_s", "s", "reflex force time constant"),
    ("catch_tau_s", "s", "decay time of the spastic catch"),
    ("fatigue_F", "1/s", "3CC-r fatigue rate F"),
    ("fatigue_R", "1/s", "3CC-r recovery rate R"),
    ("fatigue_r", "1", "3CC-r rest-recovery multiplier r"),
    ("fatigue_LD", "1/s", "3CC controller development factor L_D"),
    ("fatigue_LR", "1/s", "3CC controller relaxation factor L_R"),
    ("fatigue_rest_tl", "1", "target load below which the muscle counts as resting"),
    ("wi_rate", "1/s", "hazard rate of wrong-intent episode onsets"),
    ("wi_duration_s", "s", "mean wrong-intent episode duration"),
    ("wi_offset", "coord", "distance of the wrong target from the path"),
)
PAT_VECTORS = (
    ("capacity", "N or N·m", "voluntary capacity = healthy capacity × strength (per coordinate)"),
    ("mass", "kg or kg·m²", "patient's internal model of the inertia, diag D(s0)"),
    ("tremor_amp", "N or N·m", "tremor force amplitude"),
    ("spastic_gain", "N or N·m per coord/s", "reflex force per unit velocity above threshold"),
    ("catch_force", "N or N·m", "peak of the spastic catch at threshold crossing"),
)
MEM_SCALARS = (
    ("effort", "1", "effort gain γ (slacking state)"),
    ("wi_on", "0/1", "wrong-intent episode active"),
    ("head", "row", "ring-buffer write index"),
)
MEM_VECTORS = (
    ("noise", "1", "OU motor-noise state (unit variance)"),
    ("phase", "rad", "tremor phase"),
    ("wi_vec", "coord", "current wrong-target offset"),
    ("reflex", "N or N·m", "signed stretch-reflex force"),
    ("catch", "N or N·m", "signed catch force"),
    ("above", "0/1", "velocity above threshold at the previous step"),
    ("MA", "1", "3CC-r active fraction"),
    ("MR", "1", "3CC-r resting fraction"),
    ("MF", "1", "3CC-r fatigued fraction"),
)
# noise row consumed per step: motor (m) | tremor phase (m) | wrong-intent direction (m) |
# one normal turned into a uniform for the wrong-intent switching
MAX_DIM = 4
N_NOISE = 3 * MAX_DIM + 1

DIAG_NAMES = (
    "voluntary_force",    # ‖f_vol‖, N or N·m
    "effort",             # γ
    "capacity_frac",      # mean over coordinates of 1 - M_F
    "tremor_force",       # ‖f_tremor‖
    "spastic_force",      # ‖f_spastic‖
    "wrong_intent",       # 0/1
    "perceived_error",    # ‖delayed perceived error‖, coord units
    "target_load",        # mean 3CC-r target load (fraction of capacity)
    "power_w",            # f_h · ẋ, the patient's mechanical power
    "voluntary_power_w",  # f_vol · ẋ
)
N_DIAG = len(DIAG_NAMES)


def _layout(scalars, vectors, extra=()) -> tuple[Entry, ...]:
    """The core/layout declaration: scalars, then one m-vector per vector field."""
    return (tuple(Entry(n, 1, u, d) for n, u, d in scalars)
            + tuple(Entry(n, "m", u, d) for n, u, d in vectors) + tuple(extra))


PAT_ENTRIES = _layout(PAT_SCALARS, PAT_VECTORS)
MEM_ENTRIES = _layout(MEM_SCALARS, MEM_VECTORS,
                      (Entry("delay_buffer", "buffer", "coord", "buf_len × 2m"),))
# module-level namedtuples of ints (frozen by numba): scalar offsets, and the block index k
# of each vector (at n_scalar + k·m)
S = Layout(PAT_ENTRIES[:len(PAT_SCALARS)]).index("S")
V = block_index([n for n, _, _ in PAT_VECTORS], "V")
MS = Layout(MEM_ENTRIES[:len(MEM_SCALARS)]).index("MS")
MV = block_index([n for n, _, _ in MEM_VECTORS], "MV")
D = block_index(DIAG_NAMES, "D")
N_PS, N_PV = len(PAT_SCALARS), len(PAT_VECTORS)
N_MS, N_MV = len(MEM_SCALARS), len(MEM_VECTORS)


def pat_layout(m: int) -> Layout:
    return Layout(PAT_ENTRIES, m=m)


def mem_layout(m: int, buf_len: int) -> Layout:
    return Layout(MEM_ENTRIES, m=m, buffer=2 * m * buf_len)


def pat_size(m: int) -> int:
    return pat_layout(m).size


def mem_size(m: int, buf_len: int) -> int:
    return mem_layout(m, buf_len).size


def pat_vec(name: str, m: int) -> slice:
    o = N_PS + getattr(V, name) * m
    return slice(o, o + m)


def mem_vec(name: str, m: int) -> slice:
    o = N_MS + getattr(MV, name) * m
    return slice(o, o + m)


def describe() -> str:
    """Markdown tables of both layouts, generated from the field lists."""
    out = []
    for title, sc, vec in (("pat_p", PAT_SCALARS, PAT_VECTORS), ("mem", MEM_SCALARS, MEM_VECTORS)):
        out.append(f"| {title} index | name | unit | meaning |\n|---|---|---|---|")
        for i, (n, u, d) in enumerate(sc):
            out.append(f"| {i} | {n} | {u} | {d} |")
        for j, (n, u, d) in enumerate(vec):
            out.append(f"| {len(sc)}+{j}m … {len(sc)}+{j + 1}m−1 | {n} | {u} | {d} |")
        if title == "mem":
            out.append(f"| {len(sc)}+{len(vec)}m … | delay buffer | coord | buf_len × 2m |")
        out.append("")
    return "\n".join(out)
