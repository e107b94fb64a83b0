"""Train an assistance policy with stable-baselines3.

    rehab-train [--env FiveBarCT-v0 | --config FILE] [--set key=value ...]
                [--algo ppo|sac|td3|recurrent_ppo|ars] [--timesteps N] [--seed S] [--n-envs K]
                [--out DIR]
    rehab-train --resume DIR [--timesteps N]

``--algo ars`` (program ids only; their shipped configs) is the program learner of
:mod:`agents.program_search`, which writes its own run files (that module's docstring);
everything below describes the SB3 algorithms.

(``python train.py ...`` in a checkout, ``python -m rehab_agents.train ...`` installed: the
same :func:`main`.) ``--env ID`` trains that env with its own config, ``configs/<ID>.yaml``
(one per registered id, shipped with the package; the default is FiveBarCT-v0);
``--config FILE`` uses any other config file. ``--set
key=value`` overrides any dotted config key (``--set ppo.gamma=0.99 --set
env.kwargs.assist_rate_limit=2``; the value is read as YAML, so ``true``, ``[64, 64]`` and
numbers keep their types) with the same validation as the file.

The run directory (default ``runs/<env>-<algo>-<seed>-<timestamp>`` under the current
directory) holds

- ``config.yaml``: the fully resolved config (every field, after command-line overrides);
- ``command.txt``: the exact command line(s) that produced the run (one per invocation);
- ``tb/``: TensorBoard logs (``rollout/``, ``train/``, ``episode/reward_<term>`` and
  ``episode/<metric>`` from the env's info, ``step/<assistance parameter>``, ``eval/`` on
  validation patients; the resolved config as text and as hyperparameters);
- ``checkpoints/ckpt_<steps>_steps.zip`` + ``..._vecnormalize.pkl`` (+ ``..._replay_buffer.pkl``
  for SAC/TD3) + the set's manifest ``ckpt_<steps>_steps.json``, at the first update at or
  after every multiple of ``train.checkpoint_freq`` timesteps, and once early, after the
  first update (PPO's first rollout of ``n_steps * n_envs``; SAC/TD3 after
  ``learning_starts``);
- ``train_segments.json``: every invocation's timesteps and wall time (updated every few
  seconds, so a killed segment counts up to its last update);
- ``best_model.zip`` + ``best_vecnormalize.pkl`` + ``best_model.json`` (the manifest, with
  the mean return): best mean return on the validation patients (with
  ``train.eval_at_start``, a trained model replaces the timestep-0 one only if it beats it
  by ``select.margin_per_step`` per episode step); ``evaluations.csv``: the validation
  history;
- ``final_model.zip`` + ``final_vecnormalize.pkl`` + ``final_model.json`` +
  ``train_summary.json`` at the end;
- ``run.lock``: the process writing the run (pid, host, command; empty when none);
- ``residual_law.json`` (``train.action_mode: residual``): the adaptive law the policy
  corrects and where it came from (searched on training patients when the run started, or
  given in the config); the law is also in ``config.yaml`` (``train.residual_law``).

Environments: ``train.n_envs`` instances of the native vector env (``train.vec_env:
native``; ``dummy``: a ``DummyVecEnv`` of single envs; the env's 1 kHz loop is
numba-compiled, so subprocess workers would cost more in IPC than they save; see
:mod:`agents.factory`), wrapped in ``VecNormalize`` (observations, and rewards for training
only); its statistics are saved beside every model and ``evaluate.py`` refuses a model
without them. Patients of the training envs come from the training cohort, the periodic
evaluation uses the validation cohort (``rehab_envs.patients.cohorts``). PPO trains whole
rollouts (``n_steps * n_envs``), so the final count can exceed ``--timesteps`` by up to one
rollout.

Everything is checked, and the envs are built, before the run directory is created; a
bad ``--out`` (a file, under a file, not writable) fails at once. Every file is written
whole or not at all; a model, its statistics and its replay buffer are one set with a
manifest (``<model>.json``) renamed last, so a reader never pairs a model with statistics
of another save. Checkpoints (``train.checkpoint_freq``) and validation evaluations
(``train.eval_freq``) fall at absolute timesteps: the first update (checkpoint) or step
(evaluation) at or after each multiple of the frequency, plus an evaluation at the end.

``--resume DIR`` continues an interrupted run from its newest intact checkpoint (an
unreadable or mismatched one is said and set aside as ``*.corrupt``) with the right
timestep count, the saved VecNormalize statistics and, for off-policy algorithms, the
replay buffer; evaluations, a best model and TensorBoard events newer than that
checkpoint are dropped (they belong to the lost trajectory: the events through
``purge_step``); a run without any checkpoint starts afresh from its ``config.yaml``.
A run killed and resumed has the checkpoints and evaluations (timesteps) of an
uninterrupted one; it is not bit-identical to it: a resume re-seeds the algorithm and the
envs (``seed + timesteps``, a fresh stream rather than a replay) and restarts the envs'
episodes, whose state is not in a checkpoint. ``train_summary.json``'s ``wall_time_s``
sums all segments. Ctrl-C (or SIGTERM) stops training at the next env step, saves a
checkpoint and exits with status 130 (143); PPO's checkpoint is then its state at the
start of the unfinished rollout (the last update), so the resumed run keeps its rollout
boundaries. A second signal quits at once.

The run directory is locked (``run.lock``, :mod:`agents.locks`) by the process that
writes it: a second ``train.py`` on it is refused with a message naming the holder (pid,
host, command); the lock of a process that died is taken over, with a note. A full disk
stops training with status 1 and a message naming the file, the free space, the last
complete checkpoint (kept) and the resume command. Errors in the input exit with status 2
and a message naming what was wrong.
"""
from __future__ import annotations

