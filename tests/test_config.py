"""The typed run config: every field checked on load, errors name the file, key and range."""
from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path

import pytest
import yaml

from agents.config import (Config, config_from_dict, config_to_dict, dump_config, load_config,
                           with_overrides)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))


def _write(tmp_path, data, name="x.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def _sections():
    hints = typing.get_type_hints(Config)
    return {f.name: hints[f.name] for f in dataclasses.fields(Config)}


def _ranged_fields():
    for sec, cls in _sections().items():
        for f in dataclasses.fields(cls):
            meta = f.metadata
            if any(k in meta for k in ("gt", "ge", "lt", "le")):
                yield sec, f.name, dict(meta)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_configs_load_and_list_every_key(path):
    """Every shipped config states every key of env, train, evaluate and of its own
    algorithm's section, and of any other algorithm section it has (a new row of the
    algorithm table needs no edit of the 12 configs)."""
    cfg = load_config(path)
    data = yaml.safe_load(path.read_text())
    required = {"env", "train", "evaluate", cfg.train.algo}
    for sec, cls in _sections().items():
        if sec not in data:
            assert sec not in required, f"{path.name} lacks section {sec}"
            continue
        missing = {f.name for f in dataclasses.fields(cls)} - set(data[sec])
        assert not missing, f"{path.name}: {sec} does not state {sorted(missing)}"
    assert isinstance(cfg, Config)


def test_the_run_config_has_one_section_per_algorithm_of_the_table():
    from agents.algorithms import ALGORITHMS

    assert list(_sections()) == ["env", "train", "select", *ALGORITHMS, "evaluate"]
    for name, row in ALGORITHMS.items():
        assert isinstance(getattr(Config(), name), row.config)
        over = {"train.algo": name}
        if row.programs_only:           # ars: a program learner refuses a single-episode env
            over["env.id"] = "RRRAANProgram-v0"
        assert with_overrides(Config(), over).algo_config() == row.config()
    assert typing.get_type_hints(type(Config().train))["algo"] is str
    assert dataclasses.fields(type(Config().train))[0].metadata["choices"] == tuple(ALGORITHMS)


def test_example_error_message_exactly(tmp_path):
    p = _write(tmp_path, {"ppo": {"learning_rate": -1}})
    with pytest.raises(ValueError) as e:
        load_config(p)
    assert str(e.value) == f"{p}: ppo.learning_rate must be > 0 and <= 1, got -1"


@pytest.mark.parametrize("sec,key,meta", list(_ranged_fields()),
                         ids=[f"{s}.{k}" for s, k, _ in _ranged_fields()])
def test_every_range_is_enforced(tmp_path, sec, key, meta):
    """A value just outside each declared bound is rejected, naming the key and the range."""
    is_int = typing.get_type_hints(_sections()[sec])[key] is int
    bad = []
    if "gt" in meta:
        bad.append(meta["gt"] if is_int else meta["gt"])
    if "ge" in meta:
        bad.append(meta["ge"] - 1 if is_int else meta["ge"] - 1e-6 * max(1, abs(meta["ge"])))
    if "lt" in meta:
        bad.append(meta["lt"])
    if "le" in meta:
        bad.append(meta["le"] + 1 if is_int else meta["le"] * (1 + 1e-6) + 1e-9)
    for v in bad:
        with pytest.raises(ValueError, match=rf"x\.yaml: {sec}\.{key} must be "):
            load_config(_write(tmp_path, {sec: {key: v}}))


def test_unknown_keys_are_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown key ppo\.learnig_rate; allowed keys in ppo: .*learning_rate"):
        load_config(_write(tmp_path, {"ppo": {"learnig_rate": 1e-3}}))
    with pytest.raises(ValueError, match=r"unknown key algorithm; allowed keys: .*'ppo'"):
        load_config(_write(tmp_path, {"algorithm": {}}))


@pytest.mark.parametrize("data,match", [
    ({"train": {"timesteps": "many"}}, r"train\.timesteps must be an integer, got 'many'"),
    ({"train": {"timesteps": 1.5}}, r"train\.timesteps must be an integer"),
    ({"train": {"normalize_obs": 1}}, r"train\.normalize_obs must be true or false"),
    ({"train": {"algo": "dqn"}}, r"train\.algo must be one of \['ppo', 'sac', 'td3', 'recurrent_ppo', 'ars'\], got 'dqn'"),
    ({"env": {"backend": "bullet"}}, r"env\.backend must be one of \['analytic', 'mujoco'\]"),
    ({"env": {"id": "FiveBarXY-v0"}}, r"env\.id must be one of \[.*FiveBarCT-v0"),
    ({"env": {"dt_s": float("nan")}}, r"env\.dt_s must be finite"),
    ({"env": {"reward_weights": {"error": -1.0}}}, r"env\.reward_weights\.error must be >= 0"),
    ({"env": {"reward_weights": {"error": "big"}}}, r"env\.reward_weights\.error must be a number"),
    ({"env": {"action_period_s": 0.0105}}, r"whole multiple of env\.dt_s"),
    ({"ppo": {"net_arch": []}}, r"ppo\.net_arch must be a non-empty list"),
    ({"ppo": {"net_arch": [64, 0]}}, r"ppo\.net_arch entries must be >= 1"),
    ({"ppo": {"batch_size": 4096}}, r"ppo\.batch_size must be <= ppo\.n_steps \* train\.n_envs \(1024\)"),
    ({"train": 3}, r"x\.yaml: train must be a mapping of keys, got int"),
])
def test_bad_values(tmp_path, data, match):
    with pytest.raises(ValueError, match=match):
        load_config(_write(tmp_path, data))


def test_file_level_errors(tmp_path):
    with pytest.raises(ValueError, match="config file not found"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_config(_write(tmp_path, "env: [unclosed"))
    with pytest.raises(ValueError, match="must be a mapping"):
        load_config(_write(tmp_path, "- a\n- b\n"))


def test_empty_file_is_all_defaults(tmp_path):
    assert load_config(_write(tmp_path, "")) == Config()


def test_dump_round_trips(tmp_path):
    cfg = with_overrides(Config(), {"train.seed": 7, "ppo.net_arch": [32], "env.reward_weights": {"a": 2}})
    p = _write(tmp_path, dump_config(cfg))
    assert load_config(p) == cfg
    assert config_from_dict(config_to_dict(cfg)) == cfg


def test_overrides_checked_and_not_mutating():
    base = Config()
    new = with_overrides(base, {"train.timesteps": 123, "train.seed": None})
    assert new.train.timesteps == 123 and base.train.timesteps == Config().train.timesteps
    assert new.train.seed == base.train.seed
    with pytest.raises(ValueError, match=r"^command line: train\.timesteps must be >= 1, got 0$"):
        with_overrides(base, {"train.timesteps": 0})
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.train.seed = 3  # type: ignore[misc]


def test_every_field_has_a_docstring():
    """A docstring (string literal under the field) for every field, CleanRL style."""
    import ast
    import inspect

    import agents.algorithms
    import agents.config
    import rehab_envs.config

    classes = [node for mod in (rehab_envs.config, agents.config, agents.algorithms)
               for node in ast.parse(inspect.getsource(mod)).body]
    assert {"EnvConfig", "EvaluateConfig", "TrainConfig", "PPOConfig", "SACConfig"} <= {
        n.name for n in classes if isinstance(n, ast.ClassDef)}
    for node in classes:
        if isinstance(node, ast.ClassDef) and node.name.endswith("Config"):
            body = node.body
            for i, stmt in enumerate(body):
                if isinstance(stmt, ast.AnnAssign):
                    nxt = body[i + 1] if i + 1 < len(body) else None
                    assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) \
                        and isinstance(nxt.value.value, str), \
                        f"{node.name}.{stmt.target.id} has no docstring"
    assert math.isfinite(Config().ppo.learning_rate)
