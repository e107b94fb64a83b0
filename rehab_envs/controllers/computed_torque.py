"""PD computed-torque control in interaction coordinates (Peng et al., peng eqs 18-22).

    F = D̂ (ẍ_d + g·(K_p e + K_d ė)) + Ĉ ẋ + Ĝ,      e = x_d − x

(the printed ``e = Ẍ_d − X`` is a typo: with it eq 19 would not follow). On the exact model
and without human force, substituting into ``D̂ ẍ + Ĉ ẋ + Ĝ = F`` gives the linear error
dynamics of eq 19, ``ë = −g K_p e − g K_d ė``. The paper's gains are K_p = 500·I,
K_d = 150·I (§III-3); g = 1 is the paper's controller.

The assistance gain g ∈ [0, 1] scales the *feedback*: g = 1 is passive training (the robot
imposes the path, stiffness K_p per unit inertia), g = 0 leaves only the model-based
feed-forward ``D̂ ẍ_d + Ĉ ẋ + Ĝ`` — the robot moves its own and the arm's inertia along
the desired acceleration but corrects no error, so errors are the patient's to correct.
With ``scale_feedforward=True`` g scales the feed-forward too and g = 0 leaves only the
Coriolis/gravity compensation (closer to a transparent robot).

The controller sees the plant only through ``model(s, model_p)`` (docs/architecture.md), so it runs
unchanged on every plant; ``model_p`` may leave out the human arm (Peng's "human force as
disturbance" view).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rehab_envs.core.components import Assistance, Controller
from rehab_envs.core.layout import Entry, Layout, affine_index, block_index
from rehab_envs.core.linalg import lambda_max_sym

# ---- ctrl_p and diag (declared once, core/layout.py): the kernel's offsets and the packing
CT_PARAMS = (
    Entry("scale_feedforward", 1, "0/1", "g scales the feed-forward D̂ẍ_d too"),
    Entry("kp", "m", "1/s²", "K_p per coordinate"),
    Entry("kd", "m", "1/s", "K_d per coordinate"),
)
#: entry e of ctrl_p starts at ``_O.e + _OM.e·m`` (namedtuples of ints, frozen by numba)
_O, _OM = affine_index(CT_PARAMS, "m", "CTParams")
DIAG_NAMES = ("error_norm", "gain", "stiffness_n_per_m")
_D = block_index(DIAG_NAMES, "CTDiag")
_N_DIAG = len(DIAG_NAMES)


@njit(cache=True)
def ct_control(t, x, xd, D, C, G, Y, des, f_meas, assist, ctrl_p, mem, dt, F=None, diag=None):
    """``ctrl_p`` as declared in :data:`CT_PARAMS` (scale_ff, K_p (m), K_d (m));
    ``assist = [g]``.

    diag = [‖e‖, g, rendered stiffness g·max(K_p)·λ_max(D̂) in N/m (or N·m/rad)]: the
    impedance the position feedback presents at the interaction point, which plants with an
    impedance limit (the UHP's 400 N/m) check.
    """
    m = x.shape[0]
    if F is None:
        F = np.empty(m)
    if diag is None:
        diag = np.empty(_N_DIAG)
    o_kp, o_kd = _O.kp + _OM.kp * m, _O.kd + _OM.kd * m
    g = assist[0]
    ff_scale = g if ctrl_p[_O.scale_feedforward] > 0.5 else 1.0
    en = 0.0
    for i in range(m):
        e = des[i] - x[i]
        en += e * e
    # F = D̂ a + Ĉ ẋ + Ĝ with a_j = ff·ẍ_d,j + g (K_p,j e_j + K_d,j ė_j), recomputed per row
    # (m ≤ 4) instead of stored
    for i in range(m):
        acc_d = 0.0
        acc_c = 0.0
        for j in range(m):
            a_j = ff_scale * des[2 * m + j] + g * (ctrl_p[o_kp + j] * (des[j] - x[j])
                                                   + ctrl_p[o_kd + j] * (des[m + j] - xd[j]))
            acc_d += D[i, j] * a_j
            acc_c += C[i, j] * xd[j]
        F[i] = acc_d + acc_c + G[i]
    kp_max = 0.0
    for i in range(m):
        kp_max = max(kp_max, ctrl_p[o_kp + i])
    diag[_D.error_norm] = np.sqrt(en)
    diag[_D.gain] = g
    diag[_D.stiffness_n_per_m] = g * kp_max * lambda_max_sym(D)
    return F, diag


class ComputedTorque(Controller):
    """Peng's PD computed-torque controller behind the Controller API.

    ``kp``/``kd`` default to the paper's 500 and 150 (per coordinate, 1/s² and 1/s).
    The single assistance parameter is the feedback gain g ∈ [0, 1] (paper: 1).
    """

    name = "ct"
    control = staticmethod(ct_control)
    reference = None
    assist_names = ("gain",)
    assist_units = ("1",)
    assist_more_help = (1.0,)   # a larger gain is more help (used by adaptive baselines)
    diag_names = DIAG_NAMES
    stiffness_diag = "stiffness_n_per_m"   # checked against the plant's impedance limit

    def __init__(self, kp: float | list = 500.0, kd: float | list = 150.0,
                 scale_feedforward: bool = False, gain_range: tuple[float, float] = (0.0, 1.0)):
        lo, hi = gain_range
        if not (0.0 <= lo < hi) or not np.isfinite(hi):
            raise ValueError(f"ComputedTorque: gain_range must satisfy 0 <= low < high, got {gain_range}")
        self.kp, self.kd = kp, kd
        for name, v in (("kp", kp), ("kd", kd)):
            if np.any(np.asarray(v, float) < 0) or not np.all(np.isfinite(v)):
                raise ValueError(f"ComputedTorque: {name} must be finite and >= 0, got {v}")
        self.scale_feedforward = bool(scale_feedforward)
        self.assist_low = np.array([lo])
        self.assist_high = np.array([hi])
        self.assist_default = np.array([1.0])

    def param_array(self, plant) -> np.ndarray:
        m = plant.dim
        return Layout(CT_PARAMS, m=m).pack(dict(
            scale_feedforward=1.0 if self.scale_feedforward else 0.0,
            kp=np.broadcast_to(np.asarray(self.kp, float), (m,)),
            kd=np.broadcast_to(np.asarray(self.kd, float), (m,))))

    def initial_memory(self, plant, s0) -> np.ndarray:
        return np.zeros(0)

    def assistance(self, plant) -> Assistance:
        return Assistance(self.assist_names, self.assist_units, self.assist_low,
                          self.assist_high, self.assist_default, self.assist_more_help)

    def diag_names_for(self, plant) -> tuple[str, ...]:
        return self.diag_names
