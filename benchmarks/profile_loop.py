"""Where the compiled loop's time goes: each kernel of a composition timed inside compiled code.

    python benchmarks/profile_loop.py [--env RRRCT-v0 ...] [--calls 200000]

Each component kernel of the env's loop (task ``desired``, plant ``observe``,
``human_jacobian``, ``measure``, ``model``, ``regressor``, ``actuate``, ``deriv``, the
controller's ``reference`` and ``control``, the patient's ``force``) is called ``--calls``
times from a numba loop that receives it as an argument (so Python's call overhead is not
in the number), on the env's state after one second of an episode. The loop's own cost is
the full ``run`` per step minus the sum of its parts (4 ``deriv`` calls per RK4 step): the
log writes, RK4 vector arithmetic and finiteness check. Kernels are called in the loop's
form, outputs as out-parameters (kernel ABI); a kernel still in the returning form is
shown as "ret." and its cost lands in the loop's remainder row. Numbers are ns per call;
the machine is shared, so read them as a profile, not as a timing.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from numba import njit

import rehab_envs  # noqa: F401
from rehab_envs import registry
from rehab_envs.core.kernel import kernel_abi, no_reference, no_regressor


# Each timer calls the kernel with its outputs as out-parameters (the loop's form: nothing
# allocated by a kernel in the new ABI; a kernel in the returning form runs behind the
# loop's generated wrapper, which these timers do not include).

@njit
def _t_desired(fn, n, t, p, des):
    acc = 0.0
    for i in range(n):
        acc += fn(t + 1e-9 * i, p, des)[0]
    return acc


@njit
def _t_observe(fn, n, s, p, x, xd):
    acc = 0.0
    for i in range(n):
        acc += fn(s, p, x, xd)[0][0]
    return acc


@njit
def _t_jacobian(fn, n, s, p, J):
    acc = 0.0
    for i in range(n):
        acc += fn(s, p, J)[0, 0]
    return acc


@njit
def _t_model(fn, n, s, p, x, xd, D, C, G):
    acc = 0.0
    for i in range(n):
        acc += fn(s, p, x, xd, D, C, G)[2][0, 0]
    return acc


@njit
def _t_measure(fn, n, s, f, p, noise, out):
    acc = 0.0
    for i in range(n):
        acc += fn(s, f, p, noise, out)[0]
    return acc


@njit
def _t_regressor(fn, n, s, v, a, p, Y):
    acc = 0.0
    for i in range(n):
        acc += fn(s, v, a, p, Y).sum()
    return acc


@njit
def _t_actuate(fn, n, s, F, p, u, F_eff):
    acc = 0.0
    for i in range(n):
        acc += fn(s, F, p, u, F_eff)[0][0]
    return acc


@njit
def _t_deriv(fn, n, s, u, f, p, out):
    acc = 0.0
    for i in range(n):
        acc += fn(s, u, f, p, out)[0]
    return acc


@njit
def _t_reference(fn, n, t, x, xd, des, fm, assist, cp, mem, dt, v, a):
    acc = 0.0
    for i in range(n):
        acc += fn(t, x, xd, des, fm, assist, cp, mem, dt, v, a)[0][0]
    return acc


@njit
def _t_control(fn, n, t, x, xd, D, C, G, Y, des, fm, assist, cp, mem, dt, F, diag):
    acc = 0.0
    for i in range(n):
        acc += fn(t, x, xd, D, C, G, Y, des, fm, assist, cp, mem, dt, F, diag)[0][0]
    return acc


@njit
def _t_force(fn, n, t, x, xd, des, F, J, pp, mem, noise, dt, f_h, diag):
    acc = 0.0
    for i in range(n):
        acc += fn(t, x, xd, des, F, J, pp, mem, noise, dt, f_h, diag)[0][0]
    return acc


def _per_call(f, n, fn, *args):
    f(fn, 100, *args)                        # compile + warm
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        f(fn, n, *args)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e9


def profile(short: str, calls: int) -> dict[str, float]:
    env = gym.make(f"rehab_envs/{short}").unwrapped
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(env.action_space.shape, np.float32))
    k = env.plant.kernels
    c = env.controller
    sim = env.simulation
    st = sim.state
    s, t, dt = st.s.copy(), st.t, env.dt_s
    pp, mp, cp, tp = sim.plant_params, sim.model_params, sim.controller_params, sim.task_params
    cmem, pmem, pat_p, assist = st.ctrl_mem.copy(), st.pat_mem.copy(), st.pat_p, st.assist
    m = env.plant.dim
    noise_p = np.zeros(sim.n_patient_noise)
    noise_s = np.zeros(env.plant.n_sensor_noise)
    x, xd = k.observe(s, pp)
    des = env.task.desired(t, tp)
    J = k.human_jacobian(s, pp)
    f_h = np.zeros(m)
    fm = k.measure(s, f_h, pp, noise_s)
    xm, xdm, D, C, G = k.model(s, mp)
    ref = getattr(c, "reference", None) or no_reference
    reg = k.regressor if ref is not no_reference else no_regressor
    v, a = ref(t, xm, xdm, des, fm, assist, cp, cmem.copy(), dt)
    Y = reg(s, v, a, mp)
    F, _ = c.control(t, xm, xdm, D, C, G, Y, des, fm, assist, cp, cmem.copy(), dt)
    u, _ = k.actuate(s, F, pp)
    # the outputs, allocated once by a call in the allocating form
    des_o = des.copy()
    x_o, xd_o = x.copy(), xd.copy()
    J_o = J.copy()
    fm_o = fm.copy()
    xm_o, xdm_o, D_o, C_o, G_o = xm.copy(), xdm.copy(), D.copy(), C.copy(), G.copy()
    v_o, a_o, Y_o = v.copy(), a.copy(), Y.copy()
    F_o, cd_o = F.copy(), np.zeros(len(c.diag_names))
    u_o, Fe_o = u.copy(), F.copy()
    fh_o, pd_o = f_h.copy(), np.zeros(len(env.patient.diag_names))
    sd_o = np.zeros_like(s)
    rows = (
        ("task desired", "task_desired", _t_desired, env.task.desired, (t, tp, des_o)),
        ("plant observe", "plant_observe", _t_observe, k.observe, (s, pp, x_o, xd_o)),
        ("plant human_jacobian", "plant_human_jacobian", _t_jacobian, k.human_jacobian,
         (s, pp, J_o)),
        ("patient force", "patient_force", _t_force, env.patient.force,
         (t, x, xd, des, F, J, pat_p, pmem, noise_p, dt, fh_o, pd_o)),
        ("plant measure", "plant_measure", _t_measure, k.measure, (s, f_h, pp, noise_s, fm_o)),
        ("plant model", "plant_model", _t_model, k.model, (s, mp, xm_o, xdm_o, D_o, C_o, G_o)),
        ("controller reference", "ctrl_reference", _t_reference, ref,
         (t, xm, xdm, des, fm, assist, cp, cmem.copy(), dt, v_o, a_o)),
        ("plant regressor", "plant_regressor", _t_regressor, reg, (s, v, a, mp, Y_o)),
        ("controller control", "ctrl_control", _t_control, c.control,
         (t, xm, xdm, D, C, G, Y, des, fm, assist, cp, cmem.copy(), dt, F_o, cd_o)),
        ("plant actuate", "plant_actuate", _t_actuate, k.actuate, (s, F, pp, u_o, Fe_o)),
    )
    out = {}
    for label, slot, timer, fn, args in rows:
        out[label] = (
            _per_call(timer, calls, fn, *args) if kernel_abi(fn, slot) else np.nan)
    out["plant deriv (x4 per step)"] = (4 * _per_call(_t_deriv, calls, k.deriv, s, u, f_h, pp,
                                                      sd_o)
                                        if kernel_abi(k.deriv, "plant_deriv") else np.nan)
    n = env.n_substeps
    noise = np.zeros((n, sim.n_noise))
    log = np.zeros((n, sim.layout.width))

    def run():
        sim.loop.run(s.copy(), t, dt, n, assist, tp, pp, mp, cp, cmem.copy(), pat_p,
                     pmem.copy(), noise, sim.n_patient_noise, st.F_prev, log)
    run()
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(max(1, calls // (20 * n))):
            run()
        best = min(best, (time.perf_counter() - t0) / (max(1, calls // (20 * n)) * n))
    total = best * 1e9
    out["loop glue and returning-form kernels (the rest)"] = total - np.nansum(list(out.values()))
    out["TOTAL per 1 kHz step"] = total
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", nargs="*", default=None)
    ap.add_argument("--calls", type=int, default=200_000)
    args = ap.parse_args(argv)
    ids = args.env or list(registry.ENVS)
    rows = {short: profile(short, args.calls) for short in ids}
    names = list(next(iter(rows.values())))
    print("| ns per call | " + " | ".join(ids) + " |")
    print("|---|" + "---|" * len(ids))
    for name in names:
        print(f"| {name} | " + " | ".join("ret." if np.isnan(rows[s][name]) else
                                            f"{rows[s][name]:.0f}" for s in ids) + " |")
    print("\nret.: a kernel still in the returning form; its cost (and its wrapper's copies) "
          "is in the last-but-one row.")


if __name__ == "__main__":
    main()
