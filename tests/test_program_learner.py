"""The program learner (``train.algo: ars``, agents/program_search.py): a zero policy is the
residual's baseline bitwise, the candidates of an update share patients and noise (common
random numbers), save -> load keeps the actions, a resumed run is the uninterrupted one,
bad settings are refused by name, and the search improves a toy objective."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import train  # noqa: E402
from agents import factory  # noqa: E402
from agents import program_search as PS  # noqa: E402
from agents.config import config_path, load_config, with_overrides  # noqa: E402
from rehab_envs.programs import baselines as B  # noqa: E402
from rehab_envs.programs import make_program  # noqa: E402
from rehab_envs.programs.evaluation import learned_courses  # noqa: E402

LAW = {"f": 0.97, "c": 0.3}
SMALL = dict(sessions=2, trials=1, trial_s=1.0)
TINY = ["--set", "env.kwargs={sessions: 2, trials: 1, trial_s: 1.0, "
        "residual: {law: {f: 0.97, c: 0.3}, scale: 0.3}}",
        "--set", "ars.n_directions=1", "--set", "ars.top_directions=1",
        "--set", "ars.patients_per_update=2", "--set", "train.eval_episodes=2",
        "--set", "train.eval_freq=8", "--set", "train.checkpoint_freq=4"]


def _section(**kw):
    base = dict(features=["bias", "log_e0", "progress"], n_directions=2, top_directions=2,
                patients_per_update=3, step_size=0.3, exploration_std=0.3)
    return SimpleNamespace(**{**base, **kw})


def test_zero_policy_is_greedy_aan_bitwise_on_a_patient_the_law_helps():
    small = dict(sessions=3, trials=1, trial_s=2.0)     # long enough for the law to act
    plain = make_program("RRRAANProgram-v0", **small)
    res = make_program("RRRAANProgram-v0", **small, residual={"law": LAW, "scale": 0.3})
    pol = PS.LinearProgramPolicy(("bias", "log_e0", "progress"))
    for p in range(40):
        a = B.run_course(plain, B.GreedyAAN(**LAW), p)
        if max(a.helps) > 0.05:
            break
    else:
        pytest.fail("no patient among 40 got help from greedy AAN")
    (b,) = learned_courses(res, pol, [p])
    assert (a.probes_pu, a.rewards, a.helps) == (b.probes_pu, b.rewards, b.helps)
    # and a non-zero policy changes the course (the weights reach the env)
    pol.weights = np.array([1.0, 0.0, 0.0])
    (c,) = learned_courses(res, pol, [p])
    assert np.mean(c.helps) > np.mean(a.helps)


def test_candidates_of_one_update_see_the_same_patients_and_noise_and_the_set_rotates():
    env = make_program("RRRAANProgram-v0", **SMALL, residual={"law": LAW, "scale": 0.3})
    pool = factory.patient_seeds("train", 50)
    ars = PS.ARS(env, _section(), seed=3, pool=pool)
    seen = []
    orig = env.reset

    def spy(*, seed=None, options=None):
        seen.append((options["patient_seed"], options["noise_seed"]))
        return orig(seed=seed, options=options)

    env.reset = spy
    state = PS.ARSState(np.zeros(3))
    state, rec = ars.step(state)
    m = 3
    chunks = [seen[i:i + m] for i in range(0, len(seen), m)]
    assert len(chunks) == 4 and all(c == chunks[0] for c in chunks)      # 2 directions x ±
    assert len({p for p, _ in chunks[0]}) == m and all(p in pool for p, _ in chunks[0])
    first = chunks[0]
    seen.clear()
    ars.step(state)
    assert seen[:m] != first and seen[:m] == seen[m:2 * m]              # rotates, still paired
    # the plan is a function of (seed, update) only
    a, b = PS.update_plan(3, 0, pool, 2, 3, 3), PS.update_plan(3, 0, pool, 2, 3, 3)
    assert a.patients == b.patients and a.noises == b.noises
    np.testing.assert_array_equal(a.directions, b.directions)
    assert rec["timesteps"] == 4 * m * 2 and state.programs == 4 * m


class _Toy(gym.Env):
    """A one-session 'program' whose best action is a known function of e_0: return =
    1 − (a − (0.5 log2 e_0 + 0.2))², e_0 drawn from the patient seed."""

    observation_space = gym.spaces.Box(-10, 10, (30,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        self.e0 = float(2.0 ** np.random.default_rng(options["patient_seed"]).uniform(-1.5, 1.5))
        obs = np.zeros(30, np.float32)
        obs[0] = self.e0
        return obs, {}

    def step(self, action):
        target = 0.5 * math.log2(self.e0) + 0.2
        r = 1.0 - (float(action[0]) - target) ** 2
        return np.zeros(30, np.float32), r, False, True, {}


def test_the_search_improves_a_toy_objective():
    env = _Toy()
    ars = PS.ARS(env, _section(features=["bias", "log_e0"], patients_per_update=8,
                               step_size=0.05, exploration_std=0.1), seed=0, pool=range(100))
    state = PS.ARSState(np.zeros(2))
    val = list(range(1000, 1020))
    before = PS.validation_return(env, ars.policy, state.weights, val)
    for _ in range(300):     # steps of ~0.05: it ends within about a step of the optimum
        state, _ = ars.step(state)
    after = PS.validation_return(env, ars.policy, state.weights, val)
    assert after > before + 0.05
    np.testing.assert_allclose(state.weights, [0.2, 0.5], atol=0.1)


def test_train_save_load_evaluate_and_resume_is_the_uninterrupted_run(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    args = ["--env", "RRRAANProgram-v0", *TINY]
    assert train.main([*args, "--timesteps", "24", "--out", str(full)]) == 0
    files = {p.name for p in full.iterdir()}
    assert {"best_model.zip", "best_model.json", "final_model.zip", "final_model.json",
            "config.yaml", "command.txt", "evaluations.csv", "updates.csv",
            "train_summary.json", "checkpoints"} <= files
    summary = json.loads((full / "train_summary.json").read_text())
    assert summary["algo"] == "ars" and summary["timesteps"] == 24 and summary["updates"] == 3
    # save -> load -> the same actions as the saved weights give
    cfg = load_config(full / "config.yaml")
    env = factory.make_env(cfg)
    pol, path = factory.load_policy(full, cfg, env, "final")
    data = PS.read_model(path)
    assert factory.saved_timesteps(path) == 24
    w = np.array(data["weights"])
    assert np.any(w != 0)
    obs, _ = env.reset(seed=0, options={"patient_seed": 5, "noise_seed": 5})
    for k in range(2):
        a, _ = pol.predict(obs)
        assert a[0] == np.float32(np.clip(w @ pol.phi(obs), -1, 1))
        obs, *_ = env.step(a)
    # killed after 2 updates, resumed to 24 sessions: the same weights, history and best
    assert train.main([*args, "--timesteps", "16", "--out", str(part)]) == 0
    assert train.main(["--resume", str(part), "--timesteps", "24"]) == 0
    for name in ("final_model.zip", "best_model.zip"):
        a, b = PS.read_model(full / name), PS.read_model(part / name)
        assert a["weights"] == b["weights"] and a["num_timesteps"] == b["num_timesteps"]
    assert (full / "evaluations.csv").read_text() == (part / "evaluations.csv").read_text()
    assert (full / "updates.csv").read_text() == (part / "updates.csv").read_text()
    # evaluate.py --run takes an ARS run like any other
    out = tmp_path / "eval"
    assert evaluate.main(["--run", str(full), "--out", str(out), "--episodes", "2",
                          "--set", "evaluate.search_patients=1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "learned" in s["policies"] and "oracle_gap_closed" in s


def test_a_damaged_or_foreign_model_is_refused_by_name(tmp_path):
    p = tmp_path / "best_model.zip"
    p.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="best_model.zip: cannot load as an ARS model"):
        PS.read_model(p)
    PS.save_model(p, PS.LinearProgramPolicy(("bias",)), np.array([0.5]), 6)
    assert PS.read_model(p)["weights"] == [0.5]
    cfg = with_overrides(load_config(config_path("RRRAANProgram-v0")),
                         {"ars.features": ["bias", "e0"]})
    with pytest.raises(ValueError, match="features"):
        PS.load_policy(tmp_path, cfg, None, "best")
    with pytest.raises(ValueError, match="weights must be 2 finite"):
        PS.LinearProgramPolicy(("bias", "e0"), np.array([1.0, np.nan]))


@pytest.mark.parametrize("override, match", [
    ({"ars.n_directions": 0}, "ars.n_directions must be >= 1"),
    ({"ars.features": ["bias", "hidden_state"]}, "ars.features"),
    ({"ars.features": ["bias", "bias"]}, "must not repeat"),
    ({"ars.top_directions": 3}, "ars.top_directions must be <= ars.n_directions"),
    ({"ars.step_size": 0.0}, "ars.step_size must be > 0"),
    ({"ars.patients_per_update": 20, "train.train_patients": 10},
     "ars.patients_per_update must be <="),
    ({"env.id": "RRRAAN-v0", "env.kwargs": {}}, "trains program envs only"),
])
def test_bad_ars_settings_are_refused_naming_the_key(override, match):
    cfg = load_config(config_path("RRRAANProgram-v0"))
    with pytest.raises(ValueError, match=match):
        with_overrides(cfg, override)


def test_ars_refuses_a_training_action_mode(tmp_path, capsys):
    assert train.main(["--env", "RRRAANProgram-v0", *TINY, "--set", "train.action_mode=residual",
                       "--set", "train.residual_law=[0.97,0.3]", "--timesteps", "4",
                       "--out", str(tmp_path / "r")]) == 2
    assert "train.action_mode: absolute" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("pid", ["RRRAANProgram-v0", "UHPCTProgram-v0",
                                 "NTUHArmAANProgram-v0", "FiveBarRegionProgram-v0"])
def test_every_program_config_trains_ars_from_its_best_baseline(pid):
    cfg = load_config(config_path(pid))
    assert cfg.train.algo == "ars" and cfg.train.eval_episodes >= 16
    assert cfg.train.eval_at_start and cfg.env.kwargs.get("residual") is not None
    env = factory.make_env(cfg)
    pol = PS.LinearProgramPolicy(tuple(cfg.ars.features))
    obs, _ = env.reset(seed=0, options={"patient_seed": 1, "noise_seed": 1})
    assert pol.predict(obs)[0][0] == 0.0     # the untrained policy: the residual's baseline
