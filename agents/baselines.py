"""Analytic baselines behind the SB3 ``predict`` interface (constant settings and the
adaptive assist-as-needed law), and the episode runner that evaluates learned and analytic
policies alike.

A constant policy holds one assistance setting for the whole episode, which is exactly
the analytic controller of the paper run at that setting (the env's controller does the
low-level work; the "policy" only chooses its assistance parameter):

- :func:`paper_baseline`: the controller at its paper default (``controller.assist_default``,
  e.g. g = 1 for computed torque, Peng et al.);
- :func:`constant_sweep`: evenly spaced settings over the physical range;
- :func:`search_best_constant`: the constant setting with the highest mean return on
  *training* patients (grid, then a finer grid around the best point). It is the strongest
  non-adaptive baseline: a learned policy is only worth having if it beats it on held-out
  patients.

With several assistance parameters (k > 1) the sweep and the search move all of them
together, ``physical = low + alpha * (high - low)`` with one ``alpha`` in [0, 1]: a scalar
search is affordable and reproducible; a full k-D grid is not (documented limitation).

- :class:`AdaptivePolicy`: error-driven adaptation of the assistance with a forgetting
  factor, the classical assist-as-needed law (:func:`adapt_assistance`), its constants
  searched on training patients by :func:`search_adaptive`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _ctrl(env):
    u = env.unwrapped
    return u.controller


def format_setting(env, physical) -> str:
    """``g=0.5`` / ``a_h=0.01, a=0.02`` from the controller's assistance names."""
    names = list(_ctrl(env).assist_names)
    vals = np.atleast_1d(np.asarray(physical, dtype=float))
    return ", ".join(f"{n}={v:.3g}" for n, v in zip(names, vals))


class ConstantPolicy:
    """Always the same normalised action; ``predict`` mirrors SB3's signature."""

    def __init__(self, name: str, action, physical):
        self.name = name
        self.action = np.asarray(action, dtype=np.float32).reshape(-1)
        self.physical = np.asarray(physical, dtype=float).reshape(-1)
        if not np.all(np.isfinite(self.action)) or np.any(np.abs(self.action) > 1.0 + 1e-6):
            raise ValueError(f"{name}: constant action must be finite and in [-1, 1], "
                             f"got {self.action.tolist()}")
        self.action = np.clip(self.action, -1.0, 1.0)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs)
        if obs.ndim >= 2:  # a batch of observations (VecEnv)
            return np.tile(self.action, (obs.shape[0], 1)), state
        return self.action.copy(), state

    def __repr__(self):
        return f"ConstantPolicy({self.name!r}, action={self.action.tolist()})"


def constant_at(env, physical, name: str | None = None) -> ConstantPolicy:
    """The constant policy that applies the physical assistance ``physical``."""
    u = env.unwrapped
    physical = np.asarray(physical, dtype=float).reshape(-1)
    lo, hi = np.asarray(_ctrl(env).assist_low, float), np.asarray(_ctrl(env).assist_high, float)
    if physical.shape != lo.shape or np.any(physical < lo - 1e-9) or np.any(physical > hi + 1e-9):
        raise ValueError(f"assistance {physical.tolist()} outside the controller's range "
                         f"[{lo.tolist()}, {hi.tolist()}]")
    action = np.asarray(u.physical_to_action(physical), dtype=float)
    return ConstantPolicy(name or f"constant {format_setting(env, physical)}", action, physical)


def constant_fraction(env, alpha: float, name: str | None = None) -> ConstantPolicy:
    """Constant policy at ``low + alpha * (high - low)`` for every assistance parameter."""
    lo, hi = np.asarray(_ctrl(env).assist_low, float), np.asarray(_ctrl(env).assist_high, float)
    return constant_at(env, lo + float(alpha) * (hi - lo), name)


def paper_baseline(env) -> ConstantPolicy:
    """The analytic controller at the paper's own setting (``assist_default``)."""
    d = np.asarray(_ctrl(env).assist_default, dtype=float)
    return constant_at(env, d, f"paper {format_setting(env, d)}")


