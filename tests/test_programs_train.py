"""train.py and evaluate.py on a program id (tiny budgets, a small program through
``--set env.kwargs...``): the training stack makes program envs, the run-level evaluation
dispatches to rehab_envs/programs/evaluation.py and writes its report."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import train  # noqa: E402
from agents import factory  # noqa: E402
from agents.config import config_path, load_config, with_overrides  # noqa: E402

SMALL = ["--set", "env.kwargs={sessions: 2, trials: 1, trial_s: 1.0}",
         "--set", "train.n_envs=1", "--set", "ppo.n_steps=4", "--set", "ppo.batch_size=4",
         "--set", "train.eval_freq=8", "--set", "train.eval_episodes=2",
         "--set", "train.checkpoint_freq=8"]


def test_program_config_builds_dummy_envs_and_refuses_native_or_delta():
    cfg = load_config(config_path("RRRAANProgram-v0"))
    env = factory.make_env(cfg)
    assert type(env.unwrapped).__name__ == "ProgramEnv"
    assert env.unwrapped.env_spec.patient.name == "mixed"
    for bad in ({"train.vec_env": "native"}, {"train.action_mode": "delta"}):
        with pytest.raises(ValueError, match="program env"):
            factory.make_vec_env(with_overrides(cfg, bad), "train", 1, 0, 4)


def test_train_and_evaluate_a_program_run(tmp_path, capsys):
    run = tmp_path / "run"
    # PPO (round 2's learner; the shipped config trains ars: tests/test_program_learner.py)
    assert train.main(["--env", "RRRAANProgram-v0", "--algo", "ppo", "--timesteps", "16",
                       "--out", str(run), *SMALL]) == 0
    assert (run / "final_model.zip").is_file()
    out = tmp_path / "eval"
    assert evaluate.main(["--run", str(run), "--out", str(out), "--episodes", "2",
                          "--set", "evaluate.search_patients=1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["policies"]) == {"learned", "best constant", "clinical fading", "probe law",
                                  "greedy AAN", "oracle"}
    assert set(s["learned_vs"]) == set(s["policies"]) - {"learned"}
    assert "headroom" in s and "oracle_gap_closed" in s
    for name, curve in s["recovery_curves"].items():
        assert len(curve["mean"]) == 3 and curve["mean"][0] == 1.0      # baseline + 2 sessions
    report = (out / "report.md").read_text()
    assert "Fraction of the oracle gap closed" in report and "| greedy AAN |" in report
    assert (out / "recovery_curves.png").stat().st_size > 1000
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 * 2
