"""The residual action mode of the program envs (a zero action *is* the baseline) and the
evaluation over training seeds (rehab_envs/programs)."""
import json

import numpy as np
import pytest

from rehab_envs.programs import make_program
from rehab_envs.programs import baselines as B
from rehab_envs.programs import evaluation as E

SMALL = dict(sessions=3, trials=1, trial_s=2.0)
LAW = {"f": 0.97, "c": 0.3}


class Fixed:
    """A policy that sends the same raw action every session."""

    def __init__(self, a):
        self.a, self.name = float(a), f"action {a}"

    def reset(self):
        pass

    def session(self, env, obs):
        return env.step(np.array([self.a], np.float32))


def _weak_patient(env) -> int:
    """A patient whose greedy-AAN course gives help (so the law is exercised)."""
    for p in range(40):
        c = B.run_course(env, B.GreedyAAN(**LAW), p)
        if max(c.helps) > 0.05:
            return p
    pytest.fail("no patient among 40 got help from greedy AAN")


def test_zero_action_is_the_greedy_aan_baseline_bitwise():
    plain = make_program("RRRAANProgram-v0", **SMALL)
    res = make_program("RRRAANProgram-v0", **SMALL, residual={"law": LAW, "scale": 0.3})
    p = _weak_patient(plain)
    a = B.run_course(plain, B.GreedyAAN(**LAW), p)
    b = B.run_course(res, Fixed(0.0), p)
    assert max(a.helps) > 0.05
    assert (a.probes_pu, a.rewards, a.helps) == (b.probes_pu, b.rewards, b.helps)
    # a non-zero correction changes the help given, in its direction
    up = B.run_course(res, Fixed(1.0), p)
    down = B.run_course(res, Fixed(-1.0), p)
    assert min(up.helps) >= 0.3 - 1e-9 and np.mean(up.helps) > np.mean(a.helps)
    assert np.mean(down.helps) < np.mean(a.helps)


def test_zero_action_is_the_clinical_fade_bitwise_and_a_correction_shifts_every_session():
    plain = make_program("RRRAANProgram-v0", **SMALL)
    res = make_program("RRRAANProgram-v0", **SMALL,
                       residual={"fade": {"a": 0.4, "b": 0.0}, "scale": 0.2})
    a = B.run_course(plain, B.LinearFade(0.4), 4)
    b = B.run_course(res, Fixed(0.0), 4)
    assert (a.probes_pu, a.rewards, a.helps) == (b.probes_pu, b.rewards, b.helps)
    np.testing.assert_allclose(B.run_course(res, Fixed(0.5), 4).helps, [0.5, 0.3, 0.1],
                               atol=1e-6)
    with pytest.raises(ValueError, match="residual fade must be"):
        make_program("RRRAANProgram-v0", residual={"fade": {"a": 0.4}, "scale": 0.2})
    with pytest.raises(ValueError, match="residual fade b must be in"):
        make_program("RRRAANProgram-v0", residual={"fade": {"a": 0.4, "b": 2}, "scale": 0.2})


def test_zero_action_is_the_constant_baseline_bitwise_and_the_offset_is_clipped():
    plain = make_program("RRRAANProgram-v0", **SMALL)
    res = make_program("RRRAANProgram-v0", **SMALL, residual={"help": 0.2, "scale": 0.3})
    a = B.run_course(plain, B.ConstantHelp(0.2), 4)
    b = B.run_course(res, Fixed(0.0), 4)
    assert (a.probes_pu, a.rewards, a.helps) == (b.probes_pu, b.rewards, b.helps)
    np.testing.assert_allclose(B.run_course(res, Fixed(1.0), 4).helps, [0.5] * 3, atol=1e-6)
    np.testing.assert_allclose(B.run_course(res, Fixed(-1.0), 4).helps, [0.0] * 3, atol=1e-6)