def constant_sweep(env, n: int, skip_default: bool = True) -> list[ConstantPolicy]:
    """``n`` constant settings evenly spaced over the range (ends included); the paper's
    default is left out when it coincides with a sweep point (it is its own baseline)."""
    if n < 2:
        raise ValueError(f"constant sweep needs n >= 2 points, got {n}")
    d = np.asarray(_ctrl(env).assist_default, dtype=float)
    out = []
    for a in np.linspace(0.0, 1.0, n):
        p = constant_fraction(env, a)
        if skip_default and np.allclose(p.physical, d, rtol=1e-9, atol=1e-12):
            continue
        out.append(p)
    return out


# -------------------------------------------------------------------------- episodes
@dataclass
class Episode:
    """One rollout: the scalar results (one CSV row) and, if recorded, the time series."""

    values: dict = field(default_factory=dict)
    trace: dict | None = None


def _flatten_patient(params: dict, prefix: str = "patient_") -> dict:
    out = {}
    for k, v in (params or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten_patient(v, key + "_"))
        elif isinstance(v, (list, tuple, np.ndarray)):
            arr = np.asarray(v).reshape(-1)
            for i, x in enumerate(arr):
                out[f"{key}_{i}"] = x.item() if hasattr(x, "item") else x
        elif isinstance(v, (np.generic,)):
            out[key] = v.item()
        else:
            out[key] = v
    return out


def _error_key(metrics: dict) -> str | None:
    for k in metrics:
        if k.startswith("error"):
            return k
    return None


def run_episode(env, policy, patient_seed: int, record: bool = False,
                max_steps: int = 1_000_000) -> Episode:
    """Roll out ``policy`` for one episode on patient ``patient_seed``.

    The env is reset with ``seed=patient_seed`` as well, so every policy sees the identical
    patient *and* the identical noise: the comparison between policies is paired.
    """
    obs, info = env.reset(seed=int(patient_seed), options={"patient_seed": int(patient_seed)})
    values = {"patient_seed": int(info.get("patient_seed", patient_seed))}
    patient = dict(info.get("patient") or {})
    ret, steps, terms = 0.0, 0, {}
    trace = {"t_s": [], "x": [], "x_des": [], "assist": [], "error": [], "error_key": None} \
        if record else None
    period = float(getattr(env.unwrapped, "action_period_s", 1.0))
    terminated = truncated = False
    state = None
    while not (terminated or truncated):
        # SB3's signature: a stateful policy (AdaptivePolicy, a recurrent model) is told
        # where the episode starts
        action, state = policy.predict(obs, state=state, episode_start=np.array([steps == 0]),
                                       deterministic=True)
        obs, r, terminated, truncated, info = env.step(action)
        ret += float(r)
        steps += 1
        for k, v in (info.get("reward_terms") or {}).items():
            terms[k] = terms.get(k, 0.0) + float(v)
        if record:
            m = info.get("metrics") or {}
            trace["t_s"].append(float(m.get("t_s", steps * period)))
            trace["x"].append(np.asarray(m.get("x", np.nan), float).reshape(-1))
            trace["x_des"].append(np.asarray(m.get("x_des", np.nan), float).reshape(-1))
            trace["assist"].append(np.asarray(m.get("assist", np.nan), float).reshape(-1))
            ek = _error_key(m)
            trace["error_key"] = trace["error_key"] or ek
            trace["error"].append(float(m[ek]) if ek else np.nan)
        if steps >= max_steps:
            raise RuntimeError(f"episode did not end within {max_steps} steps")
    ep_metrics = info.get("episode_metrics") or {}
    values.update({"episode_return": ret, "episode_steps": steps,
                   "terminated": bool(terminated)})
    values.update({f"reward_{k}": v for k, v in terms.items()})
    for k, v in ep_metrics.items():
        if np.isscalar(v):
            values[k] = float(v) if not isinstance(v, str) else v
    values.update(_flatten_patient(patient))
    return Episode(values, trace)


