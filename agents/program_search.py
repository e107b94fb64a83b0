"""ARS for program envs: a linear policy on a few normalised session summaries, fitted by
augmented random search with common random numbers (``train.algo: ars``).

Why this learner (measured, ``docs/programs.md``): on the program envs the reward is a
few thousandths of return under a patient-to-patient spread of ~0.1, the oracle's headroom
is a function of a few observed summaries (the baseline probe e_0 first), and only
*paired* comparisons (the same patients and noise) resolve it. PPO with 8 unpaired
programs per update stayed at greedy AAN (0.20 of the gap at 300 programs, no better at
600). Random search over a linear policy (Mania, Guy & Recht 2018, "Simple random search
of static linear policies is competitive for reinforcement learning", NeurIPS; Algorithm
1, V1-t: top-b directions, the step divided by the std of the returns used) scores every
candidate of an update on **the same** training patients and noise seeds, so the
difference r(θ + νδ) − r(θ − νδ) is a paired one: the patient spread cancels and what
is left is the policy's effect. The set rotates between updates. sb3-contrib's ``ARS``
scores candidates on successive env resets (different patients per candidate), which is
the unpaired estimate this learner exists to avoid; hence this ~300-line numpy version.

The policy (:class:`LinearProgramPolicy`): a = clip(θ · φ(obs), −1, 1), φ a few named
features of the program observation (:data:`FEATURES`, fixed transforms so that each is
O(1) and a save holds everything the policy needs; no running statistics). It reads only
the observation (never the hidden recovery state). θ = 0 at the start, so in a residual
program mode (``env.kwargs.residual``) the untrained policy *is* the baseline the
residual corrects, bitwise.

One update j (``ars`` section of the config):

1. ``default_rng([train.seed, j, PLAN_WORD])`` draws N directions δ_i ~ N(0, I), M
   patients (without replacement) of the first ``train.train_patients`` of the ``train``
   cohort and M noise seeds: the update's plan (:func:`update_plan`);
2. each of the 2N candidates θ ± ν δ_i runs the M programs of the plan; r±_i its mean
   return;
3. the b directions with the largest max(r+_i, r−_i) step θ += α / (b σ_R) Σ (r+_i −
   r−_i) δ_i, σ_R the std of those 2b returns (no step when σ_R = 0: every candidate
   returned the same).

Everything random comes from keys (seed, update index), so a run resumed from a
checkpoint continues exactly as the uninterrupted run would have (tested). Validation:
the current θ on the first ``train.eval_episodes`` patients of the ``val`` cohort (noise
seed = patient seed, as the evaluation runs held-out patients) at the start
(``train.eval_at_start``), at the first update at or after every multiple of
``train.eval_freq`` timesteps and at the end; the best mean is ``best_model.zip``.
Timesteps are sessions (env steps) of the training programs (validation not counted).

Run directory (``train.py``): ``config.yaml``, ``command.txt``, ``run.lock``,
``checkpoints/ckpt_<steps>_steps.zip`` (+ manifest ``.json``: weights, update index,
timesteps, the best so far), ``evaluations.csv``, ``updates.csv`` (per update: the
candidates' returns, σ_R, the step's size, θ), ``best_model.zip``/``.json``,
``final_model.zip``/``.json``, ``train_summary.json``. A model zip holds one member,
``data`` (JSON: ``num_timesteps``, the features, θ). No VecNormalize file: the features
are normalised by fixed transforms.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .program_policy import FEATURE_NAMES, FEATURES, LinearProgramPolicy  # noqa: F401

#: entropy word of an update's plan (directions, patients, noise seeds)
PLAN_WORD = 0xA125


def program_return(env, policy: LinearProgramPolicy, weights, patient_seed: int,
                   noise_seed: int) -> tuple[float, int]:
    """(return, sessions) of one program of ``policy`` with ``weights`` on the unwrapped
    program env, patient and noise seeds given (as ``baselines.run_course`` runs one)."""
    obs, _ = env.reset(seed=0, options={"patient_seed": int(patient_seed),
                                        "noise_seed": int(noise_seed)})
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(policy.action(obs, weights))
        total += float(r)
        n += 1
        if term or trunc:
            return total, n


# ------------------------------------------------------------------------------ ARS
@dataclass(frozen=True)
class UpdatePlan:
    """What update j's candidates share (common random numbers) and its directions."""

    index: int
    directions: np.ndarray
    patients: tuple[int, ...]
    noises: tuple[int, ...]


