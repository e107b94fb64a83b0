"""The program learner's policy: a = clip(theta . phi(obs), -1, 1) on named features of
the program observation (:mod:`agents.program_search` fits theta). No sibling imports: the
algorithm table (:mod:`agents.algorithms`) reads :data:`FEATURE_NAMES` from here."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

#: indices into the program observation (rehab_envs.programs.env: [e_0, k/S] then, most
#: recent session first, SESSION_FIELDS: probe_error, probe_change, practice_error,
#: active_share, assist_power, help, safety)
_E0, _PROGRESS, _LAST = 0, 1, 2
_PROBE, _PRACTICE, _HELP = 0, 2, 5


def _sessions_done(obs) -> bool:
    return float(obs[_PROGRESS]) > 0.0


def _e0(obs) -> float:
    return max(float(obs[_E0]), 1e-6)


#: name -> (φ(obs), what it is). Each is O(1) over the populations' range of patients.
FEATURES: dict[str, tuple[Callable[[np.ndarray], float], str]] = {
    "bias": (lambda o: 1.0, "1"),
    "log_e0": (lambda o: math.log2(_e0(o)),
               "log2 of the baseline probe e_0 (pu): 0 at 1 pu, −2 at 0.25 pu, +2 at 4 pu"),
    "e0": (lambda o: _e0(o) - 1.0, "e_0 − 1 (pu)"),
    "progress": (lambda o: 2.0 * float(o[_PROGRESS]) - 1.0,
                 "2 k/S − 1: −1 before the first session, towards +1 at the last"),
    "probe_gain": (lambda o: 10.0 * (1.0 - float(o[_LAST + _PROBE]) / _e0(o))
                   if _sessions_done(o) else 0.0,
                   "10 (1 − e_k/e_0): the recovery so far, in tenths (0 before the first "
                   "session)"),
    "practice_ratio": (lambda o: float(o[_LAST + _PRACTICE]) / _e0(o) - 1.0
                       if _sessions_done(o) else 0.0,
                       "last session's practice error / e_0 − 1 (0 before the first)"),
    "last_help": (lambda o: float(o[_LAST + _HELP]) if _sessions_done(o) else 0.0,
                  "last session's mean help level (0 before the first)"),
}
FEATURE_NAMES = tuple(FEATURES)


# ----------------------------------------------------------------------------- policy
@dataclass
class LinearProgramPolicy:
    """a = clip(θ · φ(obs), −1, 1) on the named :data:`FEATURES` (module doc); one
    observation (the program env's raw one) at a time."""

    features: tuple[str, ...]
    weights: np.ndarray = field(default=None)
    name: str = "learned (ARS, linear)"

    def __post_init__(self):
        self.features = tuple(self.features)
        unknown = [f for f in self.features if f not in FEATURES]
        if unknown or not self.features:
            raise ValueError(f"ars.features: unknown or empty {unknown or self.features!r}; "
                             f"allowed: {list(FEATURE_NAMES)}")
        w = np.zeros(len(self.features)) if self.weights is None else \
            np.asarray(self.weights, dtype=float).reshape(-1)
        if w.shape != (len(self.features),) or not np.isfinite(w).all():
            raise ValueError(f"policy weights must be {len(self.features)} finite numbers "
                             f"(one per feature {list(self.features)}), got {self.weights!r}")
        self.weights = w

    def phi(self, obs) -> np.ndarray:
        o = np.asarray(obs, dtype=float).reshape(-1)
        return np.array([FEATURES[f][0](o) for f in self.features])

    def action(self, obs, weights: np.ndarray | None = None) -> np.ndarray:
        w = self.weights if weights is None else weights
        a = float(np.clip(float(w @ self.phi(obs)), -1.0, 1.0))
        return np.array([a], dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """The SB3-style interface the program evaluation calls (no state: the
        observation already stacks the last sessions)."""
        return self.action(obs), state

    def to_dict(self) -> dict:
        return {"features": list(self.features), "weights": [float(x) for x in self.weights]}

    @classmethod
    def from_dict(cls, d: dict) -> "LinearProgramPolicy":
        return cls(tuple(d["features"]), np.asarray(d["weights"], dtype=float))
