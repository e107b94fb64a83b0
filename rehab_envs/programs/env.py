"""A therapy program as a Gymnasium env: one episode = one patient's course, one step = one session.

Design and its measured reasons: ``docs/programs.md``. Built over
:class:`~rehab_envs.core.simulation.Simulation` (one compiled call per trial), never
over ``gym.make`` envs per session.

At ``reset`` the env draws a patient seed ``p`` (or takes ``options["patient_seed"]``, as
the base envs do) and the patient's impairment *and* recovery parameters from the base
env's population (``Population.sample_patient(default_rng(p), recovery_rng(p))``: program
patient ``p`` has the impairment of base-env patient ``p``), then runs the **baseline
probe**. One :meth:`ProgramEnv.step` is one session:

1. the session's patient ``recovered_params(base, state, rp)``;
2. ``trials`` practice trials of ``trial_s`` seconds of the base task at the session's help
   level h, each followed by ``trial_update`` from its measured summary (RMS error in pu,
   the patient's voluntary positive work, the robot's assistive positive work, the
   practised fraction);
3. one unassisted **probe** (h = 0: the controller's least help) that measures and does not
   update;
4. the night: ``overnight(state, rp, probe_error)``.

| action (Box(-1, 1, (1,))) | meaning |
|---|---|
| a | help level h ∈ [0, 1] in the controller's more-help direction, every assistance parameter at once: h = (a + 1)/2 (``action_map="linear"``) or ((a + 1)/2)² (``"square"``, for controllers whose effective range is their low end) |
| a, with ``residual`` | a bounded correction δ = scale · a to a baseline (``residual={"help": h0, "scale": s}``: h = clip(h0 + δ, 0, 1); ``residual={"fade": {"a": a, "b": b}, "scale": s}``: h_k = clip(a + (b − a) k/(S − 1) + δ, 0, 1), the clinical fade; ``residual={"law": {"f": f, "c": c}, "scale": s}``: every practice trial run by the greedy-AAN law from the least help, the help applied each period clip(u + δ, 0, 1), u the law's own level). a = 0 *is* that baseline (bitwise: ``tests/test_programs_residual.py``) |

Observation (float32): ``[baseline probe error (pu), progress k/S]`` then, for each of the
last ``history`` sessions, most recent first (zeros before the first session),
:data:`SESSION_FIELDS`:

| field | unit |
|---|---|
| probe_error | pu (cm on metre plants, deg on radian plants) |
| probe_change (this probe − the previous) | pu |
| practice_error (mean RMS error of the practice trials) | pu |
| active_share v = W_v / (W_v + W_a) over the practice | 1 |
| assist_power (robot's assistive positive work per practice second) | W |
| help (the session's mean help level) | 1 |
| safety (fraction of practice steps with a safety event) | 1 |

Reward of session k: ``(e_{k-1} − e_k) / e_0 − safety_weight · safety_k``, e the probe RMS
error, so the return is the final unassisted gain relative to the patient's own baseline
minus the safety terms (``info["reward_terms"]``).

Noise (common random numbers): the program's noise seed is drawn from the env's seeded
generator at reset (or ``options["noise_seed"]``); practice trial j of session k uses the
generator ``default_rng([noise_seed, k, j])``, every probe ``default_rng([noise_seed,
PROBE_WORD])``. A seeded program is bitwise reproducible, and a pickled or deep-copied env
continues identically (the simulation is reset at every trial; the program's state is
plain values).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import gymnasium as gym
import numpy as np

from rehab_envs import registry
from rehab_envs.core.simulation import Simulation
from rehab_envs.envs.spec import EnvSpec, finite_number
from rehab_envs.metrics import BlockSummary, summarise_block
from rehab_envs.patients.params import UNIT_SCALE
from rehab_envs.patients.recovery import (RecoveryState, TrialSummary, active_share,
                                          overnight, recovered_params, recovery_rng,
                                          trial_update)

#: per-session observation fields, in order (module doc)
SESSION_FIELDS = ("probe_error", "probe_change", "practice_error", "active_share",
                  "assist_power", "help", "safety")
#: entropy word of the probes' noise generator (the same in every session)
PROBE_WORD = 0x9B0B
ACTION_MAPS = ("linear", "square")
OBS_LIMIT = 1.0e4
#: a per-period law for the practice trials: (help now, the period's RMS error in the
#: plant's coordinate unit) -> help for the next period, all in [0, 1]
PeriodLaw = Callable[[float, float], float]


@dataclass(frozen=True)
class ProgramSpec:
    """The settings of one program (every field validated by :meth:`checked`).

    ``base_id``: one of the 12 registered base ids (without namespace). ``sessions`` S,
    ``trials`` T practice trials per session, ``trial_s`` seconds of the base task per
    trial (and per probe; at most the task's duration), ``history`` K sessions in the
    observation, ``action_map`` (module doc), ``safety_weight`` of the safety term,
    ``period_s`` the period of a within-session law (:meth:`ProgramEnv.step_with_law`),
    ``env_kwargs`` overrides of the base id's ``AssistEnv`` settings (e.g. ``task_kwargs``),
    merged into its registered defaults as ``gym.make`` kwargs are; ``patient`` (a
    population with recovery parameters; None: the base id's) and ``backend`` are set on
    top of them (separate fields, so ``gym.make(id, patient=...)`` keeps the registered
    ``env_kwargs``). ``residual`` (None: the action is the level) makes the action a
    bounded correction to a baseline, so that a zero action is that baseline (module doc;
    :func:`checked_residual`).
    """

    base_id: str
    sessions: int = 6
    trials: int = 2
    trial_s: float = 5.0
    history: int = 4
    action_map: str = "linear"
    safety_weight: float = 5.0
    period_s: float = 0.1
    env_kwargs: dict = field(default_factory=dict)
    patient: str | None = None
    backend: str = "analytic"
    residual: dict | None = None

    def checked(self) -> "ProgramSpec":
        if self.base_id not in registry.ENVS:
            raise ValueError(f"program base_id {self.base_id!r} unknown; allowed: "
                             f"{sorted(registry.ENVS)}")
        for name, lo in (("sessions", 1), ("trials", 0), ("history", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"program {name} must be an int >= {lo}, got {v!r}")
        finite_number("program trial_s", self.trial_s, gt=0.0)
        finite_number("program safety_weight", self.safety_weight, ge=0.0)
        finite_number("program period_s", self.period_s, gt=0.0)
        if self.action_map not in ACTION_MAPS:
            raise ValueError(f"program action_map must be one of {ACTION_MAPS}, got "
                             f"{self.action_map!r}")
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"program env_kwargs must be a dict, got "
                             f"{type(self.env_kwargs).__name__}")
        checked_residual(self.residual)
        return self


def checked_residual(res: dict | None) -> dict | None:
    """Validate a ``residual`` setting: None, ``{"help": h0, "scale": s}`` (h0 in [0, 1]),
    ``{"fade": {"a": a, "b": b}, "scale": s}`` (the fade's ends in [0, 1]) or ``{"law": {"f": f, "c": c}, "scale": s}`` (the greedy-AAN law's forgetting factor in
    (0, 1] and gain > 0; its tolerance is the base env's); ``scale`` in (0, 1] (help units
    per unit of action)."""
    if res is None:
        return None
    allowed = ("{'help': h0, 'scale': s}, {'fade': {'a': a, 'b': b}, 'scale': s} or "
               "{'law': {'f': f, 'c': c}, 'scale': s}")
    if not isinstance(res, dict) or set(res) not in ({"help", "scale"}, {"fade", "scale"},
                                                     {"law", "scale"}):
        raise ValueError(f"program residual must be None, {allowed}; got {res!r}")
    finite_number("program residual scale", res["scale"], gt=0.0)
    if res["scale"] > 1.0:
        raise ValueError(f"program residual scale must be in (0, 1], got {res['scale']!r}")
    if "help" in res:
        finite_number("program residual help", res["help"], ge=0.0)
        if res["help"] > 1.0:
            raise ValueError(f"program residual help must be in [0, 1], got {res['help']!r}")
    elif "fade" in res:
        fade = res["fade"]
        if not isinstance(fade, dict) or set(fade) != {"a", "b"}:
            raise ValueError(f"program residual fade must be {{'a': a, 'b': b}}, got {fade!r}")
        for k in ("a", "b"):
            finite_number(f"program residual fade {k}", fade[k], ge=0.0)
            if fade[k] > 1.0:
                raise ValueError(f"program residual fade {k} must be in [0, 1], got "
                                 f"{fade[k]!r}")
    else:
        law = res["law"]
        if not isinstance(law, dict) or set(law) != {"f", "c"}:
            raise ValueError(f"program residual law must be {{'f': f, 'c': c}}, got {law!r}")
        finite_number("program residual law f", law["f"], gt=0.0)
        finite_number("program residual law c", law["c"], gt=0.0)
        if law["f"] > 1.0:
            raise ValueError(f"program residual law f must be in (0, 1], got {law['f']!r}")
    return res


class SessionRecord(NamedTuple):
    """What one session measured (pu: patient units of the plant's coordinates)."""

    probe_error_pu: float
    practice_error_pu: float
    active_share: float
    assist_power_w: float
    help: float
    safety: float


class TrialResult(NamedTuple):
    """One trial's measured summary (:meth:`ProgramEnv.run_trial`)."""

    summary: TrialSummary
    n_steps: int
    safety_steps: int
    blown: bool
    mean_help: float


class ProgramEnv(gym.Env):
    """A program of sessions over a base env (module doc); ``ProgramEnv(base_id, **settings)``
    with the fields of :class:`ProgramSpec`, or ``ProgramEnv(spec=ProgramSpec(...))``."""

    metadata = {"render_modes": []}

    def __init__(self, base_id: str | None = None, *, spec: ProgramSpec | None = None,
                 program_id: str | None = None, **settings):
        if spec is None:
            if base_id is None:
                raise ValueError("ProgramEnv needs base_id (one of the 12 base ids) or spec=")
            allowed = [f.name for f in dataclasses.fields(ProgramSpec) if f.name != "base_id"]
            unknown = sorted(set(settings) - set(allowed))
            if unknown:
                raise ValueError(f"ProgramEnv: unknown setting {unknown[0]!r}; allowed: {allowed}")
            spec = ProgramSpec(base_id, **settings)
        elif base_id is not None or settings:
            raise ValueError("ProgramEnv: give spec= or base_id and settings, not both")
        self.program = spec.checked()
        self.program_id = program_id
        kw = {k: v for k, v in registry.ENVS[spec.base_id].items()}
        kw.update(spec.env_kwargs)
        if spec.patient is not None:
            kw["patient"] = spec.patient
        kw["backend"] = spec.backend
        self.env_spec = es = EnvSpec.from_kwargs(**kw, registry_id=spec.base_id)
        self.simulation = Simulation(es.plant, es.controller, es.patient, es.task,
                                     backend=es.backend, dt_s=es.dt_s,
                                     action_period_s=es.action_period_s,
                                     model_params=es.model_params)
        if not hasattr(es.patient, "sample_patient"):
            raise ValueError(f"program patients need a population with recovery parameters "
                             f"(Population.sample_patient); got {es.patient!r}")
        c = es.controller
        self._lo = np.asarray(c.assist_low, float)
        self._span = np.asarray(c.assist_high, float) - self._lo
        self._more = np.asarray(c.assist_more_help, float) > 0
        self._unit = UNIT_SCALE[es.plant.coord_unit]
        self.trial_steps = int(round(min(spec.trial_s, es.task.duration_s) / es.dt_s))
        self.period_steps = max(1, int(round(spec.period_s / es.dt_s)))
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        n_obs = 2 + spec.history * len(SESSION_FIELDS)
        self.observation_space = gym.spaces.Box(-OBS_LIMIT, OBS_LIMIT, (n_obs,), dtype=np.float32)
        self._k = None                       # sessions done (None before the first reset)

    # -- mapping between the action and the help level ---------------------------------------
    def help_from_action(self, action) -> float:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (1,) or not np.isfinite(a).all():
            raise ValueError(f"program action must be one finite value, got {action!r}")
        u = (min(max(float(a[0]), -1.0), 1.0) + 1.0) / 2.0
        return u * u if self.program.action_map == "square" else u

    def action_from_help(self, h: float) -> np.ndarray:
        h = min(max(float(h), 0.0), 1.0)
        u = math.sqrt(h) if self.program.action_map == "square" else h
        return np.array([2.0 * u - 1.0], dtype=np.float32)

    def assist_for_help(self, h: float) -> np.ndarray:
        """Physical assistance of help level h (all parameters in their more-help direction)."""
        alpha = np.where(self._more, h, 1.0 - h)
        return self._lo + alpha * self._span

    # -- the program's (hidden) patient, for the oracle and tests ---------------------------
    @property
    def patient_seed(self) -> int:
        return self._pseed

    @property
    def recovery_state(self) -> RecoveryState:
        """The hidden learning state (never in the observation)."""
        return self._state

    @property
    def recovery_params(self):
        """The patient's hidden :class:`RecoveryParams` (for the oracle; never observed)."""
        return self._rp

    @property
    def base_patient(self):
        """The patient's baseline :class:`PatientParams` (hidden; for the oracle)."""
        return self._base

    @property
    def sessions_done(self) -> int:
        return self._k

    @property
    def records(self) -> tuple[SessionRecord, ...]:
        """The measured sessions so far (what the observation stacks)."""
        return tuple(self._records)

    @property
    def baseline_probe_pu(self) -> float:
        return self._e0

    @property
    def probes_pu(self) -> tuple[float, ...]:
        """The baseline probe and every session's probe (pu)."""
        return (self._e0,) + tuple(r.probe_error_pu for r in self._records)

    # -- gym API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict (keys 'patient_seed', 'noise_seed') "
                             f"or None, got {type(options).__name__}")
        options = dict(options or {})
        unknown = sorted(set(options) - {"patient_seed", "noise_seed"})
        if unknown:
            raise ValueError(f"reset options: unknown {unknown}; allowed: "
                             f"['noise_seed', 'patient_seed']")
        pseed = self._seed_option(options, "patient_seed", 2 ** 31)
        self._noise_seed = self._seed_option(options, "noise_seed", 2 ** 63)
        self._pseed = pseed
        self._base, self._rp = self.env_spec.patient.sample_patient(
            np.random.default_rng(pseed), recovery_rng(pseed))
        self._state = RecoveryState.initial()
        self._records: list[SessionRecord] = []
        self._k = 0
        self._done = False
        self._e0, _ = self._probe()
        if not self._e0 > 0:
            raise RuntimeError(f"patient {pseed}: the baseline probe measured no error "
                               f"({self._e0}); the program's reward is relative to it")
        return self._obs(), {"patient_seed": pseed, "baseline_probe_pu": self._e0}

    def _seed_option(self, options: dict, key: str, high: int) -> int:
        v = options.get(key)
        if v is None:
            return int(self.np_random.integers(0, high))
        if isinstance(v, (bool, np.bool_)) or not (isinstance(v, (int, np.integer)) and v >= 0):
            raise ValueError(f"reset option {key} must be a non-negative int, got {v!r}")
        return int(v)

    def step(self, action):
        res = self.program.residual
        if res is None:
            return self._session(self.help_from_action(action), None)
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (1,) or not np.isfinite(a).all():
            raise ValueError(f"program action must be one finite value, got {action!r}")
        delta = float(res["scale"]) * min(max(float(a[0]), -1.0), 1.0)
        if "help" in res:
            return self._session(min(max(float(res["help"]) + delta, 0.0), 1.0), None)
        if "fade" in res:   # the clinical fade's level (baselines.LinearFade) + delta
            fa, fb, n = float(res["fade"]["a"]), float(res["fade"]["b"]), self.program.sessions
            h0 = fa if n == 1 else fa + (fb - fa) * self._k / (n - 1)
            return self._session(min(max(h0 + delta, 0.0), 1.0), None)
        return self._session(min(max(delta, 0.0), 1.0), self._offset_law(delta))

    def step_help(self, h: float):
        """One session at help level ``h`` in [0, 1] whatever the action mode (the
        schedule baselines and the oracle use it)."""
        h = float(h)
        if not (math.isfinite(h) and 0.0 <= h <= 1.0):
            raise ValueError(f"help level must be in [0, 1], got {h!r}")
        return self._session(h, None)

    def _offset_law(self, delta: float):
        """A factory of the residual's per-trial law: the greedy-AAN level u (from 0 each
        trial) plus ``delta``, clipped; with delta = 0 it is the law itself."""
        from rehab_envs.baselines import adapt_assistance   # lazy: the env layer stays light
        tol = self.env_spec.error_tolerance
        f, c = float(self.program.residual["law"]["f"]), float(self.program.residual["law"]["c"])

        def factory():
            u = [0.0]

            def law(h, e):
                u[0] = float(adapt_assistance(u[0], e, tol, f, c))
                return u[0] + delta
            return law
        return factory

    def step_with_law(self, law: PeriodLaw, start_help: float = 0.0):
        """One session whose practice trials are run by ``law`` period by period
        (``period_s``), each trial starting from ``start_help``; the probe is as in
        :meth:`step`. Returns what ``step`` returns. The greedy-AAN baseline runs the
        within-episode adaptive law this way; a learned policy's action stays the level."""
        if not callable(law):
            raise TypeError(f"law must be callable (help, rms_error) -> help, got {law!r}")
        return self._session(float(start_help), lambda: law)

    # -- one session -------------------------------------------------------------------------
    def _patient_dict(self) -> dict:
        return recovered_params(self._base, self._state, self._rp).as_dict()

    def run_trial(self, help_level: float, noise, law: PeriodLaw | None = None,
                  patient: dict | None = None) -> TrialResult:
        """One trial of the base task at ``help_level`` (or run by ``law`` from it) for the
        session's patient (``patient``: a parameter dict, default the current one); noise a
        generator. Changes no program state."""
        sim, es = self.simulation, self.env_spec
        h = min(max(float(help_level), 0.0), 1.0)
        assist = self.assist_for_help(h)
        sim.reset(self._pseed, assist=assist,
                  patient_params=self._patient_dict() if patient is None else patient)
        n_total = self.trial_steps
        if law is None:
            parts = [(summarise_block(sim.run(n_total, assist, noise), es.plant, es.controller,
                                      es.patient, es.error_tolerance), h)]
        else:
            parts, done = [], 0
            while done < n_total:
                n = min(self.period_steps, n_total - done)
                s = summarise_block(sim.run(n, assist, noise), es.plant, es.controller,
                                    es.patient, es.error_tolerance)
                parts.append((s, h))
                done += n
                if s.blown or s.n_steps < n or done >= n_total:
                    break
                h = float(law(h, s.stats["rms_error"]))
                if not (math.isfinite(h)):
                    raise ValueError(f"the period law returned a non-finite help level {h!r}")
                h = min(max(h, 0.0), 1.0)
                assist = self.assist_for_help(h)
        return self._trial_result(parts, n_total)

    def _trial_result(self, parts: list[tuple[BlockSummary, float]], n_total: int) -> TrialResult:
        dt = self.env_spec.dt_s
        n = sum(s.n_steps for s, _ in parts)
        k = max(n, 1)
        sq = sum(s.stats["rms_error"] ** 2 * s.n_steps for s, _ in parts)
        wv = sum(max(s.stats["patient_pos_power"], 0.0) * s.n_steps for s, _ in parts) * dt
        wa = sum(max(s.stats["robot_assist_pos_power"], 0.0) * s.n_steps for s, _ in parts) * dt
        rms_pu = math.sqrt(sq / k) / self._unit
        blown = any(s.blown for s, _ in parts)
        if not math.isfinite(rms_pu):
            rms_pu = 0.0
        summary = TrialSummary(rms_pu, wv if math.isfinite(wv) else 0.0,
                               wa if math.isfinite(wa) else 0.0, min(n / n_total, 1.0))
        return TrialResult(summary, n, sum(s.safety_events for s, _ in parts), blown,
                           sum(h * s.n_steps for s, h in parts) / k)

    def _probe(self) -> tuple[float, bool]:
        """The session's unassisted probe: its RMS error (pu) and whether it blew up."""
        noise = np.random.default_rng([self._noise_seed, PROBE_WORD])
        r = self.run_trial(0.0, noise)
        return r.summary.rms_error_pu, r.blown or r.n_steps < self.trial_steps

    def _session(self, h: float, law_factory: Callable[[], PeriodLaw] | None):
        if self._k is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the program is over: call reset() before step()")
        spec, k = self.program, self._k
        patient = self._patient_dict()
        state = self._state
        errs, wv, wa, steps, safety, helps, blown = [], 0.0, 0.0, 0, 0, [], False
        for j in range(spec.trials):
            law = law_factory() if law_factory is not None else None
            r = self.run_trial(h, np.random.default_rng([self._noise_seed, k, j]), law, patient)
            state = trial_update(state, r.summary, self._rp)
            errs.append(r.summary.rms_error_pu)
            wv += float(r.summary.voluntary_work_j)
            wa += float(r.summary.assist_work_j)
            steps += r.n_steps
            safety += r.safety_steps
            helps.append(r.mean_help)
            blown |= r.blown
        self._state = state
        e, probe_blown = self._probe()
        self._state = overnight(self._state, self._rp, e)
        prev = self.probes_pu[-1]
        practice_s = steps * self.env_spec.dt_s
        v, _ = active_share(TrialSummary(0.0, wv, wa))
        rec = SessionRecord(e, float(np.mean(errs)) if errs else 0.0, float(v),
                            wa / practice_s if practice_s > 0 else 0.0,
                            float(np.mean(helps)) if helps else h,
                            safety / steps if steps else 0.0)
        self._records.append(rec)
        self._k = k + 1
        terms = {"recovery": (prev - e) / self._e0,
                 "safety": -spec.safety_weight * (rec.safety + float(probe_blown))}
        reward = float(sum(terms.values()))
        terminated = bool(blown or probe_blown)
        truncated = bool(not terminated and self._k >= spec.sessions)
        info = {"reward_terms": terms, "session": self._k, "probe_error_pu": e,
                "help": rec.help, "practice_error_pu": rec.practice_error_pu,
                "active_share": rec.active_share}
        if terminated or truncated:
            self._done = True
            info["program_metrics"] = self.program_metrics()
            if terminated:
                info["termination"] = "numerical blow-up in a trial"
        return self._obs(), reward, terminated, truncated, info

    def program_metrics(self) -> dict:
        """The course so far: probes (pu), final gain (e_0 − e_S)/e_0, mean help."""
        probes = self.probes_pu
        return {"probes_pu": probes, "gain": (probes[0] - probes[-1]) / probes[0],
                "mean_help": float(np.mean([r.help for r in self._records]))
                if self._records else 0.0,
                "sessions": len(self._records)}

    def _obs(self) -> np.ndarray:
        spec = self.program
        out = np.zeros(self.observation_space.shape, dtype=np.float64)
        out[0] = self._e0
        out[1] = self._k / spec.sessions
        probes = self.probes_pu
        nf = len(SESSION_FIELDS)
        for i in range(min(spec.history, len(self._records))):
            idx = len(self._records) - 1 - i
            r = self._records[idx]
            out[2 + i * nf:2 + (i + 1) * nf] = (
                r.probe_error_pu, r.probe_error_pu - probes[idx], r.practice_error_pu,
                r.active_share, r.assist_power_w, r.help, r.safety)
        out = np.where(np.isfinite(out), out, 0.0)
        return np.clip(out, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    def observation_fields(self) -> list[tuple[str, int, str]]:
        """(name, size, unit) of the observation's blocks, in order."""
        units = {"probe_error": "pu", "probe_change": "pu", "practice_error": "pu",
                 "active_share": "1", "assist_power": "W", "help": "1", "safety": "1"}
        out = [("baseline_probe_error", 1, "pu"), ("progress", 1, "1")]
        for i in range(self.program.history):
            out += [(f"{f}_{i}", 1, units[f]) for f in SESSION_FIELDS]
        return out