def update_plan(seed: int, index: int, pool: Sequence[int], n_directions: int,
                n_patients: int, n_weights: int) -> UpdatePlan:
    """Update ``index``'s plan from ``default_rng([seed, index, PLAN_WORD])``: directions
    N(0, I), ``n_patients`` of ``pool`` without replacement and their noise seeds."""
    if n_patients > len(pool):
        raise ValueError(f"ars.patients_per_update ({n_patients}) must be <= "
                         f"train.train_patients ({len(pool)})")
    rng = np.random.default_rng([int(seed), int(index), PLAN_WORD])
    d = rng.standard_normal((n_directions, n_weights))
    idx = rng.choice(len(pool), size=n_patients, replace=False)
    noises = rng.integers(0, 2 ** 62, size=n_patients)
    return UpdatePlan(int(index), d, tuple(int(pool[i]) for i in idx),
                      tuple(int(x) for x in noises))


@dataclass
class ARSState:
    """Everything a checkpoint holds: θ, updates done, timesteps (training sessions),
    programs run, the best validation so far."""

    weights: np.ndarray
    updates: int = 0
    timesteps: int = 0
    programs: int = 0
    best_return: float = -math.inf
    best_timesteps: int | None = None

    def to_dict(self) -> dict:
        return {"weights": [float(x) for x in self.weights], "updates": self.updates,
                "timesteps": self.timesteps, "programs": self.programs,
                "best_return": None if not math.isfinite(self.best_return)
                else self.best_return, "best_timesteps": self.best_timesteps}

    @classmethod
    def from_dict(cls, d: dict) -> "ARSState":
        b = d.get("best_return")
        return cls(np.asarray(d["weights"], dtype=float), int(d["updates"]),
                   int(d["timesteps"]), int(d["programs"]),
                   -math.inf if b is None else float(b), d.get("best_timesteps"))


class ARS:
    """The learner (module doc): ``step(state)`` runs one update and returns the new
    state and the update's record."""

    def __init__(self, env, section, seed: int, pool: Sequence[int]):
        self.env = getattr(env, "unwrapped", env)
        self.a = section
        self.seed = int(seed)
        self.pool = [int(p) for p in pool]
        self.policy = LinearProgramPolicy(tuple(section.features))
        self.calls: list[tuple[int, int]] = []   # (patient, noise) of the last update, in order

    def score(self, weights, patients, noises) -> tuple[float, int]:
        """Mean return of ``weights`` over the plan's programs, and the sessions run."""
        rs, n = [], 0
        for p, z in zip(patients, noises):
            self.calls.append((p, z))
            r, k = program_return(self.env, self.policy, weights, p, z)
            rs.append(r)
            n += k
        return float(np.mean(rs)), n

    def plan(self, index: int) -> UpdatePlan:
        return update_plan(self.seed, index, self.pool, self.a.n_directions,
                           self.a.patients_per_update, len(self.policy.features))

    def step(self, state: ARSState) -> tuple[ARSState, dict]:
        a, plan = self.a, self.plan(state.updates)
        self.calls = []
        theta = state.weights
        plus, minus, sessions = [], [], 0
        for d in plan.directions:
            rp, n1 = self.score(theta + a.exploration_std * d, plan.patients, plan.noises)
            rm, n2 = self.score(theta - a.exploration_std * d, plan.patients, plan.noises)
            plus.append(rp)
            minus.append(rm)
            sessions += n1 + n2
        plus, minus = np.array(plus), np.array(minus)
        top = np.argsort(-np.maximum(plus, minus), kind="stable")[:a.top_directions]
        sigma = float(np.std(np.concatenate([plus[top], minus[top]])))
        if sigma > 0:
            step = a.step_size / (len(top) * sigma) * ((plus[top] - minus[top]) @
                                                       plan.directions[top])
        else:
            step = np.zeros_like(theta)
        new = ARSState(theta + step, state.updates + 1, state.timesteps + sessions,
                       state.programs + 2 * len(plan.directions) * len(plan.patients),
                       state.best_return, state.best_timesteps)
        rec = {"update": plan.index, "timesteps": new.timesteps, "r_plus": plus.tolist(),
               "r_minus": minus.tolist(), "sigma_r": sigma,
               "step_norm": float(np.linalg.norm(step)), "weights": new.weights.tolist(),
               "patients": list(plan.patients)}
        return new, rec