import argparse
import errno
import json
import shlex
import sys
from datetime import datetime
from pathlib import Path

import numpy as np

from rehab_envs.io import DiskFullError, atomic_write_text, free_bytes, human_bytes

from . import factory, locks
from .algorithms import ALGORITHMS, algorithm
from .config import config_dir, dump_config, load_config, parse_set_args, with_overrides
from .config import config_path as shipped_config

DEFAULT_ENV = "FiveBarCT-v0"


def parse_args(argv=None, prog: str | None = None):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", metavar="ID",
                   help="env id; trains with configs/<ID>.yaml (default FiveBarCT-v0)")
    p.add_argument("--config", type=Path,
                   help="YAML config (default: configs/<env id>.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a dotted config key, e.g. --set ppo.gamma=0.99 (repeatable)")
    p.add_argument("--algo", choices=tuple(ALGORITHMS), help="override train.algo")
    p.add_argument("--timesteps", type=int, help="override train.timesteps (total env steps)")
    p.add_argument("--seed", type=int, help="override train.seed")
    p.add_argument("--n-envs", type=int, dest="n_envs", help="override train.n_envs")
    p.add_argument("--out", type=Path,
                   help="run directory (default runs/<env>-<algo>-<seed>-<time>)")
    p.add_argument("--resume", type=Path, metavar="DIR",
                   help="continue the run in DIR from its newest checkpoint")
    return p.parse_args(argv)


def _command() -> str:
    return shlex.join([sys.executable, *sys.argv])


def _append_command(run_dir: Path) -> None:
    f = run_dir / "command.txt"
    old = f.read_text() if f.is_file() else ""
    atomic_write_text(f, old + f"# {datetime.now().isoformat(timespec='seconds')}\n{_command()}\n")


def config_path(args) -> Path:
    """The config file of ``--env`` / ``--config`` (clear error for an unknown id)."""
    if args.env is None:
        return args.config if args.config is not None else config_dir() / f"{DEFAULT_ENV}.yaml"
    try:
        path = shipped_config(args.env)
    except ValueError as e:
        raise ValueError(f"--env {e}") from None
    return args.config if args.config is not None else path


