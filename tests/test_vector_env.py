"""The native vector env equals N single envs bit for bit; the SB3 adapter equals the
DummyVecEnv stack train.py used before (rehab_envs/envs/vector.py, agents/native_vec.py)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import rehab_envs  # noqa: F401
from agents import factory
from agents.native_vec import NativeVecEnv
from rehab_envs import registry
from agents.config import load_config, parse_set_args, with_overrides
from rehab_envs.envs.vector import AssistVectorEnv


def _compare_with_singles(eid: str, n: int, steps: int, seed: int = 11, num_threads=None,
                          **kwargs):
    """Step the vector env (next-step autoreset) and n single envs with the same actions;
    every observation, reward, flag and episode summary must be identical."""
    venv = gym.make_vec(eid, num_envs=n, vectorization_mode="vector_entry_point",
                        num_threads=num_threads, **kwargs)
    singles = [gym.make(eid, **kwargs) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    ref = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs, ref)
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    finished = 0
    for _ in range(steps):
        a = rng.uniform(-1.1, 1.1, (n,) + venv.single_action_space.shape).astype(np.float32)
        o, r, te, tr, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                oi, _ = e.reset()
                ri, tei, tri, ii = 0.0, False, False, None
            else:
                oi, ri, tei, tri, ii = e.step(a[i])
            np.testing.assert_array_equal(o[i], oi)
            assert r[i] == ri and te[i] == tei and tr[i] == tri
            if ii is not None and "episode_metrics" in ii:
                assert info["_episode_metrics"][i]
                for k, v in ii["episode_metrics"].items():
                    assert info["episode_metrics"][k][i] == v, k
                finished += 1
            elif ii is not None:
                assert not info.get("_episode_metrics", np.zeros(n, bool))[i]
        done = te | tr
    venv.close()
    return finished


@pytest.mark.parametrize("eid,threads", [("rehab_envs/FiveBarCT-v0", 2),
                                         ("rehab_envs/NTUHArmAAN-v0", 1)])
def test_vector_env_bitwise_equal_to_single_envs(eid, threads):
    # 3 instances, two full episodes each and the autoresets between them; the mixed
    # population gives the instances patients with different reaction delays, so their
    # memories differ in length (the padded rows of the stacked memory)
    steps = registry.episode_steps(eid.split("/")[1]) * 2 + 3
    assert _compare_with_singles(eid, 3, steps, num_threads=threads) == 6


@pytest.mark.slow
@pytest.mark.parametrize("eid", [f"rehab_envs/{i}" for i in registry.ENVS])
def test_vector_env_bitwise_every_env(eid):
    steps = registry.episode_steps(eid.split("/")[1]) + 2
    assert _compare_with_singles(eid, 2, steps) == 2


@pytest.mark.slow
def test_vector_env_mujoco_backend_equals_single_envs():
    # the MuJoCo backend steps instances one by one through the same code as a single env
    assert _compare_with_singles("rehab_envs/RRRCT-v0", 2, 12, backend="mujoco") == 0


def test_make_vec_defaults_to_the_native_vector_env():
    venv = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=2)
    assert isinstance(venv, AssistVectorEnv)
    assert venv.observation_space.shape == (2,) + venv.single_observation_space.shape
    assert venv.action_space.shape == (2, 1)
    assert venv.max_episode_steps == registry.episode_steps("FiveBarCT-v0")


def test_same_step_autoreset_and_outer_time_limit():
    venv = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=2, autoreset_mode="same_step",
                        max_episode_steps=5)
    single = gym.make("rehab_envs/FiveBarCT-v0", max_episode_steps=5)
    venv.reset(seed=[4, 9])
    single.reset(seed=9)
    a = np.zeros((2, 1), np.float32)
    for k in range(5):
        o, r, te, tr, info = venv.step(a)
        os_, rs, _, trs, _ = single.step(a[1])
    assert tr.all() and not te.any() and trs
    assert r[1] == rs
    # the final observation is the single env's last one; the returned one a fresh episode's
    np.testing.assert_array_equal(info["final_obs"][1], os_)
    assert not np.array_equal(o[1], os_)
    em = info["final_info"]["episode_metrics"]
    assert info["final_info"]["_episode_metrics"].all()
    # truncated from outside after 0.5 s of a 16 s task: not completed, and says so
    assert em["completed"][1] == 0.0
    assert em["duration_s"][1] == pytest.approx(0.5)
    assert venv.envs[1].episode_metrics(completed=False)["completed"] == 0.0


def test_disabled_autoreset_needs_a_masked_reset():
    venv = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=2, autoreset_mode="disabled",
                        max_episode_steps=2)
    venv.reset(seed=0)
    a = np.zeros((2, 1), np.float32)
    venv.step(a)
    _, _, _, tr, _ = venv.step(a)
    assert tr.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(RuntimeError, match=r"instances \[1\]"):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([False, True])})
    venv.step(a)


def test_per_instance_options_and_bad_input():
    venv = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=2)
    _, info = venv.reset(seed=0, options=[{"patient_seed": 5}, {"patient_seed": 7}])
    assert info["patient_seed"].tolist() == [5, 7]
    single = gym.make("rehab_envs/FiveBarCT-v0")
    o1, _ = single.reset(seed=1, options={"patient_seed": 7})
    np.testing.assert_array_equal(venv.reset(seed=0, options=[None, {"patient_seed": 7}])[0][1], o1)
    with pytest.raises(ValueError, match="one dict per instance"):
        venv.reset(options=[{}])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(2, bool)})
    with pytest.raises(ValueError, match="seed must be"):
        venv.reset(seed="a")
    with pytest.raises(ValueError, match="2 rows"):
        venv.step(np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="num_envs"):
        AssistVectorEnv(0, **_kwargs("FiveBarCT-v0"))
    with pytest.raises(ValueError, match="num_threads"):
        AssistVectorEnv(2, num_threads=0, **_kwargs("FiveBarCT-v0"))
    with pytest.raises(ValueError, match="autoreset_mode"):
        AssistVectorEnv(1, autoreset_mode="later", **_kwargs("FiveBarCT-v0"))
    fresh = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=1)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.step(np.zeros((1, 1), np.float32))


def _kwargs(eid):
    return dict(registry.ENVS[eid], registry_id=eid)


@pytest.mark.parametrize("action_mode", ["delta", "absolute"])
def test_native_sb3_adapter_equals_the_dummy_vec_env_stack(action_mode):
    """train.py's native VecEnv gives the transitions of the DummyVecEnv stack (patients
    drawn per instance, delta actions, seeding, autoreset, terminal observations)."""
    cfg = with_overrides(load_config("configs/FiveBarCT-v0.yaml"),
                         parse_set_args([f"train.action_mode={action_mode}"]))
    native = factory.make_vec_env(cfg, "train", 3, seed=5, n_patients=50, native=True)
    dummy = factory.make_vec_env(cfg, "train", 3, seed=5, n_patients=50, native=False)
    assert isinstance(native.venv, NativeVecEnv) and isinstance(dummy, DummyVecEnv)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    n_done = 0
    for _ in range(registry.episode_steps("FiveBarCT-v0") + 5):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        on, rn, dn, infn = native.step(a)
        od, rd, dd, infd = dummy.step(a)
        np.testing.assert_array_equal(on, od)
        np.testing.assert_array_equal(rn, rd)
        np.testing.assert_array_equal(dn, dd)
        for i_n, i_d in zip(infn, infd):
            assert i_n["TimeLimit.truncated"] == i_d["TimeLimit.truncated"]
            if "terminal_observation" in i_d:
                np.testing.assert_array_equal(i_n["terminal_observation"],
                                              i_d["terminal_observation"])
                assert i_n["episode_metrics"] == i_d["episode_metrics"]
                assert i_n["episode"]["l"] == i_d["episode"]["l"]
                assert i_n["episode"]["r"] == pytest.approx(i_d["episode"]["r"], abs=1e-4)
                n_done += 1
    assert n_done == 3
    assert native.get_attr("patient_seed") == dummy.get_attr("patient_seed")
    assert native.env_method("episode_metrics", indices=[0])[0].keys() == \
        dummy.env_method("episode_metrics", indices=[0])[0].keys()


def test_the_vector_env_reads_no_private_name_of_another_object():
    """envs/vector.py drives AssistEnv and BatchSimulation through their public API only:
    every underscored attribute it touches is its own (``self._…``)."""
    import ast
    from pathlib import Path

    import rehab_envs.envs.vector as vector
    tree = ast.parse(Path(vector.__file__).read_text())
    foreign = [f"line {n.lineno}: .{n.attr}" for n in ast.walk(tree)
               if isinstance(n, ast.Attribute) and n.attr.startswith("_")
               and not n.attr.startswith("__")
               and not (isinstance(n.value, ast.Name) and n.value.id == "self")]
    assert not foreign


def _same_infos(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], dict):
            _same_infos(a[k], b[k])
        else:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            if a[k].dtype == object:
                assert all(x is y for x, y in zip(a[k], b[k])), k
            else:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_merged_infos_are_gymnasiums_add_info():
    """The vector env merges the instances' infos key by key; the result is what
    Gymnasium's instance-by-instance ``_add_info`` gives (arrays, dtypes, masks, order),
    including a finished instance's final observation and info and its reset info."""
    venv = gym.make_vec("rehab_envs/FiveBarCT-v0", num_envs=3,
                        vectorization_mode="vector_entry_point", num_threads=1)
    venv.reset(seed=0)
    acts = np.zeros((3, 1), np.float32)
    res = venv.step_instances(acts, np.array([True, False, True]))
    _, reset_info = venv.reset_instance(1, seed=4)
    res[2][4]["episode_metrics"] = {"rms_error_m": 0.1, "completed": 1.0}
    items = [(0, res[0][4]), (1, {"final_obs": res[0][0], "final_info": res[2][4]}),
             (1, reset_info), (2, res[2][4])]
    folded: dict = {}
    for i, info in items:
        folded = venv._add_info(folded, info, i)
    _same_infos(venv._merge_infos(items), folded)
    venv.close()
