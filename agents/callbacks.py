"""Training callbacks: TensorBoard logging of the env's reward terms and metrics, atomic
checkpoints, and a periodic evaluation that keeps the best model with its statistics.

Every file is written whole or not at all (temp file in the same directory +
``os.replace``), so an interrupted run never leaves a half-written model behind; the model
file of a checkpoint is written *last*, which makes its presence the marker of a complete
checkpoint (``train.py --resume`` relies on that).
"""
from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from agents.factory import checkpoint_files, dumps_vecnormalize, list_checkpoints
from rehab_envs.reproduce.common import atomic_write_text


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def model_bytes(model) -> bytes:
    buf = io.BytesIO()
    model.save(buf)
    return buf.getvalue()


def replay_buffer_bytes(model) -> bytes | None:
    if getattr(model, "replay_buffer", None) is None:
        return None
    buf = io.BytesIO()
    model.save_replay_buffer(buf)
    return buf.getvalue()


def save_model_set(model, model_path: Path, norm_path: Path, buffer_path: Path | None = None):
    """Save statistics (and replay buffer) first, the model last, each atomically."""
    vn = model.get_vec_normalize_env()
    if vn is not None:
        atomic_write_bytes(norm_path, dumps_vecnormalize(vn))
    if buffer_path is not None:
        rb = replay_buffer_bytes(model)
        if rb is not None:
            atomic_write_bytes(buffer_path, rb)
    atomic_write_bytes(model_path, model_bytes(model))


class InfoLoggerCallback(BaseCallback):
    """Log every reward term and episode metric the env reports, not only the return.

    Per finished episode: ``episode/reward_<term>`` (the term summed over the episode, raw
    reward units) and ``episode/<metric>`` from ``info["episode_metrics"]``; per step, the
    mean assistance actually applied (``step/assist_<i>``). Values are averaged by SB3's
    logger until its next dump (every PPO rollout / SAC log interval).
    """

    def __init__(self):
        super().__init__()
        self._sums: list[dict[str, float]] = []

    def _on_training_start(self) -> None:
        self._sums = [dict() for _ in range(self.training_env.num_envs)]

    def _on_step(self) -> bool:
        infos = self.locals.get("infos", [])
        dones = self.locals.get("dones", np.zeros(len(infos), dtype=bool))
        for i, info in enumerate(infos):
            sums = self._sums[i]
            for k, v in (info.get("reward_terms") or {}).items():
                sums[k] = sums.get(k, 0.0) + float(v)
            assist = (info.get("metrics") or {}).get("assist")
            if assist is not None:
                for j, a in enumerate(np.atleast_1d(assist)):
                    self.logger.record_mean(f"step/assist_{j}", float(a))
            if dones[i]:
                for k, v in sums.items():
                    self.logger.record_mean(f"episode/reward_{k}", v)
                for k, v in (info.get("episode_metrics") or {}).items():
                    if np.isscalar(v) and np.isfinite(v):
                        self.logger.record_mean(f"episode/{k}", float(v))
                self._sums[i] = {}
        return True


class StopOnSignal(BaseCallback):
    """Ctrl-C / SIGTERM ask training to stop at the next env step instead of raising.

    Why: a KeyboardInterrupt raised inside the numba-compiled env loop surfaces as a
    ``SystemError`` from the dispatcher, not as KeyboardInterrupt, so it cannot be caught
    reliably; a flag checked between steps always stops cleanly. A second signal gets the
    default behaviour (immediate exit).
    """

    def __init__(self, signals=None):
        super().__init__()
        import signal

        self._signal = signal
        self.signals = signals if signals is not None else (signal.SIGINT, signal.SIGTERM)
        self.requested: int | None = None
        self._old = {}

    def install(self) -> "StopOnSignal":
        for sig in self.signals:
            self._old[sig] = self._signal.signal(sig, self._handler)
        return self

    def uninstall(self) -> None:
        for sig, old in self._old.items():
            self._signal.signal(sig, old)
        self._old = {}

    def _handler(self, signum, frame):
        self.requested = signum
        self.uninstall()
        print(f"\n{self._signal.Signals(signum).name}: stopping after this step and saving a "
              f"checkpoint (send it again to quit at once)", flush=True)

    def _on_step(self) -> bool:
        return self.requested is None


