"""Cost of the 1 kHz inner loop (controller + patient + physics), in one run.

    python benchmarks/bench_inner_loop.py [--seconds 2] [--env FiveBarCT-v0 ...]

Prints, per environment id:
- raw ``mujoco.mj_step`` of the plant's MJCF (RK4 as the backend uses it, and Euler);
- the bare-arithmetic limit: RK4 of the plant's equations with a PD law in scalars
  (``benchmarks/bare_rk4.py``; the five-bar and the RRR have one);
- the compiled loop alone (``loop.run`` over one action period, no Python in between), and
  its ratios to the bare limit and to raw RK4 ``mj_step`` (the speed issue's targets:
  ≤ 5× bare on the five-bar, ≤ 0.5× RK4 ``mj_step`` everywhere);
- a single ``gym.make`` env used interactively, analytic and mujoco backends;
- the envs as ``train.py`` runs them (``VecNormalize`` over 4 envs: the ``DummyVecEnv`` of
  Monitor-wrapped single envs, and the native vector env behind ``NativeVecEnv``);
- the Gymnasium vector env alone at N = 1, 4, 16, 64 instances;
- PPO with the env's config (``--ppo-steps`` env steps of ``model.learn``), both VecEnvs;
as one Markdown table: µs per 1 kHz step, env (action) steps per second, and the ratios
the speed issue sets goals for (loop / Euler ``mj_step``, MuJoCo backend / RK4 ``mj_step``,
vector env at N = 16 / ``DummyVecEnv(4)``). Timings are medians of 3
repeats; the machine is shared, so run it on an idle machine and quote the numbers, never
assert on them in tests.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import rehab_envs  # noqa: F401  (registers the ids)
from rehab_envs import registry

# always as ``benchmarks.bare_rk4``: numba's disk cache of its kernels records the module
# name, and a cache written under the script's top-level name ``bare_rk4`` fails to load in
# the tests (ModuleNotFoundError), which import it as ``benchmarks.bare_rk4``
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks import bare_rk4  # noqa: E402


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
        env.plant.mujoco_reset(model, data, env.simulation.state.s)

        def step100():
            for _ in range(100):
                mujoco.mj_step(model, data)
        out[name] = median_rate(step100, seconds) / 100
    return out


def bench_single(env_id, backend, seconds):
    env = gym.make(env_id, backend=backend)
    env.reset(seed=0)
    a = env.action_space.sample()

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    per_step = median_rate(step, seconds)
    return per_step, env.unwrapped.n_substeps


def bench_vec(env_id, seconds, n_envs=4, native=False):
    """``train.py``'s stack: VecNormalize over DummyVecEnv(Monitor(env)) or over
    VecMonitor(NativeVecEnv(AssistVectorEnv)); seconds per env step."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize
    if native:
        from agents.native_vec import NativeVecEnv
        vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
        venv = VecNormalize(VecMonitor(NativeVecEnv(vec, list(range(100)))))
    else:
        venv = VecNormalize(DummyVecEnv([lambda: Monitor(gym.make(env_id)) for _ in range(n_envs)]))
    venv.seed(0)
    venv.reset()
    acts = np.zeros((n_envs,) + venv.action_space.shape, dtype=np.float32)

    def step():
        venv.step(acts)
    per_vec_step = median_rate(step, seconds)
    return per_vec_step / n_envs


def bench_vector_env(env_id, seconds, n_envs):
    """The Gymnasium vector env alone (next-step autoreset); seconds per env step."""
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    acts = np.zeros((n_envs,) + venv.single_action_space.shape, dtype=np.float32)

    def step():
        venv.step(acts)
    return median_rate(step, seconds) / n_envs


