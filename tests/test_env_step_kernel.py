"""The compiled step summary (envs/step_kernel.py) against its Python specification.

``step_outputs`` (what ``AssistEnv.end_step`` runs) must give, bit for bit, what the readable
Python gives: ``summarise_block`` (block statistics, safety events, the patient's voluntary
power, the assistance level, the speed profile), ``reward_terms`` / ``weighted_reward`` and
``AssistEnv._obs``. Checked on random log blocks for the components of every registered id,
with the safety diags, forces and stiffness drawn around their limits so that every kind of
event occurs and does not, at block lengths that exercise numpy's pairwise summation (< 8,
≤ 128, > 128 rows), and on the env's own periods.
"""
from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import rehab_envs  # noqa: F401
from rehab_envs import registry
from rehab_envs.core.simulation import Block
from rehab_envs.envs.reward import reward_terms, weighted_reward
from rehab_envs.envs.step_kernel import (N_OUT, O_ERROR, O_FINITE, O_REWARD, O_SAFETY,
                                         O_TERMS, O_WEIGHTED,
                                         TERM_NAMES, step_constants, step_outputs)
from rehab_envs.metrics import (_LEVEL, _MEANS, _NSPEED, _NSTAT, STAT_NAMES, SummaryRoles,
                                pairwise_sum, summarise_block)

IDS = sorted(registry.ENVS)


@pytest.mark.parametrize("n", [0, 1, 5, 7, 8, 9, 15, 16, 17, 100, 127, 128, 129, 130, 255,
                               256, 257, 1000, 1001, 4099])
def test_pairwise_sum_has_numpys_bits(n):
    # magnitudes 1e-8 … 1e8: the order of the additions shows in the last bits
    rng = np.random.default_rng(n)
    a = rng.standard_normal(n + 3) * 10.0 ** rng.integers(-8, 9, n + 3)
    got = pairwise_sum(a, 3, n)
    assert got == np.sum(a[3:3 + n]), (got, np.sum(a[3:3 + n]))


def test_pairwise_sum_is_not_the_sequential_sum():
    """The bit check above can fail: numpy's order differs from a left-to-right sum here."""
    a = np.random.default_rng(7).standard_normal(1001) * 10.0 ** np.arange(-8, 9).repeat(59)[:1001]
    seq = 0.0
    for v in a:
        seq += v
    assert pairwise_sum(a, 0, 1001) == np.sum(a) != seq


def _random_log(rng, u, n, sl):
    """A log block of ``n`` rows: noise everywhere, forces and diags around the limits."""
    log = rng.uniform(-3.0, 3.0, size=(n, u.layout.width))
    plant, ctrl = u.plant, u.controller
    lim = plant.safety_force_limit
    if lim is not None:      # ‖f_h‖, ‖F_cmd‖ on both sides of the limit, one row exactly at it
        for name in ("f_h", "F_cmd"):
            cols = log[:, sl[name]]
            cols *= (lim * rng.uniform(0.8, 1.2, n) / np.linalg.norm(cols, axis=1))[:, None]
    if ctrl.safety_index is not None:
        log[:, sl["cdiag"].start + ctrl.safety_index] = rng.choice([0.0, 0.5, 0.51, 1.0], n)
    if plant.impedance_limit_n_per_m is not None and ctrl.stiffness_index is not None:
        k = plant.impedance_limit_n_per_m
        log[:, sl["cdiag"].start + ctrl.stiffness_index] = k * rng.choice([0.5, 1.0, 1.01], n)
    return log


