"""Evaluation of program policies (SB3-free): every policy on the same held-out patients.

:func:`run_baselines` fits the baselines on training patients and runs them, and the oracle,
on the held-out ones; :func:`headroom` compares the oracle with the best non-oracle
baseline; :func:`evaluate_programs` adds a learned policy (any object with
``predict(obs, state, episode_start, deterministic)``) and writes the report
(``report.md``, ``results.csv``, ``summary.json``, the recovery curves as PNG).
Over training seeds, :func:`seeds_summary` judges K seeds' courses against baselines and
an oracle computed once (:func:`courses_to_json` / :func:`courses_from_json` cache them;
``benchmarks/program_seeds.py``).

Scores: a course's return (the final unassisted gain (e_0 − e_S)/e_0 minus the safety
terms). The equivalence margin :data:`PROGRAM_MARGIN` (*ours*) is 0.005: half a point of
relative recovery, a tenth of the spread between the best and the worst constant level in
the design check. The fraction of the oracle gap closed is
(learned − best baseline) / (oracle − best baseline), the best baseline being the
non-oracle baseline with the highest mean on the held-out patients.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from rehab_envs.evaluation.statistics import mean_ci, win_rate
from rehab_envs.evaluation.verdicts import compare
from rehab_envs.programs.baselines import (Course, Oracle, candidate_baselines, fit_baselines,
                                           run_course)

PROGRAM_MARGIN = 0.005
ORACLE = "oracle"

#: noise seeds the oracle's per-patient search averages over, by program id (1 elsewhere).
#: FiveBarRegionProgram-v0: between help levels its strong patients' recovery differs by
#: less than one noise draw of the probe, so with one search seed the oracle chose h = 0
#: for 4 of 6 patients and lost to the best constant; with 2 it beat it (docs/programs.md,
#: headroom). ``evaluate.py --run`` takes this default (it passes no ``oracle_noises``).
ORACLE_NOISES = {"FiveBarRegionProgram-v0": 2}


def oracle_noises_for(env_id: str) -> int:
    """The oracle's search noise seeds for ``env_id`` (namespace optional):
    :data:`ORACLE_NOISES`, else 1."""
    return int(ORACLE_NOISES.get(str(env_id).split("/", 1)[-1], 1))


def run_baselines(env, train_seeds: Sequence[int], test_seeds: Sequence[int], *,
                  candidates: dict | None = None, oracle: bool = True, oracle_noises: int = 1,
                  log: Callable[[str], None] | None = None,
                  search_out: dict | None = None) -> tuple[dict, dict]:
    """({name: [Course per held-out patient]}, {name: the chosen policy's name}) of every
    baseline (fitted on ``train_seeds``) and, with ``oracle``, of the oracle (its search
    averaged over ``oracle_noises`` noise seeds). ``search_out`` (a dict), if given,
    receives the oracle's search returns {patient seed: {schedule: mean return}}."""
    u = getattr(env, "unwrapped", env)
    fitted = fit_baselines(u, train_seeds, candidates or candidate_baselines(), log)
    courses, chosen = {}, {}
    for name, pol in fitted.items():
        courses[name] = [run_course(u, pol, p) for p in test_seeds]
        chosen[name] = pol.name
    if oracle:
        orc = Oracle(n_noise=oracle_noises)
        courses[ORACLE] = [run_course(u, orc, p) for p in test_seeds]
        chosen[ORACLE] = "per patient: " + ", ".join(
            orc.schedule_for(u, p).name.removeprefix("oracle (").rstrip(")") for p in test_seeds)
        if search_out is not None:
            search_out.update(orc.search_returns)
    return courses, chosen


def returns(courses: Sequence[Course]) -> np.ndarray:
    return np.array([c.ret for c in courses])


def best_baseline(courses: dict) -> str:
    """The non-oracle, non-learned baseline with the highest mean held-out return."""
    names = [n for n in courses if n not in (ORACLE, "learned")]
    return max(names, key=lambda n: float(np.mean(returns(courses[n]))))


def headroom(courses: dict, margin: float = PROGRAM_MARGIN) -> dict:
    """The oracle against the best baseline (paired Δ with CI, win rate, verdict)."""
    best = best_baseline(courses)
    row = compare(returns(courses[ORACLE]), returns(courses[best]), margin)
    return {"best_baseline": best, **row}


def gap_closed(learned: float, best: float, oracle: float) -> float:
    """(learned − best) / (oracle − best); NaN when the oracle does not beat the best."""
    gap = oracle - best
    return float((learned - best) / gap) if gap > 0 else float("nan")


class _PolicyRunner:
    """A learned policy (``predict``) as a program policy."""

    def __init__(self, model, name: str = "learned"):
        self.model, self.name = model, name
        self._state, self._start = None, True

    def reset(self):
        self._state, self._start = None, True

    def session(self, env, obs):
        a, self._state = self.model.predict(obs, state=self._state,
                                            episode_start=np.array([self._start]),
                                            deterministic=True)
        self._start = False
        return env.step(np.asarray(a, dtype=np.float32).reshape(1))


def learned_courses(env, model, test_seeds: Sequence[int]) -> list[Course]:
    """The learned policy's courses on the held-out patients (the same noise seeds as the
    baselines'); ``model.predict`` receives the raw observation (wrap normalisation in it)."""
    u = getattr(env, "unwrapped", env)
    runner = _PolicyRunner(model)
    return [run_course(u, runner, p) for p in test_seeds]


def recovery_curves(courses: dict) -> dict:
    """Per policy: mean and 95 % CI of the probe error relative to the baseline probe
    (e_k / e_0) after each session (index 0 = the baseline, 1)."""
    out = {}
    for name, cs in courses.items():
        rel = np.array([np.array(c.probes_pu) / c.probes_pu[0] for c in cs])
        rows = [mean_ci(rel[:, k]) for k in range(rel.shape[1])]
        out[name] = {"mean": [r[0] for r in rows], "ci": [r[1] for r in rows]}
    return out


def summarise(courses: dict, chosen: dict, margin: float = PROGRAM_MARGIN) -> dict:
    """Final gain per policy, paired Δ of the learned policy (or the oracle if none) vs every
    other policy, the headroom and the fraction of the oracle gap closed."""
    means = {n: float(np.mean(returns(cs))) for n, cs in courses.items()}
    pols = {}
    for n, cs in courses.items():
        m, half, k = mean_ci(returns(cs))
        # return_mean/return_ci95/n/assist_tv_per_s: the keys the suite's job result reads
        pols[n] = {"mean_return": means[n], "mean_gain": float(np.mean([c.gain for c in cs])),
                   "chosen": chosen.get(n, n), "return_mean": m, "return_ci95": half, "n": k,
                   "assist_tv_per_s": float("nan"),
                   "mean_help_change_per_session": float(np.mean(
                       [np.mean(np.abs(np.diff(c.helps))) if len(c.helps) > 1 else 0.0
                        for c in cs]))}
    out = {"policies": pols, "margin": margin, "n_patients": len(next(iter(courses.values())))}
    best = best_baseline(courses)
    out["strongest_baseline"] = best
    out["strongest_baseline_name"] = chosen.get(best, best)
    if ORACLE in courses:
        out["headroom"] = headroom(courses, margin)
    if "learned" in courses:
        x = returns(courses["learned"])
        out["learned_vs"] = {n: compare(x, returns(cs), margin)
                             for n, cs in courses.items() if n != "learned"}
        vs = out["learned_vs"][best]
        out["vs_strongest"] = {"learned": {
            "win_rate": win_rate(x, returns(courses[best])), "delta_return": vs["delta"],
            "delta_return_ci95": 0.5 * (vs["delta_high"] - vs["delta_low"])}}
        if ORACLE in courses:
            best = best_baseline(courses)
            out["oracle_gap_closed"] = gap_closed(means["learned"], means[best], means[ORACLE])
    out["recovery_curves"] = recovery_curves(courses)
    return out


def _fmt_ci(row: dict) -> str:
    return f"{row['delta']:+.4f} [{row['delta_low']:+.4f}, {row['delta_high']:+.4f}]"


def report_markdown(env_id: str, summary: dict) -> str:
    lines = [f"# Program evaluation: {env_id}", "",
             f"{summary['n_patients']} held-out patients (the `test` cohort), paired; return = "
             f"final unassisted gain (e_0 − e_S)/e_0 minus safety; margin {summary['margin']}.",
             "", "| policy | chosen | mean return | mean gain |", "|---|---|---|---|"]
    for n, p in summary["policies"].items():
        lines.append(f"| {n} | {p['chosen']} | {p['mean_return']:.4f} | {p['mean_gain']:.4f} |")
    if "headroom" in summary:
        h = summary["headroom"]
        k = summary.get("oracle_noises")
        seeds = f" (the oracle's search over {k} noise seed{'s' if k != 1 else ''})" if k else ""
        lines += ["", f"**Headroom**: oracle − {h['best_baseline']} = {_fmt_ci(h)}, "
                  f"P(oracle > it) = {h['p_improve']:.2f}, {h['verdict']}{seeds}."]
    if "learned_vs" in summary:
        lines += ["", "| learned vs | Δ return [95 % CI] | P(improvement) | verdict |",
                  "|---|---|---|---|"]
        for n, r in summary["learned_vs"].items():
            lines.append(f"| {n} | {_fmt_ci(r)} | {r['p_improve']:.2f} | {r['verdict']} |")
        if "oracle_gap_closed" in summary:
            lines += ["", f"Fraction of the oracle gap closed: {summary['oracle_gap_closed']:.2f}"]
    return "\n".join(lines) + "\n"


def results_csv(courses: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    n = max(len(c.probes_pu) for cs in courses.values() for c in cs)
    w.writerow(["policy", "patient_seed", "return", "gain"] +
               [f"probe_pu_{k}" for k in range(n)] + [f"help_{k}" for k in range(n - 1)])
    for name, cs in courses.items():
        for c in cs:
            w.writerow([name, c.patient_seed, repr(c.ret), repr(c.gain)] +
                       [repr(v) for v in c.probes_pu] + [repr(v) for v in c.helps])
    return buf.getvalue()


def curves_png(path: Path, env_id: str, summary: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, c in summary["recovery_curves"].items():
        m = np.array(c["mean"])
        ci = np.array(c["ci"])
        k = np.arange(len(m))
        ax.plot(k, m, marker="o", label=name, lw=2.5 if name == "learned" else 1.2)
        ax.fill_between(k, m - ci, m + ci, alpha=0.15)
    ax.set_xlabel("session")
    ax.set_ylabel("unassisted probe error / baseline probe")
    ax.set_title(f"{env_id}: recovery curves (mean, 95 % CI)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    from rehab_envs.io import save_figure
    save_figure(fig, path)
    plt.close(fig)


def write_report(out_dir: Path, env_id: str, courses: dict, summary: dict) -> list[Path]:
    """``report.md``, ``results.csv``, ``summary.json``, ``recovery_curves.png`` in
    ``out_dir`` (each written whole: temporary file, then rename)."""
    from rehab_envs.io import atomic_write_text
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"report.md": report_markdown(env_id, summary), "results.csv": results_csv(courses),
             "summary.json": json.dumps(_jsonable(summary), indent=2, allow_nan=True)}
    paths = []
    for name, text in files.items():
        atomic_write_text(out_dir / name, text)
        paths.append(out_dir / name)
    png = out_dir / "recovery_curves.png"
    curves_png(png, env_id, summary)
    return paths + [png]


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def evaluate_programs(env, test_seeds: Sequence[int], train_seeds: Sequence[int], *,
                      model=None, out_dir: Path | None = None, env_id: str = "",
                      oracle: bool = True, oracle_noises: int | None = None,
                      candidates: dict | None = None,
                      log: Callable[[str], None] | None = None) -> dict:
    """Baselines, oracle (its search over ``oracle_noises`` noise seeds; ``None``: the
    program id's, :func:`oracle_noises_for` of ``env_id`` or else of the env's program id)
    and (if given) the learned ``model`` on the held-out patients; writes the report into
    ``out_dir`` if given. Returns the summary."""
    if oracle_noises is None:
        pid = env_id or getattr(getattr(env, "unwrapped", env), "program_id", "") or ""
        oracle_noises = oracle_noises_for(pid)
    courses, chosen = run_baselines(env, train_seeds, test_seeds, candidates=candidates,
                                    oracle=oracle, oracle_noises=oracle_noises, log=log)
    if model is not None:
        courses = {"learned": learned_courses(env, model, test_seeds), **courses}
        chosen["learned"] = "learned policy"
    summary = summarise(courses, chosen)
    summary["oracle_noises"] = int(oracle_noises) if oracle else 0
    if out_dir is not None:
        write_report(Path(out_dir), env_id, courses, summary)
    return summary


# ------------------------------------------------------------- over training seeds
def courses_to_json(courses: dict) -> dict:
    """{name: [Course]} as plain JSON values (floats kept exactly: ``repr`` round-trips)."""
    return {n: [{"patient_seed": c.patient_seed, "probes_pu": list(c.probes_pu),
                 "rewards": list(c.rewards), "helps": list(c.helps)} for c in cs]
            for n, cs in courses.items()}


def courses_from_json(data: dict) -> dict:
    return {n: [Course(int(c["patient_seed"]), tuple(c["probes_pu"]), tuple(c["rewards"]),
                       tuple(c["helps"])) for c in cs] for n, cs in data.items()}


def seeds_summary(learned: Sequence[Sequence[Course]], courses: dict,
                  margin: float = PROGRAM_MARGIN) -> dict:
    """The learned policy over K training seeds (``learned[s]``: seed s's courses on the
    held-out patients, in the baselines' order) against every policy of ``courses`` (the
    baselines and the oracle, computed once): crossed-bootstrap Δ (K seeds × N patients
    against one baseline row), P(improvement), verdict, per-seed Δ and the fraction of
    the oracle gap closed (of the mean over seeds and patients, and per seed)."""
    seeds = [list(cs) for cs in learned]
    order = [c.patient_seed for c in next(iter(courses.values()))]
    for k, cs in enumerate(seeds):
        if [c.patient_seed for c in cs] != order:
            raise ValueError(f"seed {k}'s courses are not on the baselines' patients {order}")
    x = np.array([returns(cs) for cs in seeds])
    means = {n: float(np.mean(returns(cs))) for n, cs in courses.items()}
    best = best_baseline(courses)
    out = {"n_seeds": x.shape[0], "n_patients": x.shape[1], "margin": margin,
           "learned_mean": float(x.mean()), "learned_seed_means": x.mean(axis=1).tolist(),
           "means": means, "best_baseline": best, "vs": {}, "vs_per_seed": {}}
    for n, cs in courses.items():
        y = returns(cs)
        out["vs"][n] = compare(x, y, margin)
        out["vs_per_seed"][n] = [float(np.mean(r - y)) for r in x]
    if ORACLE in courses:
        out["headroom"] = headroom(courses, margin)
        out["oracle_gap_closed"] = gap_closed(float(x.mean()), means[best], means[ORACLE])
        out["oracle_gap_closed_per_seed"] = [gap_closed(float(r.mean()), means[best],
                                                        means[ORACLE]) for r in x]
        others = [n for n in courses if n != ORACLE]
        out["beats_every_baseline"] = all(out["vs"][n]["delta_low"] > 0 for n in others)
    return out