def resolve_config(args):
    """The validated config of a new run: file, then --set, then the named flags."""
    cfg = load_config(config_path(args))
    if args.env is not None and cfg.env.id.removeprefix("rehab_envs/") != args.env.removeprefix("rehab_envs/"):
        raise ValueError(f"--env {args.env} but {config_path(args)} configures {cfg.env.id}")
    cfg = with_overrides(cfg, parse_set_args(args.overrides), where="--set")
    cfg = with_overrides(cfg, {"train.algo": args.algo, "train.timesteps": args.timesteps,
                               "train.seed": args.seed, "train.n_envs": args.n_envs})
    # the saved config names the full id, so gym.make(cfg["env"]["id"]) works on its own
    return with_overrides(cfg, {"env.id": "rehab_envs/" + cfg.env.id.removeprefix("rehab_envs/")})


def check_run_dir(run_dir: Path, flag: str, new: bool) -> None:
    """Fail now, before the envs are built and anything is trained, if ``run_dir`` cannot
    be the run directory: a file, a path under a file, a directory that cannot be written,
    or (``new``) a directory that already holds something."""
    from rehab_envs.io import check_output_dir

    try:
        check_output_dir(run_dir, flag, must_be_empty=new)
    except ValueError as e:
        if new and "not empty" in str(e):
            raise ValueError(f"{e}; choose another directory, or continue that run with "
                             f"--resume {run_dir}") from None
        raise


def prepare_new_run(args):
    """Config and run directory of a new run, both checked; nothing written yet."""
    cfg = resolve_config(args)
    if args.out is not None:
        run_dir = args.out
    else:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = Path("runs") / (f"{cfg.env.id.removeprefix('rehab_envs/')}-{cfg.train.algo}-"
                                  f"{cfg.train.seed}-{stamp}")
    check_run_dir(run_dir, "--out", new=True)
    return cfg, run_dir


