"""Where a training run's time goes, and what the learned policy returns on held-out patients.

    python benchmarks/train_cost.py --env FiveBarCT-v0 --seeds 0 1 2 \\
        [--set ppo.batch_size=128 --set ppo.n_epochs=5] [--label name] [--json out.json]

One ``train.py`` run per seed, in this process (``agents.train.train`` on the config of
``configs/<env>.yaml`` with the ``--set`` overrides, in a temporary run directory), with
timers around its parts:

- ``env_s``: the training vector env's ``step_wait`` (loops, step summaries, the policy
  interface, autoresets; the env side of a rollout);
- ``forward_s``: the policy's forward pass in rollouts (``policy.forward``: actions,
  values, log-probabilities of the collected steps);
- ``rollout_other_s``: the rest of ``collect_rollouts`` (observation normalisation,
  the rollout buffer, tensors, the info logger) minus the callbacks timed below;
- ``update_s``: PPO's ``train()`` (the minibatch epochs) plus GAE at the rollout's end;
- ``eval_s``: the validation evaluations (``MetricsEvalCallback._evaluate``);
- ``checkpoint_s``: checkpoint writes;
- ``wall_s``: ``train()`` from start to end (the rest is SB3's own bookkeeping and the
  run directory's files).

Times are the calling thread's CPU seconds by default (``--clock``).

Then the run's model that ``evaluate.py`` would evaluate (best if present, else final) is
rolled out on the held-out ``test`` patients (``evaluate.episodes`` of them, the same
seeds ``evaluate.py`` uses), deterministic: ``test_return`` is their mean return,
``test_returns`` each patient's (so two configurations can be compared paired by seed and
patient). Compare configurations interleaved.

``--estimate`` (with ``--envs``, default all 12 single-episode ids) instead trains each env
for ``--estimate-steps`` steps (whole rollouts) with its config, validation only at the start
and the end, and extrapolates each part to the config's budget: the per-step parts (env,
forward, rest of the rollout, updates) by the step ratio, the validation by the number of
evaluations the budget has (``1 + timesteps / eval_freq``, + 1 at the start with
``eval_at_start``). Their sum is the estimated one-seed training time per env; the total
is the suite's training (its evaluations come on top).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


#: the clock of the timed parts: the calling thread's CPU time (``--clock cpu``, default), which
#: leaves out the time other processes hold the core on a shared machine — with
#: ``train.vec_threads: 1`` and ``train.torch_threads: 1`` a run's work is all on this
#: thread — or the wall clock (``--clock wall``)
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
_clock = CLOCKS["cpu"]


class _Timer:
    """Seconds per key; time spent inside a ``rollout_s`` call is also added to
    ``<key>@rollout`` (the evaluations and checkpoints that run inside a rollout)."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self.in_rollout = False

    def wrap(self, key, fn):
        def timed(*a, **k):
            outer = self.in_rollout
            if key == "rollout_s":
                self.in_rollout = True
            t0 = _clock()
            try:
                return fn(*a, **k)
            finally:
                dt = _clock() - t0
                self.in_rollout = outer
                self.s[key] = self.s.get(key, 0.0) + dt
                if outer:
                    self.s[key + "@rollout"] = self.s.get(key + "@rollout", 0.0) + dt
        return timed


def train_and_measure(env_id: str, seed: int, overrides: dict, timesteps: int | None = None,
                      evaluate: bool = True) -> dict:
    """One timed run and its held-out return (module docstring)."""
    import numpy as np
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    from agents import factory
    from agents import train as train_mod
    from agents.callbacks import AtomicCheckpointCallback, MetricsEvalCallback
    from agents.config import config_path, load_config, with_overrides
    from rehab_envs.baselines.rollout import run_episode

    sets = {"train.seed": seed, "train.progress_bar": False, **overrides}
    if timesteps is not None:
        sets["train.timesteps"] = timesteps
    cfg = with_overrides(load_config(config_path(env_id)), sets)
    tm = _Timer()
    venv, eval_venv = train_mod.build_envs(cfg)
    venv.step_wait = tm.wrap("env_s", venv.step_wait)
    from stable_baselines3 import PPO
    from stable_baselines3.common.buffers import RolloutBuffer
    from stable_baselines3.common.policies import ActorCriticPolicy

    # class attributes, not instance ones: the model is pickled at every checkpoint
    patched = [(ActorCriticPolicy, "forward", tm.wrap("forward_s", ActorCriticPolicy.forward)),
               (PPO, "train", tm.wrap("update_s", PPO.train)),
               # GAE over the finished rollout: part of the update's cost, not the rollout's
               (RolloutBuffer, "compute_returns_and_advantage",
                tm.wrap("gae_s", RolloutBuffer.compute_returns_and_advantage)),
               (OnPolicyAlgorithm, "collect_rollouts",
                tm.wrap("rollout_s", OnPolicyAlgorithm.collect_rollouts)),
               (MetricsEvalCallback, "_evaluate", tm.wrap("eval_s", MetricsEvalCallback._evaluate)),
               (AtomicCheckpointCallback, "save", tm.wrap("checkpoint_s",
                                                          AtomicCheckpointCallback.save))]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patched]
    for obj, name, fn in patched:
        setattr(obj, name, fn)
    with tempfile.TemporaryDirectory(prefix="train_cost_") as tmp:
        run_dir = Path(tmp) / "run"
        run_dir.mkdir()
        (run_dir / "config.yaml").write_text(train_mod.dump_config(cfg))
        t0 = _clock()
        try:
            rc = train_mod.train(cfg, run_dir, envs=(venv, eval_venv))
        finally:
            for obj, name, fn in saved:
                setattr(obj, name, fn)
        wall = _clock() - t0
        if rc != 0:
            raise RuntimeError(f"training exited with {rc}")
        steps = int(json.loads((run_dir / "train_summary.json").read_text())["timesteps"])
        if not evaluate:
            return {"env": env_id, "seed": seed, "steps": steps, "wall_s": wall,
                    **_parts(tm.s)}
        env = factory.make_env(cfg)
        policy, model_path = factory.load_policy(run_dir, cfg, env)
        seeds = factory.patient_seeds("test", cfg.evaluate.episodes)
        t1 = time.perf_counter()
        returns = [run_episode(env, policy, s).values["episode_return"] for s in seeds]
        test_s = time.perf_counter() - t1
        env.close()
        which = model_path.name
    return {"env": env_id, "seed": seed, "overrides": overrides, "wall_s": wall,
            "steps": steps, **_parts(tm.s), "model": which,
            "test_return": float(np.mean(returns)),
            "test_returns": [float(r) for r in returns], "test_eval_s": test_s}