def evaluate_policy_on(env, policy, seeds, record_first: bool = False) -> list[Episode]:
    """``run_episode`` on every seed; the first episode's time series kept if asked."""
    return [run_episode(env, policy, s, record=(record_first and i == 0))
            for i, s in enumerate(seeds)]


def search_best_constant(env, train_seeds, n_points: int, progress=None):
    """Best constant setting by mean return on the training patients ``train_seeds``.

    A grid of ``n_points`` values of ``alpha`` in [0, 1], then 5 on [best - h, best + h]
    (h = the grid spacing; at most 2 new points, halving the spacing). Returns ``(policy, table)`` with ``table``
    a list of ``(alpha, mean_return)`` sorted by alpha.
    """
    if n_points < 2:
        raise ValueError(f"best-constant search needs n_points >= 2, got {n_points}")
    if len(train_seeds) == 0:
        raise ValueError("best-constant search needs at least one training patient")
    scores: dict[float, float] = {}

    def score(alpha: float) -> float:
        alpha = float(np.clip(alpha, 0.0, 1.0))
        key = round(alpha, 12)
        if key not in scores:
            pol = constant_fraction(env, alpha)
            eps = evaluate_policy_on(env, pol, train_seeds)
            scores[key] = float(np.mean([e.values["episode_return"] for e in eps]))
            if progress is not None:
                progress(alpha, scores[key])
        return scores[key]

    grid = np.linspace(0.0, 1.0, n_points)
    for a in grid:
        score(a)
    best = max(scores, key=scores.get)
    h = 1.0 / (n_points - 1)
    for a in np.linspace(best - h, best + h, 5):
        score(a)
    best = max(scores, key=scores.get)
    pol = constant_fraction(env, best)
    pol.name = f"best constant {format_setting(env, pol.physical)} (search on training patients)"
    return pol, sorted(scores.items())


# --------------------------------------------------------------- adaptive (assist as needed)
def adapt_assistance(g, e_rms, tol, forgetting: float, gain: float):
    """One update of the error-driven assistance law with forgetting,

        g <- clip(f * g + c * (e_rms - tol) / tol, 0, 1),

    the form of the assist-as-needed adaptation of Emken et al. 2007 (``emken2007a`` in
    docs/references.md: robot assistance as a forgetting-factor update driven by the
    tracking error) and Wolbrecht et al. 2008 (``wolbrecht2008``:
    error-driven growth of the assistance, a forgetting term that removes it where it is
    not needed). ``g`` is the assistance normalised to [0, 1] in its "more help" direction,
    ``e_rms`` the last period's RMS tracking error, ``tol`` the env's error tolerance: the
    assistance grows while the error is above the tolerance and decays (by ``f`` and by the
    negative error term) while it is below. Pure: arrays in, arrays out.
    """
    g = np.asarray(g, dtype=float)
    return np.clip(forgetting * g + gain * (np.asarray(e_rms, float) - tol) / tol, 0.0, 1.0)


def _field_slices(env) -> dict[str, slice]:
    out, i = {}, 0
    for name, size, _ in env.unwrapped.observation_fields():
        out[name] = slice(i, i + size)
        i += size
    return out


def adaptive_available(env) -> str | None:
    """``None`` if :class:`AdaptivePolicy` can run on ``env``, else why not."""
    u = env.unwrapped
    if not hasattr(u, "observation_fields") or not hasattr(u, "error_tolerance"):
        return "the env has no observation_fields() / error_tolerance"
    names = {n for n, _, _ in u.observation_fields()}
    missing = {"last_rms_error", "assist_normalised", "progress"} - names
    if missing:
        return f"the observation has no {sorted(missing)} field"
    return None