def record_invocation(cfg, run_dir: Path) -> None:
    """Create the run directory (if new) with the resolved config and this command line:
    done only once the config is valid and its envs were built."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        if not locks.held(run_dir):  # a new run (--resume locked its directory already)
            locks.hold(run_dir, what=f"--out {run_dir}")
            if any(p.name != locks.LOCK_FILE for p in run_dir.iterdir()):
                raise ValueError(f"--out {run_dir}: another run started in it meanwhile; "
                                 f"choose another directory")
        atomic_write_text(run_dir / "config.yaml", dump_config(cfg))
        _append_command(run_dir)
    except OSError as e:
        raise ValueError(f"{run_dir}: cannot write the run directory ({e})") from None


def prepare_resume(args):
    """Config and run directory of ``--resume DIR``, checked; nothing written yet."""
    run_dir = args.resume
    if not run_dir.is_dir():
        raise ValueError(f"--resume {run_dir}: no such run directory")
    if not (run_dir / "config.yaml").is_file():
        raise ValueError(f"--resume {run_dir}: no config.yaml in it (not a train.py run directory)")
    cfg = load_config(run_dir / "config.yaml")
    if args.env is not None or args.config is not None or args.overrides:
        raise ValueError("--env, --config and --set cannot be combined with --resume (the run "
                         "continues with its saved config.yaml)")
    for flag, key, val in (("--algo", "algo", args.algo), ("--seed", "seed", args.seed),
                           ("--n-envs", "n_envs", args.n_envs)):
        if val is not None and val != getattr(cfg.train, key):
            raise ValueError(f"{flag} {val}: cannot change train.{key} when resuming "
                             f"(the run has {getattr(cfg.train, key)})")
    if args.out is not None and args.out.resolve() != run_dir.resolve():
        raise ValueError("--out cannot be combined with --resume (the run continues in place)")
    check_run_dir(run_dir, "--resume", new=False)
    locks.hold(run_dir, what=f"--resume {run_dir}")   # before anything reads or rewrites it
    if args.timesteps is not None:
        cfg = with_overrides(cfg, {"train.timesteps": args.timesteps})
    return cfg, run_dir


def resolve_residual_law(cfg, progress=print):
    """``(cfg, record)``: a residual run's config with ``train.residual_law`` set, and what
    to store in ``residual_law.json`` (``None`` for other action modes).

    Without a law in the config it is searched now on training patients, with the
    evaluation's own search (:func:`rehab_envs.evaluation.comparison.adaptive_law`: its
    patients, grid and extension), so the run's law *is* the ``adaptive`` baseline its
    evaluation compares against."""
    if cfg.train.action_mode != "residual":
        return cfg, None
    if cfg.train.residual_law is not None:
        f, c = cfg.train.residual_law
        return cfg, {"forgetting": f, "gain": c, "source": "train.residual_law of the config"}
    from rehab_envs.evaluation.comparison import adaptive_law

    try:
        env = factory.make_env(cfg)
        try:
            law = adaptive_law(env, cfg.evaluate, progress=progress)
        finally:
            env.close()
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"cannot build {cfg.env.id} from the config: {e}") from None
    cfg = with_overrides(cfg, {"train.residual_law": [law["forgetting"], law["gain"]]})
    return cfg, {**law, "source": f"searched on {law['search_patients']} training patients "
                                  f"when the run started"}


def write_residual_law(run_dir: Path, record: dict | None) -> None:
    if record is not None:
        atomic_write_text(run_dir / "residual_law.json", json.dumps(record, indent=2) + "\n")


def build_envs(cfg):
    """The training and validation envs; any error of the env's configuration (patient,
    reward term, ``env.kwargs``, ...) surfaces here, before the run directory exists."""
    t = cfg.train
    try:
        # one reset and step: errors that only a reset or step finds (a patient file, a task)
        probe = factory.make_env(cfg)
        try:
            probe.reset(seed=t.seed,
                        options={"patient_seed": factory.patient_seeds("train", 1)[0]})
            probe.step(np.zeros(probe.action_space.shape, probe.action_space.dtype))
        finally:
            probe.close()
        venv = factory.make_vec_env(cfg, "train", t.n_envs, t.seed, t.train_patients)
        eval_venv = factory.wrap_normalize(
            cfg, factory.make_vec_env(cfg, "val", 1, t.seed, t.eval_episodes), training=False)
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"cannot build {cfg.env.id} from the config: {e}") from None
    return venv, eval_venv


def resume_candidates(run_dir: Path) -> list[tuple]:
    """``(steps, model, vecnormalize, replay buffer)`` of every checkpoint and of the final
    model, newest first."""
    out = []
    for s in factory.list_checkpoints(run_dir):
        f = factory.checkpoint_files(run_dir, s)
        out.append((s, f["model"], f["vecnormalize"], f["replay_buffer"]))
    final_m, final_n = (run_dir / f for f in factory.MODEL_FILES["final"])
    summary = run_dir / "train_summary.json"
    if final_m.is_file() and final_n.is_file() and summary.is_file():
        try:
            steps = int(json.loads(summary.read_text())["timesteps"])
        except (ValueError, KeyError, TypeError):
            print(f"warning: {summary} cannot be read; not resuming from the final model",
                  file=sys.stderr)
        else:
            out.append((steps, final_m, final_n, run_dir / "final_replay_buffer.pkl"))
    return sorted(out, key=lambda c: c[0], reverse=True)


def load_resume_point(cfg, run_dir: Path, venv):
    """The newest intact checkpoint (or final model) loaded onto ``venv``:
    ``(steps, model, VecNormalize env)``, or ``None`` when there is none (the run starts
    afresh). An unreadable newer one is said on stderr, set aside as ``*.corrupt`` (if a
    checkpoint) and skipped. Evaluations and a best model newer than the chosen point are
    dropped (:func:`agents.callbacks.discard_after`)."""
    from .callbacks import check_model_set, discard_after

    t = cfg.train
    for steps, model_p, norm_p, rb_p in resume_candidates(run_dir):
        try:
            mismatch = check_model_set(model_p, norm_p)
            if mismatch:
                raise ValueError(mismatch)
            env = factory.wrap_normalize(cfg, venv, training=True, stats=norm_p.read_bytes())
            model = factory.load_model(t.algo, model_p, env=env)
        except (ValueError, OSError) as e:
            why = str(e).removeprefix(f"{model_p}: ")
            where = norm_p if "VecNormalize" in why or why.startswith(norm_p.name) else model_p
            aside = ""
            if model_p.parent.name == "checkpoints":  # out of the way of the next resume
                model_p.rename(model_p.with_name(model_p.name + ".corrupt"))
                aside = f"; set aside as {model_p.name}.corrupt"
            print(f"warning: {where.name} ({steps} timesteps) cannot be read: {why}{aside}; "
                  f"falling back to the next older checkpoint", file=sys.stderr)
            continue
        env.norm_reward = t.normalize_reward
        if hasattr(model, "replay_buffer"):
            if rb_p is not None and rb_p.is_file():
                try:
                    model.load_replay_buffer(str(rb_p))
                except Exception as e:  # truncated: the policy is intact, the buffer is not
                    print(f"warning: {rb_p.name} cannot be read ({type(e).__name__}: {e}); "
                          f"{t.algo.upper()} resumes with an empty buffer", file=sys.stderr)
            else:
                print(f"warning: no replay buffer beside {model_p.name}; "
                      f"{t.algo.upper()} resumes with an empty buffer", file=sys.stderr)
        steps = int(model.num_timesteps)
        print(f"resuming from {model_p} ({steps} timesteps)")
        for note in discard_after(run_dir, steps):
            print(f"note: {note} (they belong to the interrupted trajectory)", file=sys.stderr)
        return steps, model, env
    print(f"note: {run_dir} has no intact checkpoint (looked in {run_dir / 'checkpoints'}): "
          f"starting the run afresh from its config.yaml", file=sys.stderr)
    for note in discard_after(run_dir, 0):
        print(f"note: {note}", file=sys.stderr)
    return None


def first_checkpoint_at(cfg) -> int:
    """Timesteps of the early checkpoint: the end of the first update (on-policy: one
    rollout of ``n_steps * n_envs``; off-policy: the first gradient step, after
    ``learning_starts``)."""
    return algorithm(cfg.train.algo).first_update_at(cfg.algo_config(), cfg.train.n_envs)


def selection_margin(cfg) -> float:
    """How much a trained model's mean validation return must beat the timestep-0 one's to
    replace it as the best model (return units): ``select.margin_per_step`` x the
    episode's steps (0 without ``train.eval_at_start``: there is no timestep-0 model)."""
    if not cfg.train.eval_at_start or cfg.select.margin_per_step == 0:
        return 0.0
    return cfg.select.margin_per_step * factory.episode_steps(cfg)


