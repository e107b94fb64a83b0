"""The one typed configuration of a training / evaluation run (``configs/*.yaml``).

A config is a frozen :class:`Config` made of one frozen dataclass per YAML section: ``env``
and ``evaluate`` (the package's :class:`rehab_envs.config.EnvConfig` and
:class:`~rehab_envs.config.EvaluateConfig`), ``train`` (:class:`TrainConfig`), ``select``
(:class:`SelectConfig`: how the best model is chosen; optional in a file, as the
sections of algorithms a config does not use are) and one section per row of the
algorithm table (:data:`agents.algorithms.ALGORITHMS`: ``ppo``, ``sac``, ``td3``, …), in
the YAML's order env, train, select, the algorithms, evaluate. Every field has a type, a
default, a docstring and, where it matters, an allowed range; :func:`load_config` checks all of them and raises
``ValueError("configs/x.yaml: ppo.learning_rate must be > 0, got -1")`` naming the file,
the key and what is allowed. Unknown keys are errors too (a typo must not silently fall
back to a default). Command-line overrides go through the same checks
(:func:`with_overrides`); nothing mutates a config at run time.

The resolved config of a run is written next to it as YAML (:func:`dump_config`), so that
evaluation and ``train.py --resume`` rebuild exactly the same environment. The shipped
configs (one per registered id, :func:`config_path`) live in the repository's ``configs/``
and inside an installed wheel (package data).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rehab_envs import config as base
from rehab_envs.config import EnvConfig, EvaluateConfig, setting

from .algorithms import ALGORITHMS


@dataclass(frozen=True)
class TrainConfig:
    """How ``train.py`` runs."""

    algo: str = setting("ppo", choices=tuple(ALGORITHMS))
    """Algorithm (a row of :data:`agents.algorithms.ALGORITHMS`); its hyperparameters are
    the section of the same name."""
    timesteps: int = setting(100_000, ge=1)
    """Total environment steps (policy actions) of the run, summed over the envs."""
    seed: int = setting(0, ge=0, lt=2**31)
    """Seed of the algorithm, the envs' generators and the training-patient draw."""
    n_envs: int = setting(4, ge=1, le=64)
    """Number of training environments (instances of the vector env)."""
    vec_env: str = setting("native", choices=("native", "dummy"))
    """How the training envs are stepped: ``native`` (one ``AssistVectorEnv``: every
    instance's loop in one compiled call, parallel over the cores) or ``dummy`` (SB3's
    ``DummyVecEnv`` of single envs, one after the other). Same transitions, bit for bit;
    ``native`` is faster. The MuJoCo backend steps instances one by one either way."""
    vec_threads: int = setting(1, ge=1, le=64)
    """``vec_env: native``: threads that run the instances' loops (``AssistVectorEnv``'s
    ``num_threads``). 1 by default: measured on a 2-core machine, PPO with 4 envs was not
    faster with 2 (about 780 vs 860 env steps/s, within noise), though the env alone is
    faster with 2 at 16 or more instances."""
    torch_threads: int = setting(1, ge=1, le=64)
    """``torch.set_num_threads``: the nets are tiny, more threads only add overhead."""
    normalize_obs: bool = True
    """Normalise observations with VecNormalize (its statistics are saved with every
    model and used by ``evaluate.py``)."""
    normalize_reward: bool = True
    """Scale rewards by VecNormalize's running return std during training (evaluation
    always reports the raw reward)."""
    checkpoint_freq: int = setting(10_000, ge=1)
    """Save a checkpoint (model + VecNormalize + replay buffer) every this many total
    timesteps."""
    eval_freq: int = setting(10_000, ge=1)
    """Evaluate on the validation patients every this many total timesteps; the best
    mean return is kept as ``best_model.zip``."""
    eval_at_start: bool = False
    """Also evaluate on the validation patients before the first update, so the untrained
    policy competes for the best model (a residual policy starts as the adaptive law: the
    best model is then never worse on the validation patients than the law it corrects)."""
    eval_episodes: int = setting(6, ge=1, le=1000)
    """Validation patients (episodes) per periodic evaluation."""
    train_patients: int = setting(1000, ge=1)
    """Size of the training-patient cohort the envs draw from at every reset."""
    progress_bar: bool = True
    """Show SB3's progress bar (tqdm/rich)."""
    action_mode: str = setting("absolute", choices=("absolute", "delta", "residual"))
    """How the learned policy's output sets the assistance: ``absolute`` (the env's action:
    the assistance level itself), ``delta`` (a change of the current level, at most
    ``delta_rate_per_s`` of the range per second: the policy *adapts* the assistance, as an
    assist-as-needed law does; smooth by construction) or ``residual`` (a correction of at
    most ``residual_scale`` added to the level the adaptive assist-as-needed law proposes,
    the law's (f, c) in ``residual_law``: a zero output *is* the law). Only the learned
    policy is parametrised so; every analytic baseline acts on the env directly
    (:mod:`agents.interface`)."""
    delta_rate_per_s: float = setting(1.0, gt=0.0, le=100.0)
    """``delta`` mode: the assistance change per second at action ±1, as a fraction of the
    assistance range."""
    residual_scale: float = setting(0.5, gt=0.0, le=2.0)
    """``residual`` mode: the largest correction, in the env's normalised action units (the
    range is 2 wide: 0.5 is a quarter of the range)."""
    residual_law: list[float] | None = None
    """``residual`` mode: the adaptive law's ``[f, c]``. ``null``: searched on training
    patients when the run starts (the evaluation's search, ``evaluate.search_patients`` and
    its (f, c) grid), and written into the run's ``config.yaml`` (and the search into
    ``residual_law.json``), so evaluation and ``--resume`` use the same law."""
    obs_history: int = setting(0, ge=0, le=32)
    """The observation gains the summaries (error, patient and robot power, assistance) of
    this many action periods before the last one (:mod:`agents.interface`); 0: the env's
    observation only."""


