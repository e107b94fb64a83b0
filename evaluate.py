"""Evaluate a trained policy against every analytic controller family on held-out patients.

    python evaluate.py --run DIR [--episodes N] [--out DIR] [--model best|final]
                       [--policy module:Object ...] [--video]
    python evaluate.py --reproduce {peng,zhang,chen,mancisidor} --out DIR

``--run``: on the run's plant, task and held-out patients (``cohort_seeds("eval", N)``), each
policy on each patient with the identical env seed (a paired comparison):

- the learned policy of the run (``best_model.zip`` if present, else ``final_model.zip``,
  always with its saved VecNormalize statistics);
- every controller family of ``evaluate.families`` (computed torque, region, AAN) on the same
  plant and task: its paper setting, a constant sweep over its range and its best constant
  setting found on *training* patients (labels ``paper``/``const<i>``/``best_const`` for the
  run's own family, ``<family>_paper`` … for the others);
- ``adaptive``: the assist-as-needed law ``g <- clip(f g + c (e_rms - tol)/tol)`` on the
  run's controller, (f, c) searched on training patients;
- ``user:<Object>`` for each ``--policy module:Object`` (anything with SB3's ``predict``; it
  sees the env's raw observation).

Writes into ``--out`` (default ``DIR/eval``): ``results.csv`` (one row per policy × patient:
return, reward terms, every episode metric with units in the names, the patient's
parameters), ``report.md`` (mean ± 95 % CI, paired win rates and Δ against every baseline and
the strongest one, the searches, a verdict), ``summary.json`` (read by
``benchmarks/suite.py``) and figures: ``pareto.png`` (RMS error vs patient work share),
``paths.png``, ``error_assist.png``, ``metric_bars.png``; with ``--video`` also
``video.mp4`` (the learned policy and the paper's controller side by side on the first
held-out patient, the desired path and the assistance level drawn). ``--out`` is checked
before anything runs. The searches print a line per grid point. The library behind this CLI is :mod:`rehab_envs.evaluation`.

``--reproduce NAME``: runs ``rehab_envs.reproduce.<NAME>.run(out_dir)`` (the paper's own
experiment with the analytic controllers), writes ``reproduction.csv`` and prints it.

Bad input (missing run directory, config or model, mismatched model, a bad ``--policy``)
exits with status 2 and a message naming what is missing and what is expected.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from rehab_envs.io import atomic_write_text  # noqa: E402


def evaluate_run(run_dir: Path, out_dir: Path, episodes: int | None = None,
                 which: str | None = None, policies=(), video: bool = False) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from agents import factory
    from rehab_envs.config import load_config
    from rehab_envs.evaluation import comparison as C
    from rehab_envs.evaluation import figures as F
    from rehab_envs.evaluation import report as R
    from rehab_envs.evaluation.loader import load_user_policy
    from rehab_envs.io import check_output_dir

    check_output_dir(out_dir, "--out")   # before a minute of evaluation, not after
    if video:
        try:
            import moviepy  # noqa: F401
        except ImportError:
            raise ValueError("--video needs MoviePy (pip install moviepy; scripts/setup.sh "
                             "installs it)") from None
    if not run_dir.is_dir():
        raise ValueError(f"--run {run_dir}: no such run directory")
    cfg_path = run_dir / "config.yaml"
    if not cfg_path.is_file():
        raise ValueError(f"--run {run_dir}: no config.yaml in it (not a train.py run directory)")
    cfg = load_config(cfg_path)
    n_eval = episodes if episodes is not None else cfg.evaluate.episodes
    if n_eval < 2:
        raise ValueError(f"--episodes must be >= 2 (a confidence interval needs two), got {n_eval}")
    env = factory.make_env(cfg)
    learned, model_path = factory.load_policy(run_dir, cfg, env, which)
    users = [load_user_policy(spec, env) for spec in policies]
    eval_seeds = factory.patient_seeds("eval", n_eval)
    train_seeds = factory.patient_seeds("train", cfg.evaluate.search_patients)

    comp = C.build_comparison(env, cfg, learned, users, progress=_print)
    t0 = time.perf_counter()
    rows, traces = C.run_comparison(comp, eval_seeds, progress=_print)
    times = dict(search_s=comp.search_s, eval_s=time.perf_counter() - t0)
    summary = C.summary(comp, rows, cfg.env.id, times)

    out_dir.mkdir(parents=True, exist_ok=True)
    R.write_csv(out_dir / "results.csv", rows)
    names = {c.label: c.name for c in comp.candidates}
    key = [c.label for c in comp.candidates if c.kind not in ("constant",)]
    plant = getattr(env.unwrapped, "plant", None)
    coords = ((tuple(plant.coord_names), str(plant.coord_unit)) if plant is not None
              else (("coordinate 1", "coordinate 2"), ""))
    figs = F.make_plots(out_dir, rows, traces, names, cfg, coords, labels=key)
    err_key = next((c for c in R.metric_columns(rows) if c.startswith("rms_error_")), None)
    if err_key and any("patient_work_share" in r for r in rows):
        figs.insert(0, F.pareto_figure(out_dir, rows, comp, err_key))
    extra = F.population_figures(out_dir, rows)
    report = R.build_report(cfg=cfg, run_dir=run_dir, model_path=model_path, comp=comp,
                            rows=rows, summary=summary, eval_seeds=eval_seeds,
                            train_seeds=train_seeds, seed_source=factory.cohort_source(),
                            figs=figs, extra=extra, times=times)
    atomic_write_text(out_dir / "report.md", report)
    atomic_write_text(out_dir / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")
    if video:
        from rehab_envs.evaluation.video import policy_video

        paper = next(c for c in comp.candidates if c.label == "paper")
        path = policy_video(lambda: factory.make_env(cfg, render_mode="rgb_array"),
                            [("learned", learned), (paper.name, paper.policy)], eval_seeds[0],
                            out_dir / "video.mp4")
        print(f"wrote {path} (learned and the paper's controller, held-out patient "
              f"{eval_seeds[0]})")
    env.close()
    print(f"wrote {out_dir / 'results.csv'}, {out_dir / 'report.md'} and {len(figs)} figures "
          f"(searches {times['search_s']:.1f} s, evaluation {times['eval_s']:.1f} s); strongest "
          f"analytic baseline: {summary['strongest_baseline']}")
    return 0


def _print(msg: str) -> None:
    print(msg, flush=True)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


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
    p.add_argument("--video", action="store_true",
                   help="also write video.mp4: the learned policy and the paper's controller "
                        "side by side on the first held-out patient")
    p.add_argument("--policy", action="append", default=[], metavar="MODULE:OBJECT",
                   help="a policy of your own (anything with SB3's predict) joins the "
                        "comparison; repeatable")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        if args.reproduce is not None:
            if args.out is None:
                raise ValueError("--reproduce needs --out DIR")
            if args.policy:
                raise ValueError("--policy needs --run DIR")
            return reproduce(args.reproduce, args.out)
        return evaluate_run(args.run, args.out or args.run / "eval", args.episodes, args.model,
                            args.policy, args.video)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