def train(cfg, run_dir: Path, envs=None, resume=None, prog: str = "rehab-train",
          after_eval=None) -> int:
    """Train (``resume``: ``(steps, model, env)`` from :func:`load_resume_point`); ``prog``
    is the command the interruption message tells to resume with; ``after_eval``: an SB3
    callback run after every validation evaluation (its parent's ``last_mean_reward`` is
    the validation return; returning False stops training, as a tuner's pruner does)."""
    import torch
    import yaml
    from stable_baselines3.common.callbacks import CallbackList

    from .callbacks import (AtomicCheckpointCallback, InfoLoggerCallback, MetricsEvalCallback,
                            RunInfoCallback, SegmentLedger, StopOnSignal, flat_hparams,
                            tensorboard_logger)

    locks.hold(run_dir)   # a no-op under main(), which holds it already
    torch.set_num_threads(cfg.train.torch_threads)
    t = cfg.train
    venv, eval_venv = envs if envs is not None else build_envs(cfg)
    tb_dir = str(run_dir / "tb")
    start_steps = 0
    if resume is None:
        env = factory.wrap_normalize(cfg, venv, training=True)
        model = factory.make_model(cfg, env, tensorboard_log=tb_dir)
    else:
        start_steps, model, env = resume
        model.tensorboard_log = tb_dir
        # a fresh random stream for the continuation (not a replay of the first one)
        model.set_random_seed(t.seed + start_steps)
        venv.seed(t.seed + start_steps)
    ledger = SegmentLedger(run_dir)
    legacy_wall = _summary(run_dir).get("wall_time_s", 0.0) if not ledger.path.is_file() else 0.0
    remaining = t.timesteps - int(model.num_timesteps)
    if remaining <= 0:
        print(f"{run_dir}: already trained for {model.num_timesteps} timesteps "
              f"(target {t.timesteps}); nothing to do. Raise --timesteps to continue.")
        ledger.segments = ledger.load()
        _write_final(cfg, run_dir, model, ledger.total_wall_s() + float(legacy_wall), 0.0,
                     start_steps)
        return 0

    ledger.start(start_steps, legacy_wall_s=float(legacy_wall))
    ckpt = AtomicCheckpointCallback(run_dir, t.checkpoint_freq, first_at=first_checkpoint_at(cfg),
                                    ledger=ledger)
    evalcb = MetricsEvalCallback(eval_venv, run_dir, t.eval_freq, end_at=t.timesteps,
                                 start_margin=selection_margin(cfg),
                                 n_eval_episodes=t.eval_episodes, deterministic=True,
                                 verbose=0, callback_after_eval=after_eval)
    evalcb.eval_at_start = t.eval_at_start
    saved = yaml.safe_load(dump_config(cfg))
    hparams = flat_hparams({k: saved[k] for k in ("env", "train", t.algo)})
    stop = StopOnSignal()
    callbacks = CallbackList([stop, RunInfoCallback(dump_config(cfg), hparams),
                              InfoLoggerCallback(), ledger, ckpt, evalcb])
    # events of a discarded trajectory (after the resume point; any, when starting afresh
    # in a directory that has some) are purged in TensorBoard's view
    tb_old = any((run_dir / "tb").rglob("events.out.tfevents*"))
    model.set_logger(tensorboard_logger(run_dir / "tb", t.algo, purge_step=(
        start_steps + 1 if resume is not None else 0 if tb_old else None)))
    print(f"run directory: {run_dir}\n{t.algo.upper()} on {cfg.env.id}, "
          f"{start_steps} -> {t.timesteps} timesteps, {t.n_envs} envs, seed {t.seed}")
    stop.install()
    raised = False
    try:
        model.learn(total_timesteps=remaining, callback=callbacks, tb_log_name=t.algo,
                    reset_num_timesteps=resume is None, progress_bar=t.progress_bar)
    except KeyboardInterrupt:  # a second Ctrl-C, or one outside the step loop
        stop.requested = stop.requested or 2
        raised = True
    except OSError as e:
        if not disk_full(e):
            raise
        return _stop_disk_full(e, run_dir, int(model.num_timesteps), ledger, prog)
    finally:
        stop.uninstall()
    if stop.requested is not None:
        at = int(model.num_timesteps)
        try:
            steps, path = ckpt.save_interrupted(in_rollout=not raised)
            ledger.update(steps, status="interrupted")
        except OSError as e:
            if not disk_full(e):
                raise
            return _stop_disk_full(e, run_dir, at, ledger, prog)
        dropped = (f" (the state after the last update: the {at - steps} steps of the "
                   f"unfinished rollout are dropped, a resume would not train on them)"
                   if steps != at else "")
        print(f"\ninterrupted at {steps} timesteps{dropped}; checkpoint {path} saved. "
              f"Continue with: {prog} --resume {run_dir}", file=sys.stderr)
        return 128 + int(stop.requested)  # 130 for Ctrl-C, 143 for SIGTERM
    wall = ledger.elapsed()
    try:
        ckpt.save_at_end()
        ledger.update(int(model.num_timesteps), status="finished")
        _write_final(cfg, run_dir, model, ledger.total_wall_s(), wall, start_steps)
    except OSError as e:
        if not disk_full(e):
            raise
        return _stop_disk_full(e, run_dir, int(model.num_timesteps), ledger, prog)
    n = int(model.num_timesteps) - start_steps
    if np.isfinite(evalcb.best_mean_reward):
        best = f"best validation return {evalcb.best_mean_reward:.4g}"
    else:
        best = (f"no validation evaluation ran (train.eval_freq is {t.eval_freq} timesteps), "
                f"so there is no best model")
    print(f"trained {n} timesteps in {wall:.1f} s ({n / max(wall, 1e-9):.0f} steps/s); "
          f"final model {run_dir / 'final_model.zip'}; {best}")
    return 0


