"""A learned program policy over training seeds against the baselines and the oracle.

    PYTHONPATH=. python benchmarks/program_seeds.py --id RRRAANProgram-v0 --test 24 \\
        --train 4 --cache runs/cache/RRRAANProgram-v0.json \\
        [--runs runs/RRRAANProgram-v0-s0 runs/RRRAANProgram-v0-s1 ...] [--out report.md]

The baselines (fitted on ``--train`` patients of the ``train`` cohort) and the oracle are
run once per id and held-out cohort (``--test`` patients of the ``test`` cohort) and cached
in ``--cache`` (JSON: every course, the chosen candidates, the oracle's search returns, the
cost), so that K training seeds cost K learned evaluations
(:func:`rehab_envs.programs.evaluation.seeds_summary`). Each ``--runs`` directory is a
``train.py`` run; its policy is the one ``evaluate.py --run`` takes (best, else final).

Verdict rule (fixed before the runs, docs/programs.md "Results: learned policies over
seeds"): Δ = learned − baseline on the same patients and noise, the K seeds × N patients
matrix against the baseline's row, crossed-bootstrap 95 % CI
(:func:`rehab_envs.evaluation.verdicts.compare`, margin PROGRAM_MARGIN = 0.005); the
learned policy *beats* a baseline when the CI's low end is above 0, and *beats every
baseline* when it does so against all four non-oracle ones. Oracle gap closed:
(mean learned − best baseline) / (oracle − best baseline), the mean over seeds and
patients (and per seed).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

import rehab_envs  # noqa: F401
from rehab_envs.io import atomic_write_text
from rehab_envs.patients.cohorts import cohort_seeds
from rehab_envs.programs import make_program
from rehab_envs.programs.evaluation import (PROGRAM_MARGIN, courses_from_json,
                                            courses_to_json, learned_courses,
                                            oracle_noises_for, returns, run_baselines,
                                            seeds_summary)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def baseline_cache(pid: str, n_train: int, n_test: int, path: Path | None,
                   oracle_noises: int | None = None) -> dict:
    """The baselines' and the oracle's courses on the held-out patients, from ``path`` if
    it holds this very setting, else computed (and written to ``path``)."""
    noises = oracle_noises_for(pid) if oracle_noises is None else int(oracle_noises)
    key = {"id": pid, "train_seeds": cohort_seeds("train", n_train),
           "test_seeds": cohort_seeds("test", n_test), "oracle_noises": noises}
    key = json.loads(json.dumps(key, default=int))
    if path is not None and path.is_file():
        data = json.loads(path.read_text())
        if data["key"] == key:
            return data
        print(f"{path}: another setting ({data['key']['id']}, {len(data['key']['test_seeds'])} "
              f"test patients); recomputing", flush=True)
    env = make_program(pid)
    t0, c0 = time.perf_counter(), time.process_time()
    search: dict = {}
    courses, chosen = run_baselines(env, key["train_seeds"], key["test_seeds"],
                                    oracle_noises=noises, search_out=search,
                                    log=lambda s: print(s, flush=True))
    data = {"key": key, "chosen": chosen, "courses": courses_to_json(courses),
            "oracle_search": {str(p): r for p, r in search.items()},
            "cost": {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                     "commit": _commit(), "when": time.strftime("%Y-%m-%d %H:%M UTC",
                                                                time.gmtime())}}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(data, indent=1))
    return data


def learned_of_run(run: Path, test_seeds, which: str | None = None) -> tuple[list, float, str]:
    from agents import factory
    from agents.config import load_config
    cfg = load_config(run / "config.yaml")
    env = factory.make_env(cfg)
    policy, model_path = factory.load_policy(run, cfg, env, which)
    c0 = time.process_time()
    out = learned_courses(env, policy, test_seeds)
    env.close()
    return out, time.process_time() - c0, str(model_path)


def rule_fit(e0: dict, search: dict, patients) -> tuple[float, str, str]:
    """The best one-input rule on ``patients``: schedule A if e_0 < t else B (t between
    two patients' e_0, A and B of the oracle's family), by the sum of the oracle's search
    returns (search noise, never the evaluation's)."""
    names = list(next(iter(search.values())))
    es = sorted(e0[p] for p in patients)
    cuts = [-np.inf] + [0.5 * (a + b) for a, b in zip(es, es[1:])]
    best = None
    for t in cuts:
        lo = [p for p in patients if e0[p] < t]
        hi = [p for p in patients if e0[p] >= t]
        a = max(names, key=lambda n: sum(search[p][n] for p in lo)) if lo else names[0]
        b = max(names, key=lambda n: sum(search[p][n] for p in hi))
        v = sum(search[p][a] for p in lo) + sum(search[p][b] for p in hi)
        if best is None or v > best[0]:
            best = (v, t, a, b)
    return best[1], best[2], best[3]


def e0_rule(pid: str, data: dict) -> tuple[list, list[str]]:
    """The oracle's headroom a one-input policy captures: a rule on the baseline probe e_0
    (:func:`rule_fit`) cross-fitted in two folds of the held-out patients (fitted on one
    fold's oracle search returns, run on the other fold's evaluation noise). Returns the
    rule's courses (in the cache's patient order) and the two fitted rules."""
    from rehab_envs.programs.baselines import oracle_family, run_course
    env = make_program(pid)
    fam = {s.name: s for s in oracle_family(env.program.sessions)}
    courses = courses_from_json(data["courses"])
    order = [c.patient_seed for c in courses[next(iter(courses))]]
    e0 = {c.patient_seed: c.probes_pu[0] for c in courses[next(iter(courses))]}
    search = {int(p): r for p, r in data["oracle_search"].items()}
    folds = [order[0::2], order[1::2]]
    out, rules = {}, []
    for k, fit_on in enumerate(folds):
        t, a, b = rule_fit(e0, search, fit_on)
        rules.append(f"fold {k}: {a} if e_0 < {t:.3f} pu else {b}")
        for p in folds[1 - k]:
            out[p] = run_course(env, fam[a] if e0[p] < t else fam[b], p)
    return [out[p] for p in order], rules


def trained_rules(pid: str, data: dict, n_sets: int, n_patients: int) -> tuple[list, list]:
    """The e_0 rule *learned on training patients*: for each of ``n_sets`` disjoint sets
    of ``n_patients`` patients of the ``train`` cohort (the role of a training seed), the
    oracle's search on each patient (his own program, search noise), :func:`rule_fit` on
    the set, then the rule run on the held-out patients (the evaluation's noise). Returns
    the courses per set and the fitted rules."""
    from rehab_envs.programs.baselines import oracle_family, oracle_search, run_course
    env = make_program(pid)
    fam = {s.name: s for s in oracle_family(env.program.sessions)}
    pats = cohort_seeds("train", n_sets * n_patients)
    test = data["key"]["test_seeds"]
    out, rules = [], []
    for k in range(n_sets):
        fit_on = [int(p) for p in pats[k * n_patients:(k + 1) * n_patients]]
        e0, search = {}, {}
        for p in fit_on:
            _, search[p] = oracle_search(env, p)
            env.reset(seed=0, options={"patient_seed": p, "noise_seed": p})
            e0[p] = env.baseline_probe_pu
        t, a, b = rule_fit(e0, search, fit_on)
        rules.append(f"set {k}: {a} if e_0 < {t:.3f} pu else {b}")
        out.append([run_course(env, fam[a] if c.probes_pu[0] < t else fam[b], p)
                    for p, c in zip(test, courses_from_json(data["courses"])["oracle"])])
    return out, rules


def more_test(pid: str, data: dict, runs: list[Path], n_more: int, which: str | None):
    """A check beyond the pre-registered verdict: the runs and the best non-oracle
    baseline (the cache's chosen candidate, not refitted) on ``n_more`` further held-out
    patients (``test`` cohort seeds N ... N + n_more − 1, disjoint from the cache's N).
    Returns the summary of :func:`seeds_summary` against that baseline alone."""
    from rehab_envs.programs.baselines import candidate_baselines, run_course
    from rehab_envs.programs.evaluation import best_baseline
    n = len(data["key"]["test_seeds"])
    seeds = [int(p) for p in cohort_seeds("test", n + n_more)[n:]]
    courses = courses_from_json(data["courses"])
    best = best_baseline(courses)
    pol = next(c for c in candidate_baselines()[best] if c.name == data["chosen"][best])
    env = make_program(pid)
    base = [run_course(env, pol, p) for p in seeds]
    learned = [learned_of_run(r, seeds, which)[0] for r in runs]
    return best, seeds_summary(learned, {best: base}, PROGRAM_MARGIN)


def report(pid: str, data: dict, s: dict, runs: list[str]) -> str:
    ch = data["chosen"]
    rows = [f"### {pid}: {s['n_seeds']} seeds × {s['n_patients']} held-out patients", "",
            "| policy (chosen on the training patients) | mean return | Δ learned − it "
            "[95 % CI] | P(learned better) | Δ per seed | verdict |", "|---|---|---|---|---|---|",
            f"| **learned** ({s['n_seeds']} seeds) | {s['learned_mean']:.4f} "
            f"(seeds: {', '.join(f'{m:.4f}' for m in s['learned_seed_means'])}) | | | | |"]
    for n, r in s["vs"].items():
        rows.append(f"| {n} ({ch.get(n, n)[:60]}) | {s['means'][n]:.4f} | {r['delta']:+.4f} "
                    f"[{r['delta_low']:+.4f}, {r['delta_high']:+.4f}] | {r['p_improve']:.2f} | "
                    + ", ".join(f"{d:+.4f}" for d in s["vs_per_seed"][n])
                    + f" | {r['verdict']} |")
    if "headroom" in s:
        h = s["headroom"]
        rows += ["", f"headroom: oracle − {h['best_baseline']} = {h['delta']:+.4f} "
                 f"[{h['delta_low']:+.4f}, {h['delta_high']:+.4f}], P = {h['p_improve']:.2f}, "
                 f"{h['verdict']}; oracle gap closed {s['oracle_gap_closed']:.2f} (per seed: "
                 + ", ".join(f"{g:.2f}" for g in s["oracle_gap_closed_per_seed"])
                 + f"); beats every baseline: {s['beats_every_baseline']}"]
    rows += [f"runs: {', '.join(runs)}; baselines and oracle: {data['cost']}", ""]
    return "\n".join(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--id", required=True)
    ap.add_argument("--train", type=int, default=4)
    ap.add_argument("--test", type=int, default=24)
    ap.add_argument("--oracle-noises", type=int, default=None)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--runs", type=Path, nargs="*", default=[])
    ap.add_argument("--out", type=Path, default=None, help="append the report to this file")
    ap.add_argument("--which", choices=("best", "final"), default=None,
                    help="the runs' model (default: best if present, as evaluate.py --run)")
    ap.add_argument("--rule", action="store_true",
                    help="also the one-input rule on e_0 (cross-fitted; e0_rule)")
    ap.add_argument("--rule-sets", type=int, default=0,
                    help="also the e_0 rule learned on this many disjoint training sets")
    ap.add_argument("--rule-patients", type=int, default=8,
                    help="training patients per set of --rule-sets")
    ap.add_argument("--more-test", type=int, default=0, metavar="M",
                    help="also the runs vs the best baseline on M further held-out patients "
                         "(a check beyond the pre-registered N; more_test)")
    args = ap.parse_args(argv)
    data = baseline_cache(args.id, args.train, args.test, args.cache, args.oracle_noises)
    courses = courses_from_json(data["courses"])
    print("baselines and oracle:", data["cost"], flush=True)
    for n, cs in courses.items():
        print(f"  {n}: {data['chosen'][n][:80]}: mean return {np.mean(returns(cs)):.4f}")
    if args.rule:
        c0 = time.process_time()
        rc, rules = e0_rule(args.id, data)
        s = seeds_summary([rc], courses, PROGRAM_MARGIN)
        text = report(args.id, data, s, ["e_0 rule: " + "; ".join(rules) +
                                         f" ({time.process_time() - c0:.0f} CPU s)"])
        print(text.replace("**learned**", "**e_0 rule**"), flush=True)
        if args.out:
            with open(args.out.with_name(args.out.stem + "_rule.md"), "a") as f:
                f.write(text.replace("**learned**", "**e_0 rule**") + "\n")
    if args.rule_sets:
        c0 = time.process_time()
        rc, rules = trained_rules(args.id, data, args.rule_sets, args.rule_patients)
        s = seeds_summary(rc, courses, PROGRAM_MARGIN)
        text = report(args.id, data, s, ["e_0 rule learned on training patients: "
                                         + "; ".join(rules) +
                                         f" ({time.process_time() - c0:.0f} CPU s)"])
        text = text.replace("**learned**", "**e_0 rule (train)**")
        print(text, flush=True)
        if args.out:
            with open(args.out.with_name(args.out.stem + "_trained_rule.md"), "a") as f:
                f.write(text + "\n")
    if not args.runs:
        return
    learned, names = [], []
    for run in args.runs:
        cs, cpu, mp = learned_of_run(run, data["key"]["test_seeds"], args.which)
        learned.append(cs)
        names.append(f"{run.name} ({Path(mp).name}, {cpu:.0f} CPU s)")
        print(f"{run}: mean return {np.mean(returns(cs)):.4f} ({cpu:.0f} CPU s)", flush=True)
    s = seeds_summary(learned, courses, PROGRAM_MARGIN)
    text = report(args.id, data, s, names)
    if args.more_test:
        c0 = time.process_time()
        best, m = more_test(args.id, data, args.runs, args.more_test, args.which)
        r = m["vs"][best]
        text += (f"\ncheck on {args.more_test} further held-out patients (test cohort "
                 f"{len(data['key']['test_seeds'])} … {len(data['key']['test_seeds']) + args.more_test - 1}): "
                 f"learned {m['learned_mean']:.4f} vs {best} {m['means'][best]:.4f}: Δ "
                 f"{r['delta']:+.4f} [{r['delta_low']:+.4f}, {r['delta_high']:+.4f}], "
                 f"P = {r['p_improve']:.2f}, {r['verdict']} (per seed: "
                 + ", ".join(f"{d:+.4f}" for d in m["vs_per_seed"][best])
                 + f"; {time.process_time() - c0:.0f} CPU s)\n")
    print(text, flush=True)
    if args.out:
        with open(args.out, "a") as f:
            f.write(text + "\n")
        js = args.out.with_suffix(".json")
        atomic_write_text(js, json.dumps({"summary": s, "runs": names,
                                          "learned": courses_to_json(
                                              {f"seed{k}": c for k, c in enumerate(learned)})},
                                         indent=1, default=float))


if __name__ == "__main__":
    main()
