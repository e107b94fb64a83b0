"""Cost of the 1 kHz inner loop (controller + patient + physics), in one run.

    python benchmarks/bench_inner_loop.py [--seconds 2] [--env FiveBarCT-v0 ...]

Prints, per environment id:
- raw ``mujoco.mj_step`` of the plant's MJCF (RK4 as the backend uses it, and Euler);
- the compiled loop alone (``loop.run`` over one action period, no Python in between);
- a single ``gym.make`` env used interactively, analytic and mujoco backends;
- the envs as ``train.py`` runs them (``DummyVecEnv`` of 4 Monitor-wrapped envs +
  ``VecNormalize``), analytic backend;
each as µs per 1 kHz step and env (action) steps per second. Timings are medians of 3
repeats; the machine is shared, so run it on an idle machine and quote the numbers, never
assert on them in tests.
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import rehab_envs  # noqa: F401  (registers the ids)
from rehab_envs import registry


def timed(fn, seconds: float) -> tuple[float, int]:
    """(wall seconds, calls) of calling fn repeatedly for about ``seconds``."""
    fn()  # warm-up (compilation, caches)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return time.perf_counter() - t0, n


def median_rate(fn, seconds, repeats=3):
    """Median seconds per call over ``repeats`` timing windows."""
    return statistics.median(w / n for w, n in (timed(fn, seconds / repeats) for _ in range(repeats)))


def bench_mj_step(env, seconds):
    import mujoco
    model = env.plant.mujoco_model()
    data = mujoco.MjData(model)
    out = {}
    for name, integ in (("rk4", mujoco.mjtIntegrator.mjINT_RK4),
                        ("euler", mujoco.mjtIntegrator.mjINT_EULER)):
        model.opt.integrator = integ
        mujoco.mj_resetData(model, data)
        env.plant.mujoco_reset(model, data, env._s)

        def step100():
            for _ in range(100):
                mujoco.mj_step(model, data)
        out[name] = median_rate(step100, seconds) / 100
    return out


def bench_single(env_id, backend, seconds):
    env = gym.make(env_id, backend=backend)
    env.reset(seed=0)
    a = env.action_space.sample()
    state = {"n": 0}

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    per_step = median_rate(step, seconds)
    return per_step, env.unwrapped.n_substeps


def bench_vec(env_id, seconds, n_envs=4):
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    venv = VecNormalize(DummyVecEnv([lambda: Monitor(gym.make(env_id)) for _ in range(n_envs)]))
    venv.seed(0)
    venv.reset()
    acts = np.zeros((n_envs,) + venv.action_space.shape, dtype=np.float32)

    def step():
        venv.step(acts)
    per_vec_step = median_rate(step, seconds)
    return per_vec_step / n_envs


def bench_loop_only(env_id, seconds):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    n = env.n_substeps
    noise = np.zeros((n, env._n_noise))

    def run():
        env._loop.run(env._s.copy(), 0.5, env.dt_s, n, env._assist, env._task_p, env._plant_p,
                      env._model_p, env._ctrl_p, env._ctrl_mem.copy(), env._pat_p,
                      env._pat_mem.copy(), noise, env._n_pnoise, env._F_prev, env._log)
    return median_rate(run, seconds) / n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timing window per measurement")
    ap.add_argument("--env", nargs="*", default=None,
                    help=f"env ids without namespace (default: all of {list(registry.ENVS)})")
    args = ap.parse_args(argv)
    ids = args.env or list(registry.ENVS)
    us = 1e6
    print(f"{'env':<20} {'measurement':<44} {'µs/1kHz step':>13} {'env steps/s':>12}")
    for short in ids:
        env_id = f"rehab_envs/{short}"
        probe = gym.make(env_id).unwrapped
        probe.reset(seed=0)
        n = probe.n_substeps
        mj = bench_mj_step(probe, args.seconds)
        rows = [("raw mj_step (RK4, the backend's integrator)", mj["rk4"], None),
                ("raw mj_step (Euler)", mj["euler"], None),
                ("compiled loop only (loop.run)", bench_loop_only(env_id, args.seconds), None)]
        for backend in ("analytic", "mujoco"):
            per, n = bench_single(env_id, backend, args.seconds)
            rows.append((f"single gym.make env, {backend}", per / n, 1.0 / per))
        per = bench_vec(env_id, args.seconds)
        rows.append(("as train.py runs it: DummyVecEnv(4)+VecNormalize", per / n, 1.0 / per))
        for name, per_substep, sps in rows:
            sps_txt = f"{sps:12.0f}" if sps else " " * 12
            print(f"{short:<20} {name:<44} {per_substep * us:13.2f} {sps_txt}")
        base = mj["euler"]
        print(f"{short:<20} ratios to raw Euler mj_step: single analytic "
              f"{rows[3][1] / base:.2f}x, train.py way {rows[5][1] / base:.2f}x; "
              f"to RK4 mj_step: {rows[3][1] / mj['rk4']:.2f}x, {rows[5][1] / mj['rk4']:.2f}x")


if __name__ == "__main__":
    main()