def validation_return(env, policy: LinearProgramPolicy, weights, seeds) -> float:
    """Mean return on the validation patients (noise seed = patient seed)."""
    env = getattr(env, "unwrapped", env)
    return float(np.mean([program_return(env, policy, weights, p, p)[0] for p in seeds]))


# ----------------------------------------------------------------------- saved models
def model_bytes(policy: LinearProgramPolicy, weights, timesteps: int, extra: dict) -> bytes:
    """A model zip: one member ``data`` (JSON), ``num_timesteps`` as SB3's zips have it
    (:func:`agents.factory.saved_timesteps` reads it)."""
    data = {"algo": "ars", "num_timesteps": int(timesteps),
            **LinearProgramPolicy(policy.features, weights).to_dict(), **extra}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        info = zipfile.ZipInfo("data", date_time=(2000, 1, 1, 0, 0, 0))
        z.writestr(info, json.dumps(data, indent=1))
    return buf.getvalue()


def save_model(path: Path, policy, weights, timesteps: int, extra: dict | None = None) -> None:
    """The zip, then its manifest (``.json``: timesteps, digest) written last, whole or
    not at all (the layout :func:`agents.callbacks.check_model_set` checks)."""
    from rehab_envs.io import atomic_write_set
    path = Path(path)
    b = model_bytes(policy, weights, timesteps, extra or {})
    man = {"timesteps": int(timesteps), **(extra or {}),
           "files": {path.name: {"bytes": len(b), "sha256": hashlib.sha256(b).hexdigest()}}}
    atomic_write_set([(path, b),
                      (path.with_suffix(".json"), (json.dumps(man, indent=2) + "\n").encode())])


def read_model(path: Path) -> dict:
    """The ``data`` of a saved model (``ValueError`` naming the file if it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} not found")
    try:
        with zipfile.ZipFile(path) as z:
            d = json.loads(z.read("data"))
        if d.get("algo") != "ars":
            raise ValueError(f"it is not an ARS model (algo {d.get('algo')!r})")
        LinearProgramPolicy.from_dict(d)
        return d
    except Exception as e:
        raise ValueError(f"{path}: cannot load as an ARS model (wrong algorithm, or a "
                         f"corrupt file): {e}") from None


def load_policy(run_dir: Path, cfg, env, which: str | None = None):
    """``(policy, model path)`` of an ARS run: ``best`` if present (or asked for), else
    ``final`` (``ValueError`` naming what is missing or does not match the config)."""
    from .factory import MODEL_FILES
    run_dir = Path(run_dir)
    order = [which] if which else ["best", "final"]
    for kind in order:
        if kind not in MODEL_FILES:
            raise ValueError(f"unknown model kind {kind!r}; allowed: {sorted(MODEL_FILES)}")
        path = run_dir / MODEL_FILES[kind][0]
        if path.is_file():
            break
    else:
        raise ValueError(f"{run_dir}: no trained model found (looked for "
                         f"{', '.join(MODEL_FILES[k][0] for k in order)}); train with "
                         f"`python train.py --out {run_dir}` or resume with "
                         f"`python train.py --resume {run_dir}`")
    d = read_model(path)
    if list(d["features"]) != list(cfg.ars.features):
        raise ValueError(f"{path}: the model's features {d['features']} are not the "
                         f"config's ars.features {list(cfg.ars.features)}")
    pol = LinearProgramPolicy.from_dict(d)
    pol.name = f"learned (ARS, {kind} model, {d['num_timesteps']} sessions)"
    return pol, path


# ---------------------------------------------------------------------- the training run
def _ckpt_path(run_dir: Path, steps: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"ckpt_{steps}_steps.zip"


def checkpoints(run_dir: Path) -> list[int]:
    """Timesteps of the checkpoints whose manifest exists (ascending)."""
    import re
    d = Path(run_dir) / "checkpoints"
    if not d.is_dir():
        return []
    out = []
    for p in d.glob("ckpt_*_steps.zip"):
        m = re.match(r"^ckpt_(\d+)_steps\.zip$", p.name)
        if m and p.with_suffix(".json").is_file():
            out.append(int(m.group(1)))
    return sorted(out)


def _read_state(run_dir: Path) -> ARSState | None:
    """The newest intact checkpoint's state (a damaged one is said and set aside)."""
    from .callbacks import check_model_set
    for steps in reversed(checkpoints(run_dir)):
        p = _ckpt_path(run_dir, steps)
        why = check_model_set(p, p.with_name("none.pkl"))
        try:
            if why:
                raise ValueError(why)
            d = read_model(p)
            st = ARSState.from_dict(d["state"])
        except (ValueError, KeyError, TypeError) as e:
            p.rename(p.with_name(p.name + ".corrupt"))
            print(f"warning: {p.name} cannot be read ({e}); set aside as {p.name}.corrupt, "
                  f"falling back to the next older checkpoint", file=sys.stderr)
            continue
        print(f"resuming from {p} ({st.timesteps} timesteps, {st.updates} updates)")
        return st
    return None