@dataclass(frozen=True)
class SelectConfig:
    """How a run's best model (``best_model.zip``) is chosen on the validation patients."""

    margin_per_step: float = setting(0.01, ge=0.0, le=10.0)
    """With ``train.eval_at_start``: a trained model replaces the untrained one (for a
    residual run: the adaptive law itself) as the best model only if its mean validation
    return beats the untrained policy's by more than this many reward units per env step
    of the episode (0.01 x 160 steps = 1.6 on FiveBarCT-v0), the benchmark's equivalence
    margin (:data:`rehab_envs.evaluation.verdicts.MARGIN_PER_STEP`): a few validation
    patients' noise must not replace the law by a policy no better than it. Trained
    models then compete among themselves as usual (the higher mean wins). 0: the plain
    maximum over all evaluations. Without a timestep-0 evaluation there is nothing to
    keep and the margin has no effect."""


def _algo_config(self):
    """The hyperparameter section of ``train.algo``."""
    return getattr(self, self.train.algo)


def _section(name: str, cls: type, doc: str):
    return (name, cls, dataclasses.field(default_factory=cls, metadata={"doc": doc}))


# env, train, select, one section per algorithm of the table, evaluate (the YAML's order)
Config = dataclasses.make_dataclass(
    "Config",
    [_section("env", EnvConfig, "The environment."),
     _section("train", TrainConfig, "The training run."),
     _section("select", SelectConfig, "How the best model is chosen (optional in a file: "
              "the defaults apply)."),
     *[_section(a.name, a.config, f"{a.name} hyperparameters (used when ``train.algo`` is "
                f"``{a.name}``).") for a in ALGORITHMS.values()],
     _section("evaluate", EvaluateConfig, "The evaluation.")],
    frozen=True, namespace={"algo_config": _algo_config})
Config.__module__ = __name__
Config.__doc__ = """A whole run: environment, training, model selection, one section per algorithm of the table
(:data:`agents.algorithms.ALGORITHMS`), evaluation. Built from the table, so a new row is a
new section; ``cfg.algo_config()`` is the section of ``cfg.train.algo``."""


# ----------------------------------------------------------------------------- checks
def _cross_checks(cfg, where: str):
    base.check_env_config(cfg.env, where)
    law = cfg.train.residual_law
    if law is not None and (len(law) != 2 or not (0.0 < law[0] <= 1.0) or not (law[1] > 0.0)):
        raise ValueError(f"{where}: train.residual_law must be [f, c] with f in (0, 1] and "
                         f"c > 0, got {law!r}")
    for a in ALGORITHMS.values():
        a.check(getattr(cfg, a.name), cfg.train.n_envs, where)
    row = ALGORITHMS[cfg.train.algo]
    if row.programs_only:
        from rehab_envs.programs.registry import PROGRAMS, is_program_id
        if not is_program_id(cfg.env.id):
            raise ValueError(f"{where}: train.algo {row.name} trains program envs only (one "
                             f"step = one session); env.id {cfg.env.id} is not one; allowed: "
                             f"{sorted(PROGRAMS)}")
        if cfg.algo_config().patients_per_update > cfg.train.train_patients:
            raise ValueError(f"{where}: ars.patients_per_update must be <= "
                             f"train.train_patients ({cfg.train.train_patients}), got "
                             f"{cfg.algo_config().patients_per_update}")
    return cfg


def config_from_dict(data: dict | None, where: str = "config"):
    """A validated :class:`Config` from a nested mapping (``where`` prefixes errors)."""
    return _cross_checks(base.build_section(Config, data or {}, where, ""), where)


def load_config(path: str | Path):
    """Read and validate a YAML config; ``ValueError`` names the file and the bad key."""
    data, where = base.read_yaml(path)
    return config_from_dict(data, where)


def config_to_dict(cfg) -> dict:
    """Plain nested dict of ``cfg`` (the inverse of :func:`config_from_dict`)."""
    return base.to_dict(cfg)


def dump_config(cfg) -> str:
    """YAML text of the fully resolved config (every field, defaults included)."""
    return base.to_yaml(cfg)


def parse_set_args(items) -> dict[str, Any]:
    """``--set key=value`` items -> dotted overrides (:func:`rehab_envs.config.parse_set_args`)."""
    return base.parse_set_args(items)


def with_overrides(cfg, overrides: dict[str, Any], where: str = "command line"):
    """A new config with dotted-key overrides (``{"train.seed": 3}``), checked like a file."""
    return config_from_dict(base.apply_overrides(config_to_dict(cfg), overrides, where), where)


# ----------------------------------------------------------------------- shipped configs
def config_dir() -> Path:
    """The shipped configs: ``configs/`` inside the installed package (package data), or the
    repository's top-level ``configs/`` in a checkout (one copy in git)."""
    here = Path(__file__).resolve().parent
    for d in (here / "configs", here.parent / "configs"):
        if d.is_dir():
            return d
    raise ValueError(f"no shipped configs found (looked in {here / 'configs'} and "
                     f"{here.parent / 'configs'})")


def config_path(env_id: str) -> Path:
    """The shipped config of a registered id, ``configs/<Id>.yaml`` (``ValueError``
    listing the ids otherwise)."""
    from rehab_envs import registry
    from rehab_envs.programs.registry import PROGRAMS

    short = env_id.removeprefix("rehab_envs/")
    if short not in registry.ENVS and short not in PROGRAMS:
        raise ValueError(f"{env_id}: unknown env id; allowed: "
                         f"{sorted(registry.ENVS) + sorted(PROGRAMS)}")
    return config_dir() / f"{short}.yaml"