def bench_ppo(short, timesteps, vec_env):
    """PPO of the env's config (its n_envs, n_steps, epochs…) for ``timesteps``: env steps
    per second of ``model.learn`` wall time (no evaluation, no checkpoints)."""
    import torch
    from agents.factory import make_model, make_vec_env, wrap_normalize
    from agents.config import load_config, parse_set_args, with_overrides
    cfg = with_overrides(load_config(f"configs/{short}.yaml"),
                         parse_set_args([f"train.vec_env={vec_env}"]))
    torch.set_num_threads(cfg.train.torch_threads)
    venv = wrap_normalize(cfg, make_vec_env(cfg, "train", cfg.train.n_envs, 0, 100), True)
    model = make_model(cfg, venv, None)
    model.learn(total_timesteps=cfg.ppo.n_steps * cfg.train.n_envs)   # warm-up rollout
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
    return timesteps / (time.perf_counter() - t0)


def bench_loop_only(env_id, seconds):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    n = env.n_substeps
    sim = env.simulation
    st = sim.state
    noise = np.zeros((n, sim.n_noise))
    log = np.zeros((n, sim.layout.width))

    def run():
        sim.loop.run(st.s.copy(), 0.5, env.dt_s, n, st.assist, sim.task_params, sim.plant_params,
                     sim.model_params, sim.controller_params, st.ctrl_mem.copy(), st.pat_p,
                     st.pat_mem.copy(), noise, sim.n_patient_noise, st.F_prev, log)
    return median_rate(run, seconds) / n


VECTOR_N = (1, 4, 16, 64)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timing window per measurement")
    ap.add_argument("--env", nargs="*", default=None,
                    help=f"env ids without namespace (default: all of {list(registry.ENVS)})")
    ap.add_argument("--ppo-steps", type=int, default=20480,
                    help="PPO env steps timed per env and VecEnv kind (0: skip PPO)")
    ap.add_argument("--loop-only", action="store_true",
                    help="only the loop columns (mj_step, bare, loop and their ratios)")
    args = ap.parse_args(argv)
    ids = args.env or list(registry.ENVS)
    us = 1e6
    head = ["env", "mj_step Euler / RK4 µs", "bare RK4 + PD µs", "compiled loop µs",
            "loop / bare", "loop / RK4", "loop / Euler",
            "single analytic µs", "single mujoco µs", "mujoco / RK4",
            "train.py dummy(4) steps/s", "train.py native(4) steps/s",
            *(f"vector N={n} steps/s" for n in VECTOR_N), "N=16 / dummy(4)",
            "PPO dummy steps/s", "PPO native steps/s"]
    if args.loop_only:
        head = head[:7]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for short in ids:
        env_id = f"rehab_envs/{short}"
        probe = gym.make(env_id).unwrapped
        probe.reset(seed=0)
        n = probe.n_substeps
        mj = bench_mj_step(probe, args.seconds)
        bare = bare_rk4.bare_us(probe.plant.name)
        loop = bench_loop_only(env_id, args.seconds)
        loop_cols = [short, f"{mj['euler'] * us:.2f} / {mj['rk4'] * us:.2f}",
                     "—" if bare is None else f"{bare:.3f}", f"{loop * us:.2f}",
                     "—" if bare is None else f"{loop * us / bare:.2f}x",
                     f"{loop / mj['rk4']:.2f}x", f"{loop / mj['euler']:.2f}x"]
        if args.loop_only:
            print("| " + " | ".join(loop_cols) + " |", flush=True)
            continue
        ana, _ = bench_single(env_id, "analytic", args.seconds)
        muj, _ = bench_single(env_id, "mujoco", args.seconds)
        dummy = bench_vec(env_id, args.seconds)
        native = bench_vec(env_id, args.seconds, native=True)
        vec = [bench_vector_env(env_id, args.seconds, k) for k in VECTOR_N]
        ppo = (["", ""] if args.ppo_steps <= 0 else
               [f"{bench_ppo(short, args.ppo_steps, v):.0f}" for v in ("dummy", "native")])
        row = [*loop_cols, f"{ana / n * us:.2f}", f"{muj / n * us:.2f}",
               f"{muj / n / mj['rk4']:.2f}x", f"{1 / dummy:.0f}", f"{1 / native:.0f}",
               *(f"{1 / v:.0f}" for v in vec), f"{dummy / vec[2]:.2f}x", *ppo]
        print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
