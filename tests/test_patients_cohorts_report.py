"""Evaluation cohorts (disjoint, reproducible seeds) and the report figures."""
from __future__ import annotations

import numpy as np
import pytest

from rehab_envs.patients import make_patient
from rehab_envs.patients.cohorts import (COHORTS, TRAIN_SEED_RANGE, cohort_names, cohort_of,
                                         cohort_seeds, is_training_seed)
from rehab_envs.patients.report import baseline_variation_figure, population_figure


def test_cohorts_are_reproducible_distinct_and_prefix_stable():
    for name in ("eval", "test"):
        a = cohort_seeds(name, 200)
        assert a == cohort_seeds(name, 200)
        assert len(set(a)) == 200
        assert cohort_seeds(name, 20) == a[:20]
        assert all(isinstance(s, int) for s in a)


def test_held_out_cohorts_are_disjoint_from_training_and_each_other():
    assert set(cohort_names()) >= {"eval", "test", "val", "train"}
    held = {n: cohort_seeds(n, 500) for n in ("eval", "test", "val")}
    for n, seeds in held.items():
        assert all(2 ** 31 <= s < 2 ** 32 for s in seeds)
        assert not any(is_training_seed(s) for s in seeds)
        assert all(cohort_of(s) == n for s in seeds)
    assert not set(held["eval"]) & set(held["test"])
    assert not set(held["eval"]) & set(held["val"]) and not set(held["test"]) & set(held["val"])
    # the ranges themselves do not overlap
    spans = sorted((lo, hi) for n, (lo, hi, _) in COHORTS.items() if n != "train")
    assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:]))
    assert spans[0][0] >= TRAIN_SEED_RANGE[1]
    assert all(is_training_seed(s) for s in cohort_seeds("train", 50))


def test_cohort_gives_the_same_patients_every_run():
    pop = make_patient("moderate")
    seeds = cohort_seeds("eval", 5)
    a = [pop.sample_params(np.random.default_rng(s)) for s in seeds]
    b = [pop.sample_params(np.random.default_rng(s)) for s in seeds]
    assert a == b and len({p.strength for p in a}) == 5


@pytest.mark.parametrize("args, match", [
    (("holdout", 5), r"unknown cohort 'holdout'; allowed: \['eval', 'test', 'train', 'val'\]"),
    (("eval", 0), r"n must be an int in \[1, "),
    (("eval", 2.5), r"n must be an int"),
])
def test_cohort_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        cohort_seeds(*args)


def _rows():
    rng = np.random.default_rng(0)
    pop = make_patient("mixed")
    rows = []
    for seed in cohort_seeds("eval", 30):
        p = pop.sample_params(np.random.default_rng(seed))
        for pol, help_ in (("ct_paper", 1.0), ("learned", 0.5)):
            rows.append({"policy": pol, "patient_seed": seed, "patient_population": "mixed",
                         "rms_error_m": 0.01 * (1 - p.strength) / help_ + 1e-3 * rng.random(),
                         "mean_assist": help_ * (1 - p.strength),
                         **{f"patient_{k}": v for k, v in p.as_dict().items()},
                         "patient_capacity_0": 40 * p.strength})
    return rows


def test_population_figure_from_name_and_from_rows(tmp_path):
    out = population_figure("moderate", tmp_path / "pop.png", n=50)
    assert out.stat().st_size > 5000 and out.read_bytes()[:4] == b"\x89PNG"
    out2 = population_figure(_rows(), tmp_path / "sub" / "pop_rows.png")
    assert out2.stat().st_size > 5000
    assert not list(tmp_path.glob("*.png.tmp")) and not list(tmp_path.glob("tmp*"))


def test_baseline_variation_figure(tmp_path):
    out = baseline_variation_figure(_rows(), tmp_path / "var.png")
    assert out.stat().st_size > 5000 and out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("rows, match", [
    ([], "non-empty list"),
    ([{"policy": "a", "mean_assist": 1.0, "patient_strength": 0.5}], "rms_error"),
    ([{"rms_error_m": 1.0, "mean_assist": 1.0}], "'policy' column"),
    ([{"policy": "a", "rms_error_m": 1.0, "mean_assist": 1.0, "patient_strength": 0.5}] * 2,
     "no numeric patient_\\* column varies"),
])
def test_figures_bad_input(tmp_path, rows, match):
    with pytest.raises(ValueError, match=match):
        baseline_variation_figure(rows, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_population_figure_bad_input(tmp_path):
    with pytest.raises(ValueError, match="not a population"):
        population_figure("peng", tmp_path / "x.png")
    with pytest.raises(ValueError, match="unknown patient"):
        population_figure("nonexistent", tmp_path / "x.png")
    with pytest.raises(ValueError, match="n must be an int >= 2"):
        population_figure("moderate", tmp_path / "x.png", n=1)