def _kernel(u, log, *, t, assist, x_end, xd_end, des, f_meas, blown, outside):
    """step_outputs on ``log`` with the env's constants; (out, obs32, speed, reward)."""
    spec = u.env_spec
    roles = SummaryRoles(u.plant, u.controller, u.patient, spec.error_tolerance, u.layout)
    cfg = step_constants(roles, float(np.linalg.norm(u.plant.human_capacity)), u.task,
                         spec.reward_weights)
    io = np.concatenate([[t, len(log), float(blown), float(outside)], x_end, xd_end, des,
                         assist, f_meas])
    out = np.zeros(N_OUT)
    obs64 = np.zeros(u.observation.size)
    obs = np.zeros(u.observation.size, np.float32)
    speed = np.zeros(len(log) // 10 + 1)
    work = np.zeros(max(len(log), 1))
    r = step_outputs(log, cfg, io, roles.lo, roles.span, out, obs64, obs, speed, work)
    return out, obs, speed, r


@pytest.mark.parametrize("env_id", IDS)
def test_step_kernel_equals_the_python_summary_reward_and_observation(env_id):
    env = gym.make(f"rehab_envs/{env_id}")
    u = env.unwrapped
    sl = u.layout.slices()
    m, k = u.plant.dim, len(u.controller.assist_names)
    rng = np.random.default_rng(sum(map(ord, env_id)))
    lo, span = u.controller.assistance.low, u.controller.assistance.span
    for trial, n in enumerate([1, 3, 8, 100, 100, 129, 300]):
        log = _random_log(rng, u, n, sl)
        assist = lo + rng.uniform(0.0, 1.0, k) * span
        x_end, xd_end = rng.standard_normal(m), rng.standard_normal(m)
        des, f_meas = rng.standard_normal(3 * m), rng.standard_normal(m)
        t = float(rng.uniform(0.0, u.task.duration_s))
        blown, outside = trial == 4, trial == 5
        blk = Block(log, sl, n, n, blown, assist, x_end, xd_end)
        plant = SimpleNamespace(dim=m, contains=lambda x: not outside,
                                safety_force_limit=u.plant.safety_force_limit,
                                impedance_limit_n_per_m=u.plant.impedance_limit_n_per_m)
        ref = summarise_block(blk, plant, u.controller, u.patient, u.error_tolerance)
        out, obs, speed, reward = _kernel(u, log, t=t, assist=assist, x_end=x_end,
                                          xd_end=xd_end, des=des, f_meas=f_meas,
                                          blown=blown, outside=outside)
        L = out.tolist()
        assert L[:_NSTAT] == ref.sums
        assert dict(zip(STAT_NAMES, L[_MEANS:_MEANS + len(STAT_NAMES)])) == ref.stats
        assert int(L[O_SAFETY]) == ref.safety_events
        assert L[_LEVEL] == ref.assist_level
        assert np.array_equal(speed[:int(L[_NSPEED])], ref.speed)
        terms = reward_terms(ref, u.error_tolerance, u._cap)
        r_ref, weighted = weighted_reward(terms, u.weights)
        assert dict(zip(TERM_NAMES, L[O_TERMS:O_TERMS + 4])) == terms
        assert dict(zip(TERM_NAMES, L[O_WEIGHTED:O_WEIGHTED + 4])) == weighted
        assert reward == r_ref == L[O_REWARD]
        # the observation: AssistEnv._obs at the same state, with these stats as the last
        u._last = ref.stats
        st = SimpleNamespace(t=t, f_meas=f_meas, assist=assist)
        assert np.array_equal(obs, u._obs(st, des, x_end, xd_end))
        # info's error at the end (its squares summed in order: np.linalg.norm's BLAS may
        # round differently) and the observation's finiteness
        assert L[O_ERROR] == pytest.approx(np.linalg.norm(des[:m] - x_end), rel=1e-15)
        assert L[O_FINITE] == 1.0
    # a non-finite end state: the observation carries the NaN (the env terminates on it)
    x_end[0] = np.nan
    out, obs, *_ = _kernel(u, log, t=t, assist=assist, x_end=x_end, xd_end=xd_end, des=des,
                           f_meas=f_meas, blown=True, outside=False)
    assert out[O_FINITE] == 0.0 and np.isnan(obs[0]) and np.isfinite(obs[1:]).all()
    # the events of each kind occurred in some block and not in others (the draw reaches them)
    env.close()


@pytest.mark.parametrize("env_id", ["FiveBarRegion-v0", "UHPCT-v0", "NTUHArmAAN-v0"])
def test_safety_events_are_drawn_on_both_sides(env_id):
    """The random blocks above are not all-safe or all-unsafe (else the check is empty)."""
    env = gym.make(f"rehab_envs/{env_id}")
    u = env.unwrapped
    sl = u.layout.slices()
    m = u.plant.dim
    log = _random_log(np.random.default_rng(1), u, 200, sl)
    out, *_ = _kernel(u, log, t=0.0, assist=u.controller.assist_default, x_end=np.zeros(m),
                      xd_end=np.zeros(m), des=np.zeros(3 * m), f_meas=np.zeros(m),
                      blown=False, outside=False)
    events = out[O_SAFETY]
    has_roles = (u.controller.safety_index is not None
                 or u.plant.safety_force_limit is not None)
    assert (0 < events < 200) if has_roles else events == 0
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_env_step_is_the_python_reference_on_every_id(env_id):
    """Through ``env.step``: the reward, its terms, the info's stats and the observation are
    the Python functions' on the period's block (recomputed from the simulation's log)."""
    env = gym.make(f"rehab_envs/{env_id}")
    u = env.unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        sim = u.simulation
        n = sim.n_substeps
        blk = Block(sim._log[:n].copy(), u.layout.slices(), n, n, False, u.assist,
                    *sim.observe()[:2])
        ref = summarise_block(blk, u.plant, u.controller, u.patient, u.error_tolerance)
        r_ref, weighted = weighted_reward(reward_terms(ref, u.error_tolerance, u._cap),
                                          u.weights)
        assert r == r_ref
        assert info["reward_terms"] == weighted
        assert {k: info["metrics"][k] for k in STAT_NAMES} == ref.stats
        x, xd, des = sim.observe()
        assert np.array_equal(obs, u._obs(sim.state, des, x, xd))
        if term or trunc:
            break
    env.close()


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_env_continues_bit_for_bit(how):
    """The compiled step's preallocated inputs (``_io`` and its view) survive a copy: the
    copy's steps are the original's."""
    import copy
    import pickle

    env = gym.make("rehab_envs/FiveBarAAN-v0").unwrapped
    env.reset(seed=5)
    a = np.array([0.3, -0.2], np.float32)
    env.step(a)
    other = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    for _ in range(3):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = other.step(a)
        assert r1 == r2 and np.array_equal(o1, o2)