def test_baselines_run_their_own_levels_whatever_the_action_mode():
    plain = make_program("RRRAANProgram-v0", **SMALL)
    res = make_program("RRRAANProgram-v0", **SMALL, residual={"help": 0.6, "scale": 0.3})
    for pol in (B.LinearFade(0.4), B.Schedule((0.1, 0.0, 0.3))):
        a, b = B.run_course(plain, pol, 2), B.run_course(res, pol, 2)
        assert (a.probes_pu, a.helps) == (b.probes_pu, b.helps)


@pytest.mark.parametrize("bad", [
    {"help": 0.2}, {"scale": 0.3}, {"help": 1.5, "scale": 0.3}, {"help": 0.2, "scale": 0.0},
    {"help": 0.2, "scale": 2.0}, {"law": {"f": 0.9}, "scale": 0.3},
    {"law": {"f": 1.2, "c": 0.1}, "scale": 0.3}, {"law": LAW, "help": 0.1, "scale": 0.3},
    "greedy"])
def test_bad_residual_names_what_is_allowed(bad):
    with pytest.raises(ValueError, match="residual"):
        make_program("RRRAANProgram-v0", residual=bad)


def test_step_help_refuses_levels_outside_0_1():
    env = make_program("RRRAANProgram-v0", **SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"help level must be in \[0, 1\]"):
        env.step_help(1.5)


def _course(p, rets):
    return B.Course(p, (1.0,) + tuple(1.0 - np.cumsum(rets)), tuple(rets), (0.0,) * len(rets))


def test_seeds_summary_pools_seeds_against_one_baseline_row_and_round_trips_json():
    rng = np.random.default_rng(0)
    pats = list(range(10))
    base = {"best constant": [_course(p, [0.05 + 0.01 * p]) for p in pats],
            "greedy AAN": [_course(p, [0.04 + 0.01 * p]) for p in pats],
            E.ORACLE: [_course(p, [0.07 + 0.01 * p]) for p in pats]}
    learned = [[_course(p, [0.06 + 0.01 * p + 0.001 * rng.standard_normal()]) for p in pats]
               for _ in range(3)]
    s = E.seeds_summary(learned, base)
    assert s["n_seeds"] == 3 and s["n_patients"] == 10
    assert s["best_baseline"] == "best constant"
    assert s["vs"]["best constant"]["delta"] == pytest.approx(0.01, abs=1e-3)
    assert s["vs"]["best constant"]["delta_low"] > 0 and s["beats_every_baseline"]
    assert s["vs"][E.ORACLE]["delta_high"] < 0
    assert s["oracle_gap_closed"] == pytest.approx(0.5, abs=0.05)
    assert len(s["oracle_gap_closed_per_seed"]) == 3
    back = E.courses_from_json(json.loads(json.dumps(E.courses_to_json(base))))
    assert back == base
    with pytest.raises(ValueError, match="not on the baselines' patients"):
        E.seeds_summary([learned[0][::-1]], base)


def test_e0_rule_fit_finds_the_threshold_and_the_two_schedules():
    import sys
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[1])
    if root not in sys.path:
        sys.path.insert(0, root)
    from benchmarks.program_seeds import rule_fit
    e0 = {p: 0.2 + 0.3 * p for p in range(8)}                  # 0.2 … 2.3 pu
    # strong patients (e_0 < 1) do best with "constant 0", weak ones with "constant 0.2"
    search = {p: {"constant 0": 0.1 if e0[p] < 1 else 0.0,
                  "constant 0.2": 0.0 if e0[p] < 1 else 0.1,
                  "constant 0.4": 0.05} for p in e0}
    t, a, b = rule_fit(e0, search, list(e0))
    assert (a, b) == ("constant 0", "constant 0.2")
    assert 0.8 < t < 1.1                                         # between 0.8 and 1.1 pu
    # one best schedule for all: the rule may put everyone on one side
    flat = {p: {"constant 0": 0.0, "constant 0.4": 0.1} for p in e0}
    t, a, b = rule_fit(e0, flat, list(e0))
    assert all((a if e0[p] < t else b) == "constant 0.4" for p in e0)