def _parts(s: dict) -> dict:
    """The timed parts (module docstring) from the timers' sums."""
    inner = s.get("eval_s@rollout", 0.0) + s.get("checkpoint_s@rollout", 0.0)
    other = (s.get("rollout_s", 0.0) - s.get("env_s@rollout", 0.0)
             - s.get("forward_s@rollout", 0.0) - s.get("gae_s@rollout", 0.0) - inner)
    return {"env_s": s.get("env_s", 0.0), "forward_s": s.get("forward_s@rollout", 0.0),
            "rollout_other_s": other, "update_s": s.get("update_s", 0.0) + s.get("gae_s", 0.0),
            "eval_s": s.get("eval_s", 0.0), "checkpoint_s": s.get("checkpoint_s", 0.0)}


KEYS = ("wall_s", "env_s", "forward_s", "rollout_other_s", "update_s", "eval_s",
        "checkpoint_s", "test_return")


def estimate(env_id: str, steps: int, overrides: dict) -> dict:
    """One env's training time at its config's budget, extrapolated from ``steps`` steps."""
    from agents.config import config_path, load_config

    cfg = load_config(config_path(env_id))
    t = cfg.train
    r = train_and_measure(env_id, 0, {"train.eval_freq": 10 ** 9, "train.checkpoint_freq":
                                      10 ** 9, **overrides}, timesteps=steps, evaluate=False)
    done = r["steps"]
    n_eval_short = int(t.eval_at_start) + 1
    per_eval = r["eval_s"] / n_eval_short
    n_eval = int(t.eval_at_start) + -(-t.timesteps // t.eval_freq)
    k = t.timesteps / done
    est = {q: r[q] * k for q in ("env_s", "forward_s", "rollout_other_s", "update_s")}
    est["eval_s"] = per_eval * n_eval
    est["total_s"] = sum(est.values())
    return {"env": env_id, "timesteps": t.timesteps, "measured_steps": done,
            "measured_wall_s": r["wall_s"], **est}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="FiveBarCT-v0")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--timesteps", type=int, default=None, help="override train.timesteps")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets")
    ap.add_argument("--label", default=None)
    ap.add_argument("--json", type=Path, default=None, help="append one JSON line per run")
    ap.add_argument("--estimate", action="store_true",
                    help="estimate each env's training time from a short run (docstring)")
    ap.add_argument("--envs", nargs="*", default=None, help="ids for --estimate (default: all 12)")
    ap.add_argument("--estimate-steps", type=int, default=8192)
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    args = ap.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]
    import torch
    import yaml
    torch.set_num_threads(1)
    overrides = {}
    for kv in args.sets:
        k, _, v = kv.partition("=")
        if not _:
            raise SystemExit(f"--set needs KEY=VALUE, got {kv!r}")
        overrides[k] = yaml.safe_load(v)
    if args.estimate:
        from rehab_envs import registry
        ids = args.envs or sorted(registry.ENVS)
        print("| env | timesteps | env s | forward s | rollout rest s | updates s | "
              "validation s | total s |\n|---|---|---|---|---|---|---|---|")
        total = 0.0
        for eid in ids:
            e = estimate(eid, args.estimate_steps, overrides)
            total += e["total_s"]
            print(f"| {eid} | {e['timesteps']} | {e['env_s']:.0f} | {e['forward_s']:.0f} | "
                  f"{e['rollout_other_s']:.0f} | {e['update_s']:.0f} | {e['eval_s']:.0f} | "
                  f"{e['total_s']:.0f} |", flush=True)
            if args.json:
                with open(args.json, "a") as fh:
                    fh.write(json.dumps(e) + "\n")
        print(f"| all | | | | | | | {total:.0f} ({total / 60:.1f} min) |")
        return 0
    rows = []
    for seed in args.seeds:
        r = train_and_measure(args.env, seed, overrides, args.timesteps)
        r["label"] = args.label or ",".join(args.sets) or "config"
        rows.append(r)
        print(json.dumps({k: (round(v, 2) if isinstance(v, float) else v)
                          for k, v in r.items() if k != "test_returns"}), flush=True)
        if args.json:
            with open(args.json, "a") as fh:
                fh.write(json.dumps(r) + "\n")
    print("| quantity | " + " | ".join(f"seed {r['seed']}" for r in rows) + " | median |")
    print("|---|" + "---|" * (len(rows) + 1))
    for k in KEYS:
        vals = [r[k] for r in rows]
        print(f"| {k} | " + " | ".join(f"{v:.2f}" for v in vals)
              + f" | {statistics.median(vals):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