def disk_full(e: OSError) -> bool:
    """``e`` says the file system is full (or the quota used up)."""
    return isinstance(e, DiskFullError) or e.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1))


def _stop_disk_full(e: OSError, run_dir: Path, steps: int, ledger, prog: str) -> int:
    """A full disk: say what could not be written, where, the space left, what is kept
    and how to continue; status 1."""
    what = str(e) if isinstance(e, DiskFullError) else (
        f"no space left on device ({e}; {human_bytes(free_bytes(run_dir))} free in {run_dir})")
    try:
        ledger.update(steps, status="stopped: disk full")
    except OSError:
        pass
    done = factory.list_checkpoints(run_dir)
    kept = (f"the last complete checkpoint, {factory.checkpoint_files(run_dir, done[-1])['model']} "
            f"({done[-1]} timesteps), is kept" if done else
            "there is no checkpoint yet (a resume will start afresh)")
    print(f"\nerror: {what}. Training stopped at {steps} timesteps; nothing was left "
          f"half-written and {kept}. Free some space there, then continue with: "
          f"{prog} --resume {run_dir}", file=sys.stderr)
    return 1


def _summary(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "train_summary.json").read_text())
    except (OSError, ValueError):
        return {}


def _write_final(cfg, run_dir, model, wall_total, wall, start_steps):
    from .callbacks import save_model_set

    save_model_set(model, run_dir / "final_model.zip", run_dir / "final_vecnormalize.pkl",
                   run_dir / "final_replay_buffer.pkl" if hasattr(model, "replay_buffer") else None)
    atomic_write_text(run_dir / "train_summary.json", json.dumps(
        {"algo": cfg.train.algo, "env": cfg.env.id, "timesteps": int(model.num_timesteps),
         "wall_time_s": round(wall_total, 2),  # every segment, interrupted ones included
         "last_segment_start": start_steps, "last_segment_wall_time_s": round(wall, 2)},
        indent=2) + "\n")