class AdaptivePolicy:
    """The controller run by the adaptive assist-as-needed law (:func:`adapt_assistance`).

    Reads from the (raw, unnormalised) observation what the law needs: ``last_rms_error``
    (the error of the period just ended) and, at episode start, ``assist_normalised`` (the
    level the env starts from, the controller's paper default). Keeps ``g`` (one level per
    assistance parameter, each in its "more help" direction ``controller.assist_more_help``:
    +1 a larger value helps more, -1 a smaller one, e.g. the region controller's a_h)
    across steps; it is reset at episode start (``episode_start`` true, or the observation's
    ``progress`` at 0). The first action of an episode holds the starting level (the reset
    observation carries no error yet). A batch of observations keeps one state per row.
    """

    def __init__(self, env, forgetting: float, gain: float, name: str | None = None):
        why = adaptive_available(env)
        if why is not None:
            raise ValueError(f"adaptive baseline not available: {why}")
        if not (0.0 < forgetting <= 1.0):
            raise ValueError(f"adaptive forgetting factor must be in (0, 1], got {forgetting}")
        if not (gain > 0.0):
            raise ValueError(f"adaptive gain must be > 0, got {gain}")
        u = env.unwrapped
        self.forgetting, self.gain = float(forgetting), float(gain)
        self.tol = float(u.error_tolerance)
        self.direction = np.asarray(u.controller.assist_more_help, dtype=float).reshape(-1)
        f = _field_slices(env)
        self._err, self._assist, self._progress = f["last_rms_error"], f["assist_normalised"], \
            f["progress"]
        self.name = name or f"adaptive f={self.forgetting:g}, c={self.gain:g}"
        self._g = None   # (n, k) levels in the more-help direction

    def help_from_action(self, a):
        """Normalised action(s) in [-1, 1] -> more-help levels in [0, 1]."""
        level = (np.asarray(a, float) + 1.0) / 2.0
        return np.where(self.direction > 0, level, 1.0 - level)

    def action_from_help(self, g):
        level = np.where(self.direction > 0, g, 1.0 - g)
        return (2.0 * level - 1.0).astype(np.float32)

    def reset(self):
        self._g = None

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs, dtype=float)
        batch = obs.ndim >= 2
        o = obs.reshape(-1, obs.shape[-1])
        n = o.shape[0]
        start = o[:, self._progress][:, 0] <= 1e-12
        if episode_start is not None:
            start |= np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (n,))
        if self._g is None or self._g.shape[0] != n:
            self._g = self.help_from_action(o[:, self._assist])
            start[:] = True
        fresh = self.help_from_action(o[:, self._assist])
        upd = adapt_assistance(self._g, o[:, self._err], self.tol, self.forgetting, self.gain)
        self._g = np.where(start[:, None], fresh, upd)
        a = self.action_from_help(self._g)
        return (a if batch else a[0]), state

    def __repr__(self):
        return f"AdaptivePolicy(f={self.forgetting}, c={self.gain})"


def search_adaptive(env, train_seeds, forgetting_grid, gain_grid, progress=None):
    """The (f, c) of :class:`AdaptivePolicy` with the highest mean return on the training
    patients ``train_seeds``, over the full grid ``forgetting_grid x gain_grid``.

    Returns ``(policy, table)`` with ``table`` a list of ``(f, c, mean_return)`` in grid
    order; ``progress(f, c, score)`` is called after each grid point.
    """
    if len(train_seeds) == 0:
        raise ValueError("adaptive search needs at least one training patient")
    if len(forgetting_grid) == 0 or len(gain_grid) == 0:
        raise ValueError("adaptive search needs non-empty forgetting and gain grids")
    table = []
    for f in forgetting_grid:
        for c in gain_grid:
            pol = AdaptivePolicy(env, f, c)
            score = float(np.mean([e.values["episode_return"]
                                   for e in evaluate_policy_on(env, pol, train_seeds)]))
            table.append((float(f), float(c), score))
            if progress is not None:
                progress(float(f), float(c), score)
    f, c, _ = max(table, key=lambda r: r[2])
    pol = AdaptivePolicy(env, f, c)
    pol.name = f"adaptive AAN law f={f:g}, c={c:g} (search on training patients)"
    return pol, table
