"""Baselines of the program envs and the oracle (``docs/programs.md`` §6).

Every policy here is a :class:`ProgramPolicy`: ``reset()`` at a program's start, then
``session(env, obs)`` runs one session on the (unwrapped) :class:`ProgramEnv` and returns
what ``env.step`` returns. All are scored on the same patients and noise (paired): patient
``p`` of a cohort runs with ``options={"patient_seed": p, "noise_seed": p}``
(:func:`run_course`); the oracle's own search uses other noise seeds
(:data:`SEARCH_NOISE_OFFSET` + p): it knows the patient, not the evaluation's noise.

- :class:`ConstantHelp` (h every session); best constant by :func:`search` on training
  patients over a level grid.
- :class:`LinearFade` (the clinical fading schedule, h_k = a + (b − a) k/(S − 1); fading:
  b = 0), its start searched on training patients.
- :class:`ProbeLaw`: the forgetting-factor law applied session to session on the probe
  error, h_{k+1} = clip(f h_k + c (e_k − tol)/tol, 0, 1)
  (:func:`rehab_envs.baselines.adapt_assistance`), (f, c, tol) searched.
- :class:`GreedyAAN`: the within-episode adaptive law in every practice trial, period by
  period on the period's RMS error against the base env's tolerance, from the least help
  (:meth:`ProgramEnv.step_with_law`), (f, c) searched.
- :func:`oracle_schedule`: knows the patient (it runs the patient's own program on a copy of
  the simulation, i.e. with his hidden impairment and recovery parameters) and picks, per
  patient, the best schedule of a family (:func:`oracle_family`: the constant levels of the
  grid and the linear fades from each level to 0) on its search noise; the chosen schedule
  is then evaluated like every policy. Cost: ``len(family) + 1`` programs per patient.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from rehab_envs.baselines import adapt_assistance
from rehab_envs.programs.env import ProgramEnv

#: the oracle's search noise seed of patient p is SEARCH_NOISE_OFFSET + p (never an
#: evaluation seed: evaluation noise seeds are the patient seeds, < 2**62)
SEARCH_NOISE_OFFSET = 2 ** 62


class ProgramPolicy(Protocol):
    name: str

    def reset(self) -> None: ...

    def session(self, env: ProgramEnv, obs: np.ndarray): ...


class SchedulePolicy:
    """A help level per session from a rule ``level(env) -> h`` (``env.sessions_done`` is k)."""

    name = "schedule"

    def reset(self) -> None:
        pass

    def level(self, env: ProgramEnv) -> float:
        raise NotImplementedError

    def session(self, env: ProgramEnv, obs):
        # step_help: the level itself, whatever the env's action mode (residual or not)
        return env.step_help(self.level(env))


@dataclass
class ConstantHelp(SchedulePolicy):
    h: float

    @property
    def name(self) -> str:
        return f"constant h={self.h:g}"

    def level(self, env):
        return self.h


@dataclass
class LinearFade(SchedulePolicy):
    """h_k = a + (b − a) k / (S − 1), k = 0 … S − 1 (a alone if S = 1)."""

    a: float
    b: float = 0.0

    @property
    def name(self) -> str:
        return f"fade {self.a:g}->{self.b:g}"

    def level(self, env):
        s = env.program.sessions
        k = env.sessions_done
        return self.a if s == 1 else self.a + (self.b - self.a) * k / (s - 1)


@dataclass
class Schedule(SchedulePolicy):
    """An explicit list of help levels, one per session (the oracle's choice)."""

    levels: tuple[float, ...]
    label: str = "schedule"

    @property
    def name(self) -> str:
        return self.label

    def level(self, env):
        return self.levels[min(env.sessions_done, len(self.levels) - 1)]


@dataclass
class ProbeLaw(SchedulePolicy):
    """The forgetting-factor law session to session on the probe error (pu)."""

    f: float
    c: float
    tol_pu: float
    h0: float = 0.2

    @property
    def name(self) -> str:
        return f"probe law f={self.f:g} c={self.c:g} tol={self.tol_pu:g}"

    def level(self, env):
        recs = env.records
        if not recs:
            self._h = self.h0
        else:
            self._h = float(adapt_assistance(self._h, recs[-1].probe_error_pu, self.tol_pu,
                                             self.f, self.c))
        return self._h


@dataclass
class GreedyAAN:
    """The within-episode adaptive law in every practice trial (from the least help)."""

    f: float
    c: float

    @property
    def name(self) -> str:
        return f"greedy AAN f={self.f:g} c={self.c:g}"

    def reset(self) -> None:
        pass

    def session(self, env: ProgramEnv, obs):
        tol = env.env_spec.error_tolerance
        f, c = self.f, self.c
        return env.step_with_law(lambda h, e: float(adapt_assistance(h, e, tol, f, c)), 0.0)


@dataclass(frozen=True)
class Course:
    """One program run: the probes (pu), the rewards and the session help levels."""

    patient_seed: int
    probes_pu: tuple[float, ...]
    rewards: tuple[float, ...]
    helps: tuple[float, ...]

    @property
    def ret(self) -> float:
        return float(sum(self.rewards))

    @property
    def gain(self) -> float:
        return (self.probes_pu[0] - self.probes_pu[-1]) / self.probes_pu[0]


def run_course(env: ProgramEnv, policy, patient_seed: int, noise_seed: int | None = None) -> Course:
    """One program of ``policy`` for patient ``patient_seed`` (noise seed: the patient seed
    unless given), on the unwrapped env."""
    env = getattr(env, "unwrapped", env)
    ns = int(patient_seed) if noise_seed is None else int(noise_seed)
    obs, _ = env.reset(seed=0, options={"patient_seed": int(patient_seed), "noise_seed": ns})
    policy.reset()
    rewards, helps = [], []
    while True:
        obs, r, term, trunc, info = policy.session(env, obs)
        rewards.append(float(r))
        helps.append(float(info["help"]))
        if term or trunc:
            break
    return Course(int(patient_seed), env.probes_pu, tuple(rewards), tuple(helps))


def score(env, policy, patient_seeds: Sequence[int], noise_offset: int = 0) -> np.ndarray:
    """Returns of ``policy`` on the patients (one program each)."""
    return np.array([run_course(env, policy, p, None if not noise_offset else p + noise_offset).ret
                     for p in patient_seeds])


def search(env, candidates: Sequence, patient_seeds: Sequence[int]):
    """The candidate policy with the best mean return on ``patient_seeds`` (first on ties),
    and every candidate's mean."""
    means = [float(np.mean(score(env, c, patient_seeds))) for c in candidates]
    return candidates[int(np.argmax(means))], means


#: default grids of the searches (help levels in [0, 1])
LEVELS = (0.0, 0.1, 0.2, 0.4, 0.75)
FADE_STARTS = (0.1, 0.2, 0.4, 0.75)
PROBE_LAW_GRID = dict(f=(1.0,), c=(0.05, 0.2), tol_pu=(0.3, 1.0))
GREEDY_GRID = dict(f=(0.9, 0.97), c=(0.1, 0.3))


def candidate_baselines(levels=LEVELS, fade_starts=FADE_STARTS, probe_law=None,
                        greedy=None) -> dict[str, list]:
    """The candidates each baseline searches over, by baseline name."""
    pl = probe_law or PROBE_LAW_GRID
    gr = greedy or GREEDY_GRID
    return {
        "best constant": [ConstantHelp(h) for h in levels],
        "clinical fading": [LinearFade(a, 0.0) for a in fade_starts],
        "probe law": [ProbeLaw(f, c, t) for f, c, t in
                      itertools.product(pl["f"], pl["c"], pl["tol_pu"])],
        "greedy AAN": [GreedyAAN(f, c) for f, c in itertools.product(gr["f"], gr["c"])],
    }


def fit_baselines(env, train_seeds: Sequence[int], candidates: dict | None = None,
                  log: Callable[[str], None] | None = None) -> dict:
    """Each baseline's best candidate on the training patients: {name: policy}."""
    out = {}
    for name, cands in (candidates or candidate_baselines()).items():
        best, means = search(env, cands, train_seeds)
        out[name] = best
        if log:
            log(f"  {name}: {best.name} (train mean return {max(means):.4f} over "
                f"{len(cands)} candidates)")
    return out


def oracle_family(sessions: int, levels=LEVELS) -> list[Schedule]:
    """The oracle's schedules for ``sessions`` sessions: every constant level of the grid
    and the linear fade from each positive level to 0 (``2·len(levels) − 1`` schedules)."""
    fam = [Schedule(tuple(float(h) for _ in range(sessions)), f"constant {h:g}") for h in levels]
    for a in levels:
        if a > 0:
            fam.append(Schedule(tuple(a if sessions == 1 else a * (1 - k / (sessions - 1))
                                      for k in range(sessions)), f"fade {a:g}->0"))
    return fam


def search_noise_seeds(patient_seed: int, n: int = 1) -> list[int]:
    """The oracle's ``n`` search noise seeds of a patient: SEARCH_NOISE_OFFSET + i·2⁵⁶ + p
    (never an evaluation seed, which is p itself)."""
    return [SEARCH_NOISE_OFFSET + i * 2 ** 56 + int(patient_seed) for i in range(n)]


def oracle_search(env, patient_seed: int, family: Sequence[Schedule] | None = None,
                  n_noise: int = 1) -> tuple[Schedule, dict[str, float]]:
    """The oracle's search for one patient: the best schedule of ``family`` (default
    :func:`oracle_family`) on his own simulated program (his hidden parameters) by the mean
    return over ``n_noise`` search noise seeds (:func:`search_noise_seeds`), and every
    schedule's mean search return by name. Cost: ``len(family) · n_noise`` programs."""
    u = getattr(env, "unwrapped", env)
    fam = list(family or oracle_family(u.program.sessions))
    seeds = search_noise_seeds(patient_seed, n_noise)
    rets = [float(np.mean([run_course(u, s, patient_seed, ns).ret for ns in seeds]))
            for s in fam]
    best = fam[int(np.argmax(rets))]
    return Schedule(best.levels, f"oracle ({best.name})"), {s.name: r for s, r in zip(fam, rets)}


def oracle_schedule(env, patient_seed: int, family: Sequence[Schedule] | None = None,
                    n_noise: int = 1) -> Schedule:
    """The oracle's chosen schedule for this patient (:func:`oracle_search`)."""
    return oracle_search(env, patient_seed, family, n_noise)[0]


class Oracle:
    """The per-patient oracle as a policy: at each program start it searches the patient's
    schedule (:func:`oracle_schedule`; the env's current patient, read from the env after
    its reset), then runs it. ``session`` searches on the first session of a program."""

    name = "oracle"

    def __init__(self, family: Sequence[Schedule] | None = None, n_noise: int = 1):
        self.family = family
        self.n_noise = int(n_noise)
        self._cache: dict[int, Schedule] = {}
        #: patient seed -> {schedule name: mean search return} (what the search saw)
        self.search_returns: dict[int, dict[str, float]] = {}

    def reset(self) -> None:
        pass

    def schedule_for(self, env, patient_seed: int) -> Schedule:
        if patient_seed not in self._cache:
            # a copy of the program env: the search must not disturb the running program
            import copy
            self._cache[patient_seed], self.search_returns[patient_seed] = oracle_search(
                copy.deepcopy(getattr(env, "unwrapped", env)), patient_seed, self.family,
                self.n_noise)
        return self._cache[patient_seed]

    def session(self, env: ProgramEnv, obs):
        u = getattr(env, "unwrapped", env)
        return self.schedule_for(u, u.patient_seed).session(u, obs)