def _append_csv(path: Path, header: str, row: str) -> None:
    from rehab_envs.io import atomic_write_text
    old = path.read_text() if path.is_file() else header + "\n"
    atomic_write_text(path, old + row + "\n")


def train_run(cfg, run_dir: Path, resume: bool = False, prog: str = "rehab-train",
              log: Callable[[str], None] | None = None) -> int:
    """Train (or, ``resume``, continue) an ARS run into ``run_dir`` (module doc); the
    exit status (0, or 130/143 when stopped by a signal after saving a checkpoint)."""
    from . import factory, locks
    from .callbacks import StopOnSignal, discard_after
    from .train import selection_margin

    log = log or (lambda s: print(s, flush=True))
    locks.hold(run_dir)
    t, a = cfg.train, cfg.ars
    env = factory.make_env(cfg).unwrapped
    pool = factory.patient_seeds("train", t.train_patients)
    val = factory.patient_seeds("val", t.eval_episodes)
    ars = ARS(env, a, t.seed, pool)
    pol = ars.policy
    state = _read_state(run_dir) if resume else None
    if resume and state is None:
        print(f"note: {run_dir} has no intact checkpoint: starting the run afresh from its "
              f"config.yaml", file=sys.stderr)
    for note in discard_after(run_dir, state.timesteps if state else 0) if resume else ():
        print(f"note: {note} (they belong to the interrupted trajectory)", file=sys.stderr)
    if state is None:
        state = ARSState(np.zeros(len(pol.features)))
        for name in ("evaluations.csv", "updates.csv"):
            (Path(run_dir) / name).unlink(missing_ok=True)
    margin = selection_margin(cfg)
    summary_p = Path(run_dir) / "train_summary.json"
    try:
        prev = json.loads(summary_p.read_text()) if resume and summary_p.is_file() else {}
    except ValueError:
        prev = {}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    prev_wall, prev_cpu = float(prev.get("wall_time_s", 0.0)), float(prev.get("cpu_time_s", 0.0))

    def evaluate(st: ARSState) -> None:
        r = validation_return(env, pol, st.weights, val)
        _append_csv(Path(run_dir) / "evaluations.csv", "timesteps,mean_return,updates",
                    f"{st.timesteps},{r!r},{st.updates}")
        if st.best_timesteps is None:
            better = True
        elif st.best_timesteps == 0:   # the untrained policy (the residual's baseline)
            better = r > st.best_return + margin
        else:
            better = r > st.best_return
        if better:
            st.best_return, st.best_timesteps = r, st.timesteps
            save_model(Path(run_dir) / "best_model.zip", pol, st.weights, st.timesteps,
                       {"mean_return": r, "validation_patients": len(val)})
        log(f"  validation at {st.timesteps} sessions ({st.updates} updates): mean return "
            f"{r:.5f} on {len(val)} patients; best {st.best_return:.5f} at "
            f"{st.best_timesteps}; θ = {np.round(st.weights, 4).tolist()}")

    def checkpoint(st: ARSState) -> None:
        (Path(run_dir) / "checkpoints").mkdir(exist_ok=True)
        save_model(_ckpt_path(run_dir, st.timesteps), pol, st.weights, st.timesteps,
                   {"state": st.to_dict()})

    log(f"run directory: {run_dir}\nARS on {cfg.env.id}, {state.timesteps} -> {t.timesteps} "
        f"sessions, seed {t.seed}: {a.n_directions} directions x 2 x "
        f"{a.patients_per_update} patients per update, features {list(a.features)}")
    if state.updates == 0 and t.eval_at_start and not (Path(run_dir) / "evaluations.csv").is_file():
        evaluate(state)
    stop = StopOnSignal().install()
    try:
        while state.timesteps < t.timesteps:
            if stop.requested is not None:
                checkpoint(state)
                _write_summary(summary_p, cfg, state, prev_wall + time.perf_counter() - wall0,
                               prev_cpu + time.process_time() - cpu0, "interrupted")
                print(f"\ninterrupted at {state.timesteps} timesteps; checkpoint saved. "
                      f"Continue with: {prog} --resume {run_dir}", file=sys.stderr)
                return 128 + int(stop.requested)
            before = state.timesteps
            state, rec = ars.step(state)
            _append_csv(Path(run_dir) / "updates.csv",
                        "update,timesteps,sigma_r,step_norm,r_plus,r_minus,weights",
                        f"{rec['update']},{rec['timesteps']},{rec['sigma_r']!r},"
                        f"{rec['step_norm']!r},\"{rec['r_plus']}\",\"{rec['r_minus']}\","
                        f"\"{rec['weights']}\"")
            log(f"update {rec['update']}: {state.timesteps} sessions, σ_R {rec['sigma_r']:.5f}, "
                f"|step| {rec['step_norm']:.4f}, best candidate "
                f"{max(max(rec['r_plus']), max(rec['r_minus'])):.5f}")
            done = state.timesteps >= t.timesteps
            if done or state.timesteps // t.eval_freq > before // t.eval_freq:
                evaluate(state)
            if done or state.updates == 1 or \
                    state.timesteps // t.checkpoint_freq > before // t.checkpoint_freq:
                checkpoint(state)
    finally:
        stop.uninstall()
    if state.best_timesteps is None:   # eval_freq above the budget and no start evaluation
        evaluate(state)
    save_model(Path(run_dir) / "final_model.zip", pol, state.weights, state.timesteps,
               {"updates": state.updates})
    wall, cpu = prev_wall + time.perf_counter() - wall0, prev_cpu + time.process_time() - cpu0
    _write_summary(summary_p, cfg, state, wall, cpu, "finished")
    log(f"trained {state.updates} updates, {state.programs} programs, {state.timesteps} "
        f"sessions in {wall:.1f} s wall, {cpu:.1f} CPU s; best validation return "
        f"{state.best_return:.5f} at {state.best_timesteps} sessions; final θ = "
        f"{np.round(state.weights, 4).tolist()}")
    return 0


def _write_summary(path: Path, cfg, st: ARSState, wall: float, cpu: float, status: str):
    from rehab_envs.io import atomic_write_text
    atomic_write_text(path, json.dumps(
        {"algo": "ars", "env": cfg.env.id, "timesteps": st.timesteps, "updates": st.updates,
         "programs": st.programs, "wall_time_s": round(wall, 2), "cpu_time_s": round(cpu, 2),
         "best_validation_return": None if not math.isfinite(st.best_return)
         else st.best_return, "best_timesteps": st.best_timesteps, "status": status},
        indent=2) + "\n")
