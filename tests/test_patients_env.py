"""The patient inside the lead's AssistEnv (slow: compiles the composed loop)."""
from __future__ import annotations

import numpy as np
import pytest

from rehab_envs.envs.assist_env import AssistEnv
from rehab_envs.patients import make_patient
from rehab_envs.patients.cohorts import cohort_seeds

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def env_cls():
    return AssistEnv


def test_env_patient_info_is_the_sampled_patient_and_reproducible(env_cls):
    env = env_cls(patient="moderate")
    seed = cohort_seeds("eval", 1)[0]
    _, info = env.reset(seed=0, options={"patient_seed": seed})
    direct = make_patient("moderate").reset(np.random.default_rng(seed), env.plant, env.task)[2]
    assert info["patient"] == direct and info["patient_seed"] == seed
    obs = []
    for _ in range(2):
        o, _ = env.reset(seed=0, options={"patient_seed": seed})
        traj = [o]
        for _ in range(5):
            o, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
            traj.append(o)
        obs.append(np.array(traj))
    assert np.array_equal(obs[0], obs[1])
    # the observation never carries the hidden parameters: same shape for any patient
    o2, _ = env.reset(seed=0, options={"patient_seed": seed + 1})
    assert o2.shape == obs[0][0].shape


@pytest.mark.parametrize("spec", ["severe", {"strength": 0.5}, "peng"])
def test_env_accepts_patient_specs(env_cls, spec):
    env = env_cls(patient=spec)
    env.reset(seed=1)
    for _ in range(3):
        o, r, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.all(np.isfinite(o)) and np.isfinite(r)
