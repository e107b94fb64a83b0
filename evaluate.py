"""Evaluate a trained policy against the analytic controllers on held-out patients.

    python evaluate.py --run DIR [--episodes N] [--out DIR] [--model best|final]
    python evaluate.py --reproduce {peng,zhang,chen,mancisidor} --out DIR

``--run``: the learned policy of the run (``best_model.zip`` if present, else
``final_model.zip``, always with its saved VecNormalize statistics), the paper's controller
(assistance at its paper default, e.g. g = 1 for computed torque), a constant-action sweep
over the assistance range, and the best constant setting found by a search on *training*
patients, all on the same held-out patients (``cohort_seeds("eval", N)``), each policy on
each patient with the identical env seed (a paired comparison). Writes into ``--out``
(default ``DIR/eval``):

- ``results.csv``: one row per policy × episode: return, summed reward terms, every
  episode metric the env reports (units in the names, e.g. ``rms_error_m``), and the
  patient's parameters (``patient_*``);
- ``report.md``: mean ± 95 % CI (Student t) per policy and metric, paired win rates of the
  learned policy against each baseline, the best-constant search, and a verdict;
- ``paths.png`` (desired vs actual path of one patient per policy, like Peng et al.'s Fig 5),
  ``error_assist.png`` (error and assistance over time), ``metric_bars.png`` (means with CIs).

``--reproduce NAME``: runs ``rehab_envs.reproduce.<NAME>.run(out_dir)`` (the paper's own
experiment with the analytic controllers), writes ``reproduction.csv`` and prints it.

Bad input (missing run directory, config or model, mismatched model) exits with status 2
and a message naming what is missing and what is expected.
"""
from __future__ import annotations

import argparse
import csv
import importlib
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from rehab_envs.reproduce.common import atomic_write_text  # noqa: E402


# ------------------------------------------------------------------------ statistics
def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the regularised incomplete beta (modified Lentz)."""
    tiny, eps = 1e-300, 1e-15
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbeta = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    front = math.exp(lbeta + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """CDF of Student's t with ``df`` degrees of freedom."""
    tail = 0.5 * betainc(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: float) -> float:
    """Inverse of :func:`t_cdf` by bisection (|error| < 1e-10)."""
    if not (0.0 < p < 1.0) or df <= 0:
        raise ValueError(f"t_quantile needs 0 < p < 1 and df > 0, got p={p}, df={df}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10:
            break
    return 0.5 * (lo + hi)


def mean_ci(values, level: float = 0.95) -> tuple[float, float, int]:
    """``(mean, half-width of the t-interval, n)`` of the finite values (NaN if n < 2)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    n = v.size
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(v[0]), math.nan, 1
    half = t_quantile(0.5 + level / 2, n - 1) * float(np.std(v, ddof=1)) / math.sqrt(n)
    return float(v.mean()), half, n


def win_rate(a, b) -> float:
    """Fraction of pairs with ``a > b`` (ties count one half)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.mean((a > b) + 0.5 * (a == b)))


