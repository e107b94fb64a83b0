"""Interleaved A/B timing of the env step, the Python around the loop, and the vector env.

    python benchmarks/env_step_ab.py --a /work/wt/base --b . --rounds 4

Each round runs one process per checkout (``PYTHONPATH=<checkout>``, ``rehab_envs.__file__``
printed and checked), A then B, and each process times, per env id, ``--windows`` windows
of ``--seconds`` each:

- ``loop_us_per_1khz_step``: the compiled loop alone over one action period;
- ``raw_step_us``: ``step`` of the raw env (``.unwrapped``: no Gymnasium wrappers), a
  fixed action, reset at episode ends; ``python_us_per_step``: in the same windows, the
  step's time minus the time spent inside the compiled loop's ``run`` (timed around each
  call): the Python per env step (action, noise draw, summary, reward, observation, info,
  the episode's sums, resets and episode summaries amortised);
- ``env_step_us``: the same through ``gym.make``'s wrappers;
- ``vec{N}_1thread_us`` (N = 1, 4, 16): the native vector env on the calling thread, µs per
  env step (per instance); ``vec_python_us_per_step``: at N = 16, the same minus the time
  inside the compiled batch of loops (``run_batch``), per instance and step;
- ``vec{N}_us`` (N = 1, 4, 16): the vector env with its default threads (the cores this
  process may use), µs per env step, timed on the wall clock; ``vec16_speedup`` =
  ``raw_step_wall_us`` (the raw env's step on the wall clock, in windows interleaved with
  the vector env's) / ``vec16_us``: the throughput of N = 16 over one env's.

Reported: the best window over all rounds (the least disturbed by other processes on a
shared machine) and the median, A and B side by side. Times on the calling thread's CPU
clock (``--clock cpu``, default) leave out the time other processes hold the core; the
threaded vector env is always timed on the wall clock (its work is on other threads).
``--worker`` is the per-process part (prints JSON).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

IDS = ("FiveBarCT-v0", "UHPCT-v0", "RRRCT-v0", "NTUHArmCT-v0")


CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
_clock = CLOCKS["cpu"]


def _windows(fn, seconds: float, windows: int, per_call: int) -> list[float]:
    """Seconds per unit (``per_call`` units per call of ``fn``) in each timing window."""
    fn()
    out = []
    for _ in range(windows):
        n, t0 = 0, _clock()
        while _clock() - t0 < seconds:
            fn()
            n += 1
        out.append((_clock() - t0) / (n * per_call))
    return out


def _loop_fn(u):
    """One action period of the compiled loop alone, from the env's current state (the
    public Simulation if the checkout has one, else the env's private arrays)."""
    import numpy as np
    n = u.n_substeps
    sim = getattr(u, "simulation", None)
    if sim is not None:
        st = sim.state
        noise, log = np.zeros((n, sim.n_noise)), np.zeros((n, sim.layout.width))
        args = (sim.task_params, sim.plant_params, sim.model_params, sim.controller_params)
        return lambda: sim.loop.run(st.s.copy(), 0.5, u.dt_s, n, st.assist, *args,
                                    st.ctrl_mem.copy(), st.pat_p, st.pat_mem.copy(), noise,
                                    sim.n_patient_noise, st.F_prev, log)
    noise = np.zeros((n, u._n_noise))
    return lambda: u._loop.run(u._s.copy(), 0.5, u.dt_s, n, u._assist, u._task_p, u._plant_p,
                               u._model_p, u._ctrl_p, u._ctrl_mem.copy(), u._pat_p,
                               u._pat_mem.copy(), noise, u._n_pnoise, u._F_prev, u._log)


QUANTITIES = ("loop_us_per_1khz_step", "raw_step_us", "python_us_per_step", "env_step_us",
              "vec1_1thread_us", "vec4_1thread_us", "vec16_1thread_us",
              "vec_python_us_per_step", "vec1_us", "vec4_us", "vec16_us", "raw_step_wall_us",
              "vec16_speedup")


class _TimedRun:
    """A stand-in for a compiled module whose ``name`` function is timed (CPU clock of
    the calling thread; the loops run on it in these measurements)."""

    def __init__(self, module, name):
        self._fn = getattr(module, name)
        self._module = module
        self.spent = 0.0
        setattr(self, name, self._timed)

    def _timed(self, *a):
        t0 = time.thread_time()
        try:
            return self._fn(*a)
        finally:
            self.spent += time.thread_time() - t0

    def __getattr__(self, name):
        return getattr(self._module, name)


def _python_windows(step, timer, seconds, windows):
    """µs per call of ``step`` outside the timed compiled function, per window."""
    step()
    out = []
    for _ in range(windows):
        n, t0, s0 = 0, time.thread_time(), timer.spent
        while time.thread_time() - t0 < seconds:
            step()
            n += 1
        out.append(((time.thread_time() - t0) - (timer.spent - s0)) / n * 1e6)
    return out