def check_env(cfg) -> None:
    """One reset and step of the configured env (errors a reset or step finds), before
    the run directory is written: what :func:`build_envs` does for a learner that builds
    its own envs."""
    try:
        env = factory.make_env(cfg)
        try:
            env.reset(seed=cfg.train.seed,
                      options={"patient_seed": factory.patient_seeds("train", 1)[0]})
            env.step(np.zeros(env.action_space.shape, env.action_space.dtype))
        finally:
            env.close()
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"cannot build {cfg.env.id} from the config: {e}") from None


def _train_other(cfg, run_dir: Path, resume: bool, prog: str | None) -> int:
    """A learner of the table that is not SB3 (its row's ``trainer``, e.g. ``ars``)."""
    if cfg.train.action_mode != "absolute":
        raise ValueError(f"train.algo {cfg.train.algo} acts on the env's own action: set "
                         f"train.action_mode: absolute (a residual is env.kwargs.residual "
                         f"of a program env), got {cfg.train.action_mode}")
    check_env(cfg)
    record_invocation(cfg, run_dir)
    return algorithm(cfg.train.algo).load("trainer")(cfg, run_dir, resume=resume,
                                                     prog=prog or "rehab-train")


def main(argv=None, prog: str | None = None) -> int:
    """The command line (``rehab-train``; ``prog``: the name in help and messages)."""
    args = parse_args(argv, prog)
    locks.die_with_parent()   # a child of the suite dies with it
    before = locks.held_now()
    try:
        # everything is checked and the envs are built before anything is written
        if args.resume is not None:
            cfg, run_dir = prepare_resume(args)
            if algorithm(cfg.train.algo).trainer is not None:
                return _train_other(cfg, run_dir, True, prog)
            envs = build_envs(cfg)
            resume = load_resume_point(cfg, run_dir, envs[0])
        else:
            cfg, run_dir = prepare_new_run(args)
            if algorithm(cfg.train.algo).trainer is not None:
                return _train_other(cfg, run_dir, False, prog)
            cfg, law = resolve_residual_law(cfg)
            envs = build_envs(cfg)
            resume = None
            record_invocation(cfg, run_dir)
            write_residual_law(run_dir, law)
            return train(cfg, run_dir, envs, resume, prog=prog or "rehab-train")
        record_invocation(cfg, run_dir)
        return train(cfg, run_dir, envs, resume, prog=prog or "rehab-train")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        locks.release_since(before)


if __name__ == "__main__":
    sys.exit(main())