# ---------------------------------------------------------------------- file helpers
def write_csv(path: Path, rows: list[dict]) -> None:
    """CSV with the union of the rows' keys (first-seen order); written atomically."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, restval="", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def save_figure(fig, path: Path) -> None:
    """PNG written whole or not at all."""
    from agents.callbacks import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())


# ------------------------------------------------------------------------ evaluation
def metric_columns(rows: list[dict]) -> list[str]:
    """Numeric result columns (return, reward terms, env metrics), patient_* excluded."""
    skip = {"policy", "episode", "patient_seed", "terminated"}
    cols: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k in skip or k.startswith("patient_") or k in cols:
                continue
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                cols.append(k)
    return cols


def evaluate_run(run_dir: Path, out_dir: Path, episodes: int | None, which: str | None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from agents import baselines as B
    from agents.factory import cohort_source, load_policy, make_env, patient_seeds
    from rehab_envs.config import load_config

    if not run_dir.is_dir():
        raise ValueError(f"--run {run_dir}: no such run directory")
    cfg_path = run_dir / "config.yaml"
    if not cfg_path.is_file():
        raise ValueError(f"--run {run_dir}: no config.yaml in it (not a train.py run directory)")
    cfg = load_config(cfg_path)
    n_eval = episodes if episodes is not None else cfg.evaluate.episodes
    if n_eval < 2:
        raise ValueError(f"--episodes must be >= 2 (a confidence interval needs two), got {n_eval}")
    env = make_env(cfg)
    learned, model_path = load_policy(run_dir, cfg, env, which)
    eval_seeds = patient_seeds("eval", n_eval)
    train_seeds = patient_seeds("train", cfg.evaluate.search_patients)
    t0 = time.perf_counter()

    print(f"best-constant search on {len(train_seeds)} training patients ...")
    best_const, search_table = B.search_best_constant(env, train_seeds, cfg.evaluate.search_points)
    t_search = time.perf_counter() - t0
    policies = [("learned", learned), ("paper", B.paper_baseline(env))]
    policies += [(f"const{i}", p) for i, p in enumerate(B.constant_sweep(env, cfg.evaluate.sweep_points))]
    policies.append(("best_const", best_const))

    rows, traces = [], {}
    for label, pol in policies:
        eps = B.evaluate_policy_on(env, pol, eval_seeds, record_first=True)
        traces[label] = eps[0].trace
        for i, e in enumerate(eps):
            rows.append({"policy": label, "episode": i, **e.values})
        print(f"  {label:12s} {pol.name}: mean return "
              f"{np.mean([e.values['episode_return'] for e in eps]):.4g}")
    t_eval = time.perf_counter() - t0 - t_search

    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(out_dir / "results.csv", rows)
    names = {label: pol.name for label, pol in policies}
    plant = getattr(env.unwrapped, "plant", None)
    coords = (tuple(getattr(plant, "coord_names", ("coordinate 1", "coordinate 2"))),
              str(getattr(plant, "coord_unit", "")))
    figs = make_plots(out_dir, rows, traces, names, cfg, coords)
    extra = population_figures(out_dir, rows)
    paper = policies[1][1]
    report = build_report(cfg, run_dir, model_path, rows, names, search_table, best_const,
                          paper.physical, eval_seeds, train_seeds, cohort_source(), figs,
                          extra, dict(search_s=t_search, eval_s=t_eval))
    atomic_write_text(out_dir / "report.md", report)
    env.close()
    print(f"wrote {out_dir / 'results.csv'}, {out_dir / 'report.md'} and {len(figs)} figures "
          f"(search {t_search:.1f} s, evaluation {t_eval:.1f} s)")
    return 0


def _short(label: str, names: dict) -> str:
    n = names[label]
    if label == "learned":
        return "learned"
    if label == "best_const":
        return n.split(" (")[0]
    return n


def make_plots(out_dir: Path, rows, traces, names, cfg, coords) -> list[str]:
    import matplotlib.pyplot as plt

    labels = list(names)
    cnames, unit = coords
    cnames = tuple(cnames) + ("coordinate 1", "coordinate 2")[len(cnames):]
    written = []
    # desired vs actual path of the first held-out patient, one panel per policy
    n = len(labels)
    cols = min(n, 4)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 3.2 * nrows), squeeze=False)
    for ax, label in zip(axes.flat, labels):
        tr = traces.get(label)
        x = np.array(tr["x"]) if tr else np.empty((0, 0))
        xd = np.array(tr["x_des"]) if tr else np.empty((0, 0))
        if x.ndim == 2 and x.shape[1] >= 2:
            ax.plot(xd[:, 0], xd[:, 1], "k--", lw=1, label="desired")
            ax.plot(x[:, 0], x[:, 1], "C0", lw=1, label="actual")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{cnames[0]} ({unit})")
            ax.set_ylabel(f"{cnames[1]} ({unit})")
        elif x.ndim == 2 and x.shape[1] == 1:
            t = np.array(tr["t_s"])
            ax.plot(t, xd[:, 0], "k--", lw=1, label="desired")
            ax.plot(t, x[:, 0], "C0", lw=1, label="actual")
            ax.set_xlabel("t (s)")
            ax.set_ylabel(f"{cnames[0]} ({unit})")
        ax.set_title(_short(label, names), fontsize=8)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(f"{cfg.env.id}: desired (dashed) vs actual path, first held-out patient",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, out_dir / "paths.png")
    plt.close(fig)
    written.append("paths.png")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ekey = None
    for i, label in enumerate(labels):
        tr = traces.get(label)
        if not tr:
            continue
        ekey = ekey or tr.get("error_key")
        t = np.array(tr["t_s"])
        err = np.maximum(np.asarray(tr["error"], float), 1e-7)  # log axis: the start dominates
        a1.plot(t, err, color=f"C{i % 10}", lw=1, label=_short(label, names))
        assist = np.array(tr["assist"])
        if assist.ndim == 2:
            a2.plot(t, assist[:, 0], color=f"C{i % 10}", lw=1)
    a1.set_yscale("log")
    a1.set_ylabel(f"{ekey or 'error'} (log)")
    a1.legend(fontsize=6, ncol=2)
    a2.set_ylabel("assistance (first parameter, physical)")
    a2.set_xlabel("t (s)")
    a1.set_title("tracking error and assistance over time, first held-out patient", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out_dir / "error_assist.png")
    plt.close(fig)
    written.append("error_assist.png")

    metrics = metric_columns(rows)
    k = len(metrics)
    cols = min(k, 4)
    nrows = max(math.ceil(k / cols), 1)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.4 * cols, 2.8 * nrows), squeeze=False)
    for ax, mname in zip(axes.flat, metrics):
        means, halves = [], []
        for label in labels:
            m, h, _ = mean_ci([r.get(mname) for r in rows if r["policy"] == label])
            means.append(m)
            halves.append(0.0 if not np.isfinite(h) else h)
        ax.bar(range(len(labels)), means, yerr=halves, capsize=2,
               color=[f"C{i % 10}" for i in range(len(labels))])
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels([_short(lb, names) for lb in labels], rotation=70, fontsize=6)
        ax.set_title(mname, fontsize=8)
    for ax in list(axes.flat)[k:]:
        ax.axis("off")
    fig.suptitle("mean ± 95 % CI over held-out patients", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out_dir / "metric_bars.png")
    plt.close(fig)
    written.append("metric_bars.png")
    return written


def population_figures(out_dir: Path, rows) -> list[str]:
    """Figures of ``rehab_envs.patients.report`` if that module provides them.

    Returns lines for the report: what was drawn, or why it was not (never silent).
    """
    lines = []
    try:
        rep = importlib.import_module("rehab_envs.patients.report")
    except ImportError as e:
        return [f"Patient-population figures not available: rehab_envs.patients.report "
                f"could not be imported ({e})."]
    for fname, out in (("population_figure", "population.png"),
                       ("baseline_variation_figure", "baseline_variation.png")):
        fn = getattr(rep, fname, None)
        if fn is None:
            lines.append(f"`{fname}` not available: rehab_envs.patients.report has no such function.")
            continue
        try:
            fn(rows, out_dir / out)
            lines.append(f"![{fname}]({out})")
        except Exception as e:  # report the failure, do not hide it
            lines.append(f"`{fname}` failed: {type(e).__name__}: {e}")
    return lines


def _num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
        and np.isfinite(v)


def _fmt(m, h) -> str:
    if not np.isfinite(m):
        return "—"
    if not np.isfinite(h):
        return f"{m:.4g}"
    return f"{m:.4g} ± {h:.2g}"


def build_report(cfg, run_dir, model_path, rows, names, search_table, best_const, paper_physical,
                 eval_seeds, train_seeds, seed_source, figs, extra, times) -> str:
    labels = list(names)
    metrics = metric_columns(rows)
    by = {lb: [r for r in rows if r["policy"] == lb] for lb in labels}
    L = [f"# Evaluation: {cfg.env.id} ({cfg.train.algo.upper()})", ""]
    L += [f"- run: `{run_dir}`; learned model: `{model_path.name}`",
          f"- environment: `{cfg.env.id}`, patient population `{cfg.env.patient}`, backend "
          f"`{cfg.env.backend}`",
          f"- {len(eval_seeds)} held-out patients (seeds {eval_seeds[0]} … {eval_seeds[-1]}), "
          f"the same patient and env seed for every policy (paired); seeds from {seed_source}",
          f"- best constant searched on {len(train_seeds)} training patients "
          f"(seeds {train_seeds[0]} … {train_seeds[-1]}), by mean return",
          f"- wall time: search {times['search_s']:.1f} s, evaluation {times['eval_s']:.1f} s", ""]
    L += ["## Policies", "", "| label | policy |", "|---|---|"]
    L += [f"| {lb} | {names[lb]} |" for lb in labels]
    L += ["", "## Mean ± 95 % CI (Student t, n − 1 dof) over held-out patients", ""]
    L += ["| metric | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for m in metrics:
        cells = [_fmt(*mean_ci([r.get(m) for r in by[lb]])[:2]) for lb in labels]
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    L += ["", "`episode_return` is the env's reward summed over the episode (what the policy "
          "maximises); `reward_<term>` are its named terms; the other columns are the env's "
          "episode metrics (units in the names).", ""]
    # paired comparison: return (win rate), then every metric (paired differences)
    L += ["## Learned policy vs each baseline, paired on the same patients", "",
          "Win rate: fraction of patients on which the learned policy's return is higher "
          "(ties count ½). Δ = learned − baseline: mean ± 95 % CI of the paired differences.",
          "", "| baseline | win rate (return) | Δ return |", "|---|---|---|"]
    mine = {r["patient_seed"]: r for r in by["learned"]}
    verdict_rows, deltas = {}, {}
    for lb in labels[1:]:
        pairs = [(mine[b["patient_seed"]], b) for b in by[lb] if b["patient_seed"] in mine]
        ra = [a["episode_return"] for a, _ in pairs]
        rb = [b["episode_return"] for _, b in pairs]
        wr = win_rate(ra, rb)
        dm, dh, _ = mean_ci(np.subtract(ra, rb))
        terms = {m: deltas_term(pairs, m) for m in metrics if m.startswith("reward_")}
        verdict_rows[lb] = (wr, dm, dh, terms)
        L.append(f"| {lb} | {wr:.2f} | {_fmt(dm, dh)} |")
        for m in metrics:
            d = [a[m] - b[m] for a, b in pairs
                 if _num(a.get(m)) and _num(b.get(m))]
            deltas[(m, lb)] = mean_ci(d)[:2]
    L += ["", "Paired differences of every metric (learned − baseline):", "",
          "| metric | " + " | ".join(labels[1:]) + " |", "|---|" + "---|" * (len(labels) - 1)]
    for m in metrics:
        if m == "episode_return":
            continue
        L.append(f"| {m} | " + " | ".join(_fmt(*deltas[(m, lb)]) for lb in labels[1:]) + " |")
    L += ["", "## Best-constant search on training patients", "",
          "| setting | mean return (training patients) |", "|---|---|"]
    for alpha, score in search_table:
        L.append(f"| α = {alpha:.4g} | {score:.4g} |")
    L += ["", f"Chosen: {best_const.name} (α is the fraction of each assistance parameter's "
          f"range, all moved together).", ""]
    L += ["## Verdict", ""]
    same = bool(np.allclose(best_const.physical, paper_physical))
    L += [verdict(verdict_rows, names, same)]
    L += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    L += ["", "## Patient population", ""] + extra + [""]
    return "\n".join(L)


def deltas_term(pairs, m) -> float:
    d = [a[m] - b[m] for a, b in pairs if _num(a.get(m)) and _num(b.get(m))]
    return float(np.mean(d)) if d else math.nan


def verdict(verdict_rows: dict, names: dict, same: bool = False) -> str:
    """One honest paragraph from the paired return differences (``same``: the best constant
    is the paper's setting, so it is reported once)."""
    out = []
    for lb in (("best_const",) if same else ("best_const", "paper")):
        if lb not in verdict_rows:
            continue
        wr, dm, dh, terms = verdict_rows[lb]
        who = f"the {names[lb]}"
        finite = {k: v for k, v in terms.items() if np.isfinite(v)}
        if finite and np.isfinite(dm) and dm != 0:
            k = max(finite, key=lambda t: abs(finite[t]))
            why = f" (largest part: {k}, Δ = {finite[k]:.3g})"
        else:
            why = ""
        if not np.isfinite(dh):
            out.append(f"Against {who}: too few patients for an interval (Δ return {dm:.4g}).")
        elif dm - dh > 0:
            out.append(f"The learned policy earns a higher return than {who} "
                       f"(Δ = {dm:.4g} ± {dh:.2g}, win rate {wr:.2f}){why}: the difference "
                       f"is significant at 95 %.")
        elif dm + dh < 0:
            out.append(f"The learned policy earns a LOWER return than {who} "
                       f"(Δ = {dm:.4g} ± {dh:.2g}, win rate {wr:.2f}){why}: it does not beat "
                       f"this baseline.")
        else:
            out.append(f"The learned policy is not distinguishable at 95 % from {who} "
                       f"(Δ = {dm:.4g} ± {dh:.2g}, win rate {wr:.2f}){why}.")
        if np.isfinite(dm) and dm != 0 and (wr - 0.5) * dm < 0:
            out.append(f"Mean and win rate disagree against the {names[lb]}: "
                       f"{'it wins on most patients but loses more on a few' if wr > 0.5 else 'it loses on most patients while the baseline does much worse on a few'} "
                       f"- look at the per-patient rows in results.csv.")
    if same:
        out.append("(The best constant found on training patients is the paper's own setting.)")
    out.append("Return is the training objective (the env's weighted reward terms); whether "
               "a higher return is clinically better depends on those weights — read the "
               "per-metric differences above before drawing conclusions.")
    return " ".join(out)


# ---------------------------------------------------------------------- reproduction
def reproduce(name: str, out_dir: Path) -> int:
    from rehab_envs.reproduce import PAPERS
    from rehab_envs.reproduce.common import COLUMNS, write_reproduction

    if name not in PAPERS:
        raise ValueError(f"--reproduce {name!r}: unknown paper; allowed: {sorted(PAPERS)}")
    try:
        mod = importlib.import_module(PAPERS[name])
    except ModuleNotFoundError as e:
        if e.name == PAPERS[name]:
            raise ValueError(f"--reproduce {name}: {PAPERS[name]} is not implemented yet") from None
        raise
    import matplotlib

    matplotlib.use("Agg")
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = mod.run(out_dir)
    path = write_reproduction(rows, out_dir)
    table = [list(COLUMNS)] + [
        [r.paper, r.quantity, "" if r.paper_value is None else f"{r.paper_value:.6g}",
         f"{r.simulated_value:.6g}", r.unit, r.status] for r in rows]
    widths = [max(len(str(row[i])) for row in table) for i in range(len(COLUMNS))]
    for row in table:
        print(" | ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())
    print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
    return 0


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--run", type=Path, help="run directory written by train.py")
    g.add_argument("--reproduce", metavar="PAPER",
                   help="reproduce a paper's own experiment (peng, zhang, chen, mancisidor)")
    p.add_argument("--episodes", type=int, help="held-out patients (default: evaluate.episodes)")
    p.add_argument("--out", type=Path, help="output directory (default: RUN/eval)")
    p.add_argument("--model", choices=("best", "final"),
                   help="which learned model (default: best if present, else final)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        if args.reproduce is not None:
            if args.out is None:
                raise ValueError("--reproduce needs --out DIR")
            return reproduce(args.reproduce, args.out)
        return evaluate_run(args.run, args.out or args.run / "eval", args.episodes, args.model)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