def _stepper(env, a):
    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return step


def worker(ids, seconds: float, windows: int) -> dict:
    import gymnasium as gym
    import numpy as np

    import rehab_envs
    global _clock
    out = {"rehab_envs": str(Path(rehab_envs.__file__).resolve().parent)}
    cpu = _clock
    for eid in ids:
        env = gym.make(f"rehab_envs/{eid}")
        env.reset(seed=0)
        u = env.unwrapped
        a = np.zeros(env.action_space.shape, np.float32)
        for _ in range(5):
            env.step(a)
        n_sub = u.n_substeps
        loop = _windows(_loop_fn(u), seconds, windows, n_sub)
        raw = _windows(_stepper(u, a), seconds, windows, 1)
        wrapped = _windows(_stepper(env, a), seconds, windows, 1)
        sim = u.simulation
        loop_module = sim._loop
        timer = sim._loop = _TimedRun(loop_module, "run")
        python = _python_windows(_stepper(u, a), timer, seconds, windows)
        sim._loop = loop_module
        res = {"loop_us_per_1khz_step": [v * 1e6 for v in loop],
               "raw_step_us": [v * 1e6 for v in raw],
               "python_us_per_step": python,
               "env_step_us": [v * 1e6 for v in wrapped]}
        for threads in (1, None):
            for N in (1, 4, 16):
                venv = gym.make_vec(f"rehab_envs/{eid}", num_envs=N,
                                    vectorization_mode="vector_entry_point", num_threads=threads)
                venv.reset(seed=0)
                acts = np.zeros((N,) + venv.single_action_space.shape, np.float32)
                _clock = cpu if threads == 1 else CLOCKS["wall"]
                try:
                    w = _windows(lambda: venv.step(acts), seconds, windows, N)
                finally:
                    _clock = cpu
                if threads == 1 and N == 16:
                    b = venv.batch
                    timer = b._batch = _TimedRun(b._batch, "run_batch")
                    res["vec_python_us_per_step"] = [
                        v / N for v in _python_windows(lambda: venv.step(acts), timer,
                                                       seconds, windows)]
                venv.close()
                key = f"vec{N}_1thread_us" if threads == 1 else f"vec{N}_us"
                res[key] = [v * 1e6 for v in w]
        # the single env on the wall clock too, right after the threaded N = 16 windows
        _clock = CLOCKS["wall"]
        try:
            res["raw_step_wall_us"] = [v * 1e6 for v in _windows(_stepper(u, a), seconds,
                                                                  windows, 1)]
        finally:
            _clock = cpu
        res["vec16_speedup"] = [r / v for r, v in zip(res["raw_step_wall_us"], res["vec16_us"])]
        out[eid] = res
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", type=Path, help="checkout A (e.g. the old one)")
    ap.add_argument("--b", type=Path, help="checkout B")
    ap.add_argument("--envs", nargs="*", default=list(IDS))
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--windows", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.4)
    ap.add_argument("--json", type=Path, default=None, help="also write every window here")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        global _clock
        _clock = CLOCKS[args.clock]
        print(json.dumps(worker(args.envs, args.seconds, args.windows)))
        return 0
    runs = {"A": [], "B": []}
    for r in range(args.rounds):
        for label, tree in (("A", args.a), ("B", args.b)):
            env = {**os.environ, "PYTHONPATH": str(Path(tree).resolve()),
                   "PYTHONDONTWRITEBYTECODE": "1"}     # nothing written into the checkouts
            cmd = [sys.executable, __file__, "--worker", "--clock", args.clock,
                   "--seconds", str(args.seconds),
                   "--windows", str(args.windows), "--envs", *args.envs]
            res = json.loads(subprocess.run(cmd, env=env, capture_output=True, text=True,
                                            check=True).stdout.splitlines()[-1])
            want = (Path(tree).resolve() / "rehab_envs")
            if Path(res["rehab_envs"]) != want:
                raise RuntimeError(f"{label}: imported {res['rehab_envs']}, not {want}")
            runs[label].append(res)
            print(f"round {r + 1} {label} done ({res['rehab_envs']})", file=sys.stderr,
                  flush=True)
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1) + "\n")
    print(f"A = {runs['A'][0]['rehab_envs']}\nB = {runs['B'][0]['rehab_envs']}")
    print("| env | quantity | A best | B best | B/A best | A median | B median |")
    print("|---|---|---|---|---|---|---|")
    for eid in args.envs:
        for q in QUANTITIES:
            a = [v for run in runs["A"] for v in run[eid][q]]
            b = [v for run in runs["B"] for v in run[eid][q]]
            best = max if q.endswith("speedup") else min     # a speed-up: higher is better
            print(f"| {eid} | {q} | {best(a):.2f} | {best(b):.2f} | {best(b) / best(a):.3f} | "
                  f"{statistics.median(a):.2f} | {statistics.median(b):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