class AtomicCheckpointCallback(BaseCallback):
    """Every ``save_freq`` total timesteps: VecNormalize stats, replay buffer (off-policy)
    and model into ``run_dir/checkpoints/ckpt_<steps>_steps*``.

    Only the newest replay buffer is kept (they are large); all model checkpoints stay.
    """

    def __init__(self, run_dir: Path, save_freq: int):
        super().__init__()
        self.run_dir = Path(run_dir)
        self.save_freq = int(save_freq)
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps - self.num_timesteps % self.save_freq

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.save_freq:
            self._last = self.num_timesteps - self.num_timesteps % self.save_freq
            self.save(self.num_timesteps)
        return True

    def save(self, steps: int) -> Path:
        f = checkpoint_files(self.run_dir, steps)
        save_model_set(self.model, f["model"], f["vecnormalize"], f["replay_buffer"])
        for old in list_checkpoints(self.run_dir):
            rb = checkpoint_files(self.run_dir, old)["replay_buffer"]
            if old != steps and rb.exists():
                rb.unlink()
        return f["model"]


class SaveBestCallback(BaseCallback):
    """``callback_on_new_best`` of :class:`MetricsEvalCallback`: best model + its stats."""

    def __init__(self, run_dir: Path):
        super().__init__()
        self.run_dir = Path(run_dir)

    def _on_step(self) -> bool:
        save_model_set(self.model, self.run_dir / "best_model.zip",
                       self.run_dir / "best_vecnormalize.pkl")
        atomic_write_text(self.run_dir / "best_model.json", json.dumps(
            {"timesteps": int(self.num_timesteps),
             "mean_reward": float(self.parent.best_mean_reward)}, indent=2) + "\n")
        return True


class MetricsEvalCallback(EvalCallback):
    """SB3's EvalCallback on the validation patients, plus

    - ``eval/<metric>`` and ``eval/reward_<term>`` in TensorBoard for every episode metric
      and reward term the env reports;
    - the best mean return restored from ``best_model.json`` on resume (otherwise the first
      evaluation after a resume would replace a better best model);
    - ``evaluations.csv`` (timesteps, mean validation return) written atomically.
    """

    def __init__(self, eval_env, run_dir: Path, **kwargs):
        super().__init__(eval_env, best_model_save_path=None, log_path=None,
                         callback_on_new_best=SaveBestCallback(run_dir), **kwargs)
        self.run_dir = Path(run_dir)
        self._term_sums: dict[str, float] = {}
        best = self.run_dir / "best_model.json"
        if best.is_file():
            self.best_mean_reward = float(json.loads(best.read_text())["mean_reward"])
        hist = self.run_dir / "evaluations.csv"
        self._history = hist.read_text().splitlines()[1:] if hist.is_file() else []

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        info = locals_["info"]
        for k, v in (info.get("reward_terms") or {}).items():
            self._term_sums[k] = self._term_sums.get(k, 0.0) + float(v)
        if locals_["done"]:
            for k, v in self._term_sums.items():
                self.logger.record_mean(f"eval/reward_{k}", v)
            self._term_sums = {}
            for k, v in (info.get("episode_metrics") or {}).items():
                if np.isscalar(v) and np.isfinite(v):
                    self.logger.record_mean(f"eval/{k}", float(v))

    def _on_step(self) -> bool:
        out = super()._on_step()
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self._history.append(f"{self.num_timesteps},{self.last_mean_reward:.6g}")
            atomic_write_text(self.run_dir / "evaluations.csv",
                              "timesteps,mean_return\n" + "\n".join(self._history) + "\n")
        return out
