"""Mutation probe of the paper-equation kernels and of the RL layer (not in CI; ``make mutation``).

Each mutant is one small deliberate bug in one function — an ``@njit`` kernel or plain
Python, a module-level function or a method (``"Class.method"``):

- ``op``: an arithmetic operator swapped (+ ↔ −, * ↔ /);
- ``cmp``: a comparison's strictness flipped (< ↔ <=, > ↔ >=);
- ``const``: a float constant perturbed (c → 1.5c, 0 → 1);
- ``aug``: an accumulation swapped (+= ↔ −=, *= ↔ /=);
- ``neg``: a unary minus dropped (−x → x: a sign bug);
- ``call``: min ↔ max, np.minimum ↔ np.maximum, np.mean ↔ np.sum (a mean for a sum).

The kernel targets keep the first three kinds (:data:`KERNEL_OPS`), so their scores stay
comparable with earlier runs; the RL-layer targets use all six (:data:`ALL_OPS`). Column
offsets are mutated too (``1 + B.x * m`` → ``1 - B.x * m`` reads a wrong column); indices
written inside a subscript are not (layout indices are not equations). A mutant is
*killed* when the target's tests fail with it (pytest ``-x``; a timeout also counts as
killed and is reported as such). A survivor listed in :data:`EQUIVALENT` (with the reason)
computes the same values as the original and is not counted against the score.

Targets are named by module path and function name (:data:`TARGETS`): when code moves,
edit the row; a function that is not found is an error, not zero mutants. ``moved`` marks
the rows that a pending refactor will move (their scores hold for the commit they were
measured on).

Mutants never touch the repository: the package and its tests are copied from
``--source`` (default: this checkout) to ``--tree`` (default ``/work/mut-tree``). The copy
uses the package's own source-keyed kernel cache (``REHAB_ENVS_CACHE_DIR`` inside the copy,
seeded from the user's cache, ``docs/architecture.md`` §8): a mutated module gets a new
stamp, so it and the modules importing it recompile, and restoring the file hits the
original entries again. The copy is removed at the end unless ``--keep``.

Usage::

    .venv/bin/python benchmarks/mutation.py                   # all targets
    .venv/bin/python benchmarks/mutation.py --only region --budget-min 20
    .venv/bin/python benchmarks/mutation.py --only metrics.py --source /work/wt/x-before
    .venv/bin/python benchmarks/mutation.py --list            # show the mutants only
    .venv/bin/python benchmarks/mutation.py --named           # the hand-written mutants
    # before/after new tests: the survivors of a run, against the new test files only,
    # every failing test recorded; then the merged score
    .venv/bin/python benchmarks/mutation.py --only metrics.py --out before.json
    .venv/bin/python benchmarks/mutation.py --only metrics.py --survivors-of before.json \
        --tests tests/test_metrics_episode.py --all-failures --out after.json
    .venv/bin/python benchmarks/mutation.py --report before.json after.json

Run it under ``nice``: every kernel mutant recompiles the kernels its tests use (5-15 s
each); a plain-Python mutant recompiles nothing.
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

KERNEL_OPS = ("op", "cmp", "const")
ALL_OPS = ("op", "aug", "cmp", "const", "neg", "call")


@dataclass(frozen=True)
class Target:
    """Functions of one module, optionally only the lines after ``after`` (a source marker)."""
    module: str                      # path relative to the repository
    functions: tuple[str, ...]       # "name" or "Class.method"
    tests: tuple[str, ...]           # test files or pytest node ids ("file::test")
    after: str | None = None         # only lines after this marker inside the function
    max_mutants: int = 0             # 0: all sites
    ops: tuple[str, ...] = KERNEL_OPS
    moved: str = ""                  # a pending refactor moves it (where to)


_METRICS_TESTS = ("tests/test_metrics_episode.py", "tests/test_metrics_sparc.py",
                  "tests/test_metrics_assist.py", "tests/test_envs.py")
# the reward, the safety events and the observation (tests written for them in issue 24;
# before them, test_envs.py's reward test compared the reward with the sum of its terms)
_REWARD_TESTS = ("tests/test_env_reward.py", "tests/test_metrics_assist.py",
                 "tests/test_env_step_kernel.py")
# since issue 21 a step's observation comes from the compiled step kernel: its test holds the
# kernel to AssistEnv._obs (the reference), so an _obs mutant is killed through it too
_OBS_TESTS = ("tests/test_env_observation.py", "tests/test_action_reaches_controller.py",
              "tests/test_env_step_kernel.py")
_STAT_TESTS = ("tests/test_statistics.py", "tests/test_train_evaluate.py::test_statistics",
               "tests/test_train_evaluate.py::test_verdict_follows_the_intervals",
               "tests/test_compare.py")
_ADAPT_TESTS = ("tests/test_compare.py",)

# max_mutants caps a target (sites spread evenly over it) to keep a run near 30 min of CPU
TARGETS = (
    Target("rehab_envs/controllers/region.py", ("region_control",),
           ("tests/test_mutants_region.py", "tests/test_region.py"),
           after="# region and interaction-related force"),
    Target("rehab_envs/controllers/region.py", ("interaction_result",),
           ("tests/test_mutants_region.py", "tests/test_region.py"), max_mutants=16),
    Target("rehab_envs/controllers/region.py", ("weight", "kp_value"),
           ("tests/test_mutants_region.py", "tests/test_region.py"), max_mutants=8),
    Target("rehab_envs/controllers/aan.py", ("aan_control",),
           ("tests/test_mutants_aan.py", "tests/test_aan.py"), max_mutants=10),
    Target("rehab_envs/controllers/computed_torque.py", ("ct_control",),
           ("tests/test_computed_torque.py",)),
    Target("rehab_envs/patients/tremor.py", ("tremor_1d", "tremor_force"),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/slacking.py", ("effort_update",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/spasticity.py", ("spastic_1d",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/fatigue.py", ("three_cc_r_1d",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/plants/rrr.py", ("_mcg", "_mcg_cs"),
           ("tests/test_mutants_plants.py", "tests/test_rrr.py"), max_mutants=5),
    Target("rehab_envs/plants/five_bar.py", ("branch_dynamics", "_task_dynamics"),
           ("tests/test_mutants_plants.py", "tests/test_five_bar.py"), max_mutants=5),
    # Peng et al.: branch Jacobians J_i, J̇_i and the robot's task-space Jacobian
    Target("rehab_envs/plants/five_bar.py",
           ("branch_jacobian", "branch_jacobian_dot", "_robot_jacobian", "branch_geometry"),
           ("tests/test_mutants_plants.py", "tests/test_five_bar.py"), max_mutants=6),
    # Chen et al. eqs 6-10: M(q), its derivatives, gravity, arm dynamics
    Target("rehab_envs/plants/ntuh_arm/dynamics.py",
           ("mass_matrix_and_derivs", "_gravity_torque", "arm_dynamics", "mass_matrix_and_bias"),
           ("tests/test_mutants_plants.py", "tests/test_ntuh_arm.py"), max_mutants=8),
    # eq 1: robot-to-human torque mapping
    Target("rehab_envs/plants/ntuh_arm/kinematics.py", ("robot_to_human_torque",),
           ("tests/test_mutants_plants.py", "tests/test_ntuh_arm.py"), max_mutants=4),
    # eqs 2-5: the F/T sensor path (wrenches, transforms, torque reconstruction)
    Target("rehab_envs/plants/ntuh_arm/sensors.py",
           ("_sensor_wrenches", "_ft_transform", "_torque_from_sensors", "_min_norm_wrench"),
           ("tests/test_mutants_plants.py", "tests/test_ntuh_arm.py"), max_mutants=6),
    # Mancisidor et al. eqs 1-18: SEA kinematics, tensions, passive angles, spring forces
    Target("rehab_envs/plants/uhp/sea.py",
           ("spring_kinematics", "tensions", "passive_angles", "spring_forces"),
           ("tests/test_mutants_plants.py", "tests/test_uhp.py"), max_mutants=6),
    # eq 19: motor model of the SEA loop
    Target("rehab_envs/plants/uhp/kernels.py", ("sea_loop", "_motor_friction"),
           ("tests/test_mutants_plants.py", "tests/test_uhp.py"), max_mutants=4),
    # eqs 28-54: pantograph (four-bar, element terms, A/B, joint-space model)
    Target("rehab_envs/plants/uhp/pantograph.py",
           ("fourbar", "_elements", "_element_terms", "_ab", "_panto", "joint_space_model"),
           ("tests/test_mutants_plants.py", "tests/test_uhp.py"), max_mutants=8),
    # force / position estimators from the spring encoders
    Target("rehab_envs/plants/uhp/estimators.py",
           ("estimate_ptr", "estimate_ftr", "_spring_n_grad"),
           ("tests/test_mutants_plants.py", "tests/test_uhp.py"), max_mutants=4),
    # ---- the RL layer (issue 24): what a learner optimises and what a result reports ----
    # episode metrics: the per-block pass (njit) and the accumulator (Python)
    Target("rehab_envs/metrics.py", ("block_stats", "_add_row_stats"), _METRICS_TESTS, max_mutants=14,
           ops=ALL_OPS),
    Target("rehab_envs/metrics.py", ("EpisodeAccumulator.add", "EpisodeAccumulator.summary"),
           _METRICS_TESTS, max_mutants=10, ops=ALL_OPS),
    Target("rehab_envs/metrics.py", ("sparc",), _METRICS_TESTS, max_mutants=6, ops=ALL_OPS),
    # the reward (a public function of the block summary since the Simulation refactor)
    Target("rehab_envs/envs/reward.py", ("reward_terms", "weighted_reward"), _REWARD_TESTS,
           ops=ALL_OPS),
    # the safety events and the block summary the reward and observation read (the Python
    # reference; the compiled block summary and step kernel of issue 21 have their own rows)
    Target("rehab_envs/metrics.py", ("safety_event_steps", "summarise_block"),
           _REWARD_TESTS + ("tests/test_env_observation.py", "tests/test_metrics_episode.py"),
           max_mutants=12, ops=ALL_OPS),
    # the compiled step (issue 21): the block summary with numpy's pairwise sums, and the
    # reward terms + observation in one call, held to the Python reference above
    Target("rehab_envs/metrics.py", ("block_summary", "pairwise_sum", "_pairwise_block"),
           ("tests/test_env_step_kernel.py",) + _REWARD_TESTS, max_mutants=14, ops=ALL_OPS),
    Target("rehab_envs/envs/step_kernel.py", ("step_outputs",),
           ("tests/test_env_step_kernel.py",) + _OBS_TESTS, max_mutants=12, ops=ALL_OPS),
    # the observation's values and the action's map onto the controller's range
    Target("rehab_envs/envs/assist_env.py", ("AssistEnv._obs", "AssistEnv._to_physical"),
           _OBS_TESTS, max_mutants=10, ops=ALL_OPS),
    # paired-comparison statistics
    Target("rehab_envs/evaluation/statistics.py",
           ("t_quantile", "mean_ci", "win_rate", "interquartile_mean"), _STAT_TESTS,
           max_mutants=8, ops=ALL_OPS),
    # verdicts over seeds x patients (crossed bootstrap, probability of improvement)
    Target("rehab_envs/evaluation/verdicts.py",
           ("_poi", "verdict", "normalised", "default_margin", "_mean_delta"),
           ("tests/test_verdicts.py",), max_mutants=12, ops=ALL_OPS),
    # the adaptive assist-as-needed law of the baselines
    Target("rehab_envs/baselines/adaptive.py", ("adapt_assistance", "AdaptivePolicy.predict"),
           _ADAPT_TESTS, max_mutants=8, ops=ALL_OPS),
)

#: survivors that compute the same values as the original, keyed by (module, function,
#: description); the reason is printed with them and in docs/testing.md
_CT = "rehab_envs/controllers/computed_torque.py"
_STATS = "rehab_envs/evaluation/statistics.py"
EQUIVALENT: dict[tuple[str, str, str], str] = {
    (_CT, "ct_control", "> -> >= in `ctrl_p[0] > 0.5`"):
        "ctrl_p[0] is the scale_feedforward flag, exactly 0 or 1 (param_array)",
    (_CT, "ct_control", "0.5 -> 0.75 (line `ff_scale = g if ctrl_p[0] > 0.5 else 1.0`)"):
        "ctrl_p[0] is the scale_feedforward flag, exactly 0 or 1 (param_array)",
    # the same two once ctrl_p is declared with core/layout (main after the layouts merge)
    (_CT, "ct_control", "> -> >= in `ctrl_p[_O.scale_feedforward] > 0.5`"):
        "the scale_feedforward flag is exactly 0 or 1 (param_array)",
    (_CT, "ct_control",
     "0.5 -> 0.75 (line `ff_scale = g if ctrl_p[_O.scale_feedforward] > 0.5 else 1.0`)"):
        "the scale_feedforward flag is exactly 0 or 1 (param_array)",
    (_STATS, "t_quantile", "< -> <= in `hi - lo < 1e-10`"):
        "the bracket's width is a power of 2 after each halving, never exactly 1e-10",
    (_STATS, "t_quantile", "1e-10 -> 1.5e-10 (line `if hi - lo < 1e-10:`)"):
        "one halving fewer at most; the midpoint is still within the documented 1e-10",
    ("rehab_envs/baselines/adaptive.py", "AdaptivePolicy.predict",
     "<= -> < in `o[:, self._progress][:, 0] <= 1e-12`"):
        "the progress observation is exactly 0 at reset, far above 1e-12 after any step",
}

#: hand-written mutants, as text replacements (module, old, new, description, tests): the
#: issue's survivors of the region law, and plausible bugs under the derived-value
#: reproduction tests (a factor 2, a sign, a wrong frequency) — ``--named``
_REGION_TESTS = ("tests/test_mutants_region.py", "tests/test_region.py")
_MANC_TESTS = ("tests/test_reproduce_mancisidor.py",)
NAMED = (
    ("rehab_envs/controllers/region.py",
     "mu_x = math.sin(0.5 * math.pi * (a_r - r) / (a_r - a_h)) ** 2", "mu_x = 1.0",
     "issue 14 (a): robot-dominant μ_x(Δx) replaced by 1", _REGION_TESTS),
    ("rehab_envs/controllers/region.py", "    if r <= a_h:\n        region = 0",
     "    if r <= 0.5 * a_h:\n        region = 0",
     "issue 14 (b): H-DR boundary of the interaction law at a_h/2", _REGION_TESTS),
    ("rehab_envs/controllers/region.py",
     "(a_r - r) / (a_r - a_h)) ** 2", "(a_r - r) / (a_r - 0.5 * a_h)) ** 2",
     "issue 14 (b'): μ_x's inner radius at a_h/2", _REGION_TESTS),
    ("rehab_envs/controllers/region.py", "if (1 - mid) ** 2 * mid < p_over_k1:",
     "if (1 - mid) * mid < p_over_k1:", "eq 17's k_p/k1 = (1 − u)² u with one factor (1 − u)",
     ("tests/test_reproduce_zhang.py::test_static_rows_computed_not_copied",)),
    ("rehab_envs/patients/published.py", "a = pat_p[0] * np.sin(2.0 * w * t)",
     "a = pat_p[0] * np.sin(w * t)", "Peng eq 28: A(t) at the circle's frequency, not twice it",
     ("tests/test_reproduce_peng.py::test_steady_state_error_is_eq19_forced_by_the_human_force",)),
    ("rehab_envs/plants/uhp/estimators.py", "n[0] + p[_P_SPOT] * noise[2]",
     "n[0] + 2.0 * p[_P_SPOT] * noise[2]", "potentiometer A's noise doubled", _MANC_TESTS),
    ("rehab_envs/plants/uhp/kernels.py",
     "             + p[_P_FCOMP] * _motor_friction(j, vref, p)\n             + I",
     "             - p[_P_FCOMP] * _motor_friction(j, vref, p)\n             + I",
     "SEA loop: friction compensation with the wrong sign", _MANC_TESTS),
    ("rehab_envs/plants/uhp/kernels.py", "2.0 * zeta * wn * ed", "zeta * wn * ed",
     "SEA loop: damping term halved", _MANC_TESTS
     + ("tests/test_uhp.py::test_sea_force_loop_step_response",)),
    ("rehab_envs/reproduce/mancisidor.py", "Ks[:, c] = -(U.spring_forces(sp, p)[2]",
     "Ks[:, c] = (U.spring_forces(sp, p)[2]", "locked stiffness: springs' sign", _MANC_TESTS),
    ("rehab_envs/reproduce/mancisidor.py", "mot[:, j] = k * 0.5 * (tau_s", "mot[:, j] = k * (tau_s",
     "test 2: F_S from the motor without eq 23's ½", _MANC_TESTS),
)

_BINSWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
_CMPSWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}
_SYM = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Lt: "<", ast.LtE: "<=",
        ast.Gt: ">", ast.GtE: ">="}
_CALLSWAP = {"min": "max", "max": "min", "np.minimum": "np.maximum", "np.maximum": "np.minimum",
             "np.mean": "np.sum", "np.sum": "np.mean"}


@dataclass
class Mutant:
    target: Target
    function: str
    line: int
    kind: str
    desc: str
    index: int                       # site number inside the module (ast.walk order)
    status: str = ""
    seconds: float = 0.0
    detail: str = field(default="", repr=False)
    failed: list[str] = field(default_factory=list, repr=False)

    @property
    def equivalent(self) -> str:
        return EQUIVALENT.get((self.target.module, self.function, self.desc), "")


def find_functions(tree: ast.Module, target: Target) -> list[tuple[str, ast.FunctionDef]]:
    """``(qualified name, node)`` of every function ``target`` names; ValueError if one is
    missing (a moved function must not silently give zero mutants)."""
    found = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            found[node.name] = node
        elif isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, ast.FunctionDef):
                    found[f"{node.name}.{sub.name}"] = sub
    missing = [f for f in target.functions if f not in found]
    if missing:
        raise ValueError(f"mutation: {target.module} has no function {missing}; it has "
                         f"{sorted(found)}")
    return [(f, found[f]) for f in target.functions]


def _call_name(node: ast.Call) -> str:
    return ast.unparse(node.func) if isinstance(node.func, (ast.Name, ast.Attribute)) else ""


def _sites(tree: ast.Module, target: Target, lines: list[str]):
    """Yield (node, kind, desc, function, line) of every mutation site of ``target``."""
    ops = set(target.ops)
    for name, fn in find_functions(tree, target):
        first = fn.lineno
        if target.after:
            hits = [i + 1 for i in range(fn.lineno - 1, fn.end_lineno) if target.after in lines[i]]
            if not hits:
                raise ValueError(f"{target.module}:{name}: marker {target.after!r} not found")
            first = hits[0]
        subscripts = {id(n) for s in ast.walk(fn) if isinstance(s, ast.Subscript)
                      for n in ast.walk(s.slice)}
        for node in ast.walk(fn):
            ln = getattr(node, "lineno", 0)
            if ln < first or id(node) in subscripts:
                continue              # layout indices are not equations
            src = lines[ln - 1].strip()[:60] if ln else ""
            if "op" in ops and isinstance(node, ast.BinOp) and type(node.op) in _BINSWAP:
                a, b = type(node.op), _BINSWAP[type(node.op)]
                yield node, "op", f"{_SYM[a]} -> {_SYM[b]} in `{ast.unparse(node)[:60]}`", name, ln
            elif "aug" in ops and isinstance(node, ast.AugAssign) and type(node.op) in _BINSWAP:
                a, b = type(node.op), _BINSWAP[type(node.op)]
                yield (node, "aug", f"{_SYM[a]}= -> {_SYM[b]}= in `{ast.unparse(node)[:60]}`",
                       name, ln)
            elif ("cmp" in ops and isinstance(node, ast.Compare) and len(node.ops) == 1
                  and type(node.ops[0]) in _CMPSWAP):
                a, b = type(node.ops[0]), _CMPSWAP[type(node.ops[0])]
                yield node, "cmp", f"{_SYM[a]} -> {_SYM[b]} in `{ast.unparse(node)[:60]}`", name, ln
            elif "const" in ops and isinstance(node, ast.Constant) and isinstance(node.value, float):
                new = 1.0 if node.value == 0.0 else 1.5 * node.value
                yield node, "const", f"{node.value!r} -> {new!r} (line `{src}`)", name, ln
            elif ("neg" in ops and isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub)
                  and not (isinstance(node.operand, ast.Constant)
                           and isinstance(node.operand.value, int))):   # -1: a shape or index
                yield node, "neg", f"drop the minus of `{ast.unparse(node)[:60]}`", name, ln
            elif "call" in ops and isinstance(node, ast.Call) and _call_name(node) in _CALLSWAP:
                a = _call_name(node)
                yield (node, "call", f"{a} -> {_CALLSWAP[a]} in `{ast.unparse(node)[:60]}`",
                       name, ln)


def enumerate_mutants(targets, max_per_target: int = 0) -> list[Mutant]:
    out = []
    for t in targets:
        src = (ROOT / t.module).read_text()
        tree = ast.parse(src)
        lines = src.splitlines()
        order = {id(n): i for i, n in enumerate(ast.walk(tree))}
        ms = [Mutant(t, f, ln, k, d, order[id(node)]) for node, k, d, f, ln in _sites(tree, t, lines)]
        cap = min(c for c in (t.max_mutants, max_per_target, len(ms)) if c > 0) if ms else 0
        if len(ms) > cap:
            step = len(ms) / cap                 # deterministic, spread over the functions
            ms = [ms[int(i * step)] for i in range(cap)]
        out += ms
    return out


class _Unneg(ast.NodeTransformer):
    """Replaces the one UnaryOp at ``target`` by its operand."""

    def __init__(self, target):
        self.target = target

    def visit_UnaryOp(self, node):
        if node is self.target:
            return node.operand
        return self.generic_visit(node)


def mutated_source(src: str, index: int) -> str:
    tree = ast.parse(src)
    for i, node in enumerate(ast.walk(tree)):
        if i != index:
            continue
        if isinstance(node, (ast.BinOp, ast.AugAssign)):
            node.op = _BINSWAP[type(node.op)]()
        elif isinstance(node, ast.Compare):
            node.ops = [_CMPSWAP[type(node.ops[0])]()]
        elif isinstance(node, ast.Constant):
            node.value = 1.0 if node.value == 0.0 else 1.5 * node.value
        elif isinstance(node, ast.UnaryOp):
            tree = _Unneg(node).visit(tree)
        elif isinstance(node, ast.Call):
            node.func = ast.parse(_CALLSWAP[_call_name(node)], mode="eval").body
        else:
            raise TypeError(f"no mutation for {type(node).__name__}")
        return ast.unparse(ast.fix_missing_locations(tree)) + "\n"
    raise IndexError(index)


#: what the copy holds (tests import the CLIs, the agents and read configs and docs)
_COPY_DIRS = ("rehab_envs", "tests", "configs", "agents", "benchmarks", "docs")
_COPY_FILES = ("pyproject.toml", "evaluate.py", "train.py", "README.md")


def make_tree(source: Path, tree_dir: Path, seed_cache: Path | None) -> None:
    if tree_dir.exists():
        shutil.rmtree(tree_dir)
    ign = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for d in _COPY_DIRS:
        if (source / d).exists():
            shutil.copytree(source / d, tree_dir / d, ignore=ign)
    for f in _COPY_FILES:
        if (source / f).exists():
            shutil.copy2(source / f, tree_dir / f)
    if seed_cache is not None and seed_cache.is_dir():
        # entries are keyed by source stamps, so the user's cache is valid for the copy's
        # unmodified modules: the baselines do not recompile everything
        shutil.copytree(seed_cache, tree_dir / ".cache", ignore=shutil.ignore_patterns("*.lock"))


def _test_file(node_id: str) -> str:
    return node_id.split("::", 1)[0]


def run_tests(tree_dir: Path, tests, timeout_s: float,
              stop_first: bool = True) -> tuple[str, float, str, list[str]]:
    """``(status, seconds, tail of the output, failed test ids)``; ``stop_first`` is -x."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["REHAB_ENVS_CACHE_DIR"] = str(tree_dir / ".cache")
    env["PYTHONPATH"] = str(tree_dir)
    env["MPLBACKEND"] = "Agg"
    present = [t for t in tests if (tree_dir / _test_file(t)).exists()]
    if not present:       # pytest without arguments would run the whole suite
        return "no tests", 0.0, f"none of {list(tests)} exists in this tree", []
    cmd = [sys.executable, "-m", "pytest", *(["-x"] if stop_first else []), "-q", "-rf",
           "-p", "no:cacheprovider", "--rootdir", str(tree_dir), *present]
    t0 = time.time()
    try:
        r = subprocess.run(cmd, cwd=tree_dir, env=env, capture_output=True, text=True,
                           timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return "timeout", time.time() - t0, "", []
    lines = (r.stdout + r.stderr).strip().splitlines()
    failed = [ln.split()[1] for ln in lines if ln.startswith("FAILED ") and len(ln.split()) > 1]
    status = "survived" if r.returncode == 0 else "killed"
    return status, time.time() - t0, " | ".join(lines[-3:]), failed


def check_copy_is_imported(tree_dir: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(tree_dir), REHAB_ENVS_CACHE_DIR=str(tree_dir / ".cache"))
    out = subprocess.run([sys.executable, "-c", "import rehab_envs; print(rehab_envs.__file__)"],
                         cwd=tree_dir, env=env, capture_output=True, text=True, check=True).stdout
    if not Path(out.strip()).resolve().is_relative_to(tree_dir.resolve()):
        raise SystemExit(f"mutation: the copy is not the imported package ({out.strip()})")


def directory_of(module: str) -> str:
    """The score table's directory: ``rehab_envs/<sub>`` or the top-level folder."""
    parts = Path(module).parts
    if parts[0] == "rehab_envs":
        return "rehab_envs/" + (parts[1] if len(parts) > 2 else "(top level)")
    return parts[0]


def scores(mutants, key) -> dict[str, dict[str, int]]:
    """Per ``key(mutant)``: run, killed (incl. timeouts), equivalent, live survivors, not run."""
    out: dict[str, dict[str, int]] = {}
    for m in mutants:
        s = out.setdefault(key(m), dict(run=0, killed=0, equivalent=0, survived=0, not_run=0))
        if m.status in ("killed", "timeout"):
            s["run"] += 1
            s["killed"] += 1
        elif m.status in ("survived", "no tests"):
            s["run"] += 1
            s["equivalent" if m.equivalent else "survived"] += 1
        else:
            s["not_run"] += 1
    return out


def print_report(mutants) -> None:
    print("\nmutation score (killed incl. timeouts / run; equivalent survivors listed apart):")
    for title, key in (("per module", lambda m: m.target.module),
                       ("per directory", lambda m: directory_of(m.target.module))):
        print(f"  {title}:")
        for k, s in scores(mutants, key).items():
            print(f"    {k}: {s['killed']}/{s['run']} killed, {s['equivalent']} equivalent, "
                  f"{s['survived']} live survivors, {s['not_run']} not run")
    surv = [m for m in mutants if m.status in ("survived", "no tests")]
    if surv:
        print("\nsurvivors:")
        for m in surv:
            why = f"  [equivalent: {m.equivalent}]" if m.equivalent else ""
            print(f"  {m.target.module}:{m.line} {m.function} {m.kind}: {m.desc}{why}")


def merged_results(paths) -> list[Mutant]:
    """The mutants of earlier ``--out`` files, later files' kills overriding survivals."""
    by_key: dict[tuple[str, str, str], Mutant] = {}
    for path in paths:
        run = json.loads(Path(path).read_text())
        print(f"{path}: {run['commit']} ({run['date']})")
        for r in run["mutants"]:
            key = (r["module"], r["function"], r["desc"])
            m = by_key.get(key)
            if m is None or r["status"] in ("killed", "timeout"):
                by_key[key] = Mutant(Target(r["module"], (r["function"],), ()), r["function"],
                                     r["line"], r["kind"], r["desc"], 0, r["status"])
    return list(by_key.values())


def _git_head(source: Path) -> str:
    r = subprocess.run(["git", "-C", str(source), "rev-parse", "--short", "HEAD"],
                       capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return (r.stdout.strip() or "unknown") + ("+dirty" if dirty else "")


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tree", type=Path, default=Path("/work/mut-tree"))
    ap.add_argument("--source", type=Path, default=ROOT,
                    help="checkout whose package and tests are mutated and run (default: this one)")
    ap.add_argument("--only", default="",
                    help="comma-separated substrings of 'module::function' to select targets")
    ap.add_argument("--tests", nargs="+", default=None,
                    help="run these tests instead of the targets' own (e.g. only new test files)")
    ap.add_argument("--survivors-of", type=Path, default=None,
                    help="only the mutants that survived in this earlier --out JSON (the "
                         "others stay killed: tests are only added)")
    ap.add_argument("--report", type=Path, nargs="+", default=None,
                    help="print the scores of earlier --out JSONs merged in order (a later "
                         "run's kill counts: e.g. the before run, then new tests on its "
                         "survivors) and exit")
    ap.add_argument("--budget-min", type=float, default=35.0, help="stop after this wall time")
    ap.add_argument("--timeout-s", type=float, default=300.0, help="per mutant")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--max-per-target", type=int, default=0, help="cap every target (0: TARGETS' caps)")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the copy")
    ap.add_argument("--no-seed-cache", action="store_true",
                    help="start the copy with an empty kernel cache")
    ap.add_argument("--all-failures", action="store_true",
                    help="run every test of a mutant (no -x) and record all that fail: "
                         "which test kills which mutant")
    ap.add_argument("--named", action="store_true",
                    help="run only the hand-written mutants (NAMED; --only filters them)")
    a = ap.parse_args(argv)

    if a.report:
        print_report(merged_results(a.report))
        return 0
    source = a.source.resolve()
    wanted = [w for w in a.only.split(",") if w]
    targets = [t for t in TARGETS
               if not wanted or any(w in f"{t.module}::{'/'.join(t.functions)}" for w in wanted)]
    if a.tests:
        targets = [replace(t, tests=tuple(a.tests)) for t in targets]
    mutants = enumerate_mutants(targets, a.max_per_target)
    if a.survivors_of:
        earlier = json.loads(a.survivors_of.read_text())["mutants"]
        keep = {(m["module"], m["function"], m["desc"]) for m in earlier
                if m["status"] in ("survived", "no tests")}
        mutants = [m for m in mutants if (m.target.module, m.function, m.desc) in keep]
    if a.list:
        for m in mutants:
            print(f"{m.target.module}:{m.line} {m.function} {m.kind}: {m.desc}")
        print(f"{len(mutants)} mutants")
        return 0
    if source != ROOT:
        # the sites are enumerated on this checkout: the source must have the same files
        for t in targets:
            if (source / t.module).read_text() != (ROOT / t.module).read_text():
                raise SystemExit(f"mutation: {t.module} differs between {ROOT} and {source}; "
                                 "run the probe from the checkout it measures")
    tree_dir = a.tree.resolve()
    if tree_dir in (ROOT, source) or tree_dir in ROOT.parents or tree_dir in source.parents:
        raise SystemExit("mutation: --tree must not be (or contain) the repository itself")
    seed = None if a.no_seed_cache else Path(os.environ.get(
        "REHAB_ENVS_CACHE_DIR", Path.home() / ".cache" / "rehab_envs"))
    make_tree(source, tree_dir, seed)
    check_copy_is_imported(tree_dir)
    print(f"mutating {source} at {_git_head(source)}", flush=True)
    if a.named:
        named = [n for n in NAMED if not wanted or any(w in f"{n[0]}::{n[3]}" for w in wanted)]
        try:
            for mod, old, new, desc, tests in named:
                path = tree_dir / mod
                orig = path.read_text()
                if orig.count(old) != 1:
                    raise SystemExit(f"mutation: named mutant {desc!r} does not apply once")
                path.write_text(orig.replace(old, new))
                try:
                    st, sec, det, failed = run_tests(tree_dir, tests, a.timeout_s,
                                                     stop_first=not a.all_failures)
                finally:
                    path.write_text(orig)
                print(f"{st:9s} {sec:5.0f} s  {desc}: {' '.join(failed) or det}", flush=True)
        finally:
            if not a.keep:
                shutil.rmtree(tree_dir, ignore_errors=True)
        return 0
    t_start = time.time()
    try:
        for t in dict.fromkeys(m.target.tests for m in mutants):   # baselines must pass
            st, sec, det, _ = run_tests(tree_dir, t, a.timeout_s * 3)
            print(f"baseline {' '.join(t)}: {st} in {sec:.0f} s", flush=True)
            if st not in ("survived", "no tests"):
                raise SystemExit(f"mutation: baseline fails, fix first: {det}")
        for m in mutants:
            if time.time() - t_start > a.budget_min * 60:
                m.status = "not run (budget)"
                continue
            path = tree_dir / m.target.module
            orig = path.read_text()
            path.write_text(mutated_source(orig, m.index))
            try:
                m.status, m.seconds, m.detail, m.failed = run_tests(
                    tree_dir, m.target.tests, a.timeout_s, stop_first=not a.all_failures)
            finally:
                path.write_text(orig)
            print(f"{m.status:9s} {m.seconds:5.0f} s  {m.target.module}:{m.line} {m.function} "
                  f"{m.kind}: {m.desc}", flush=True)
    finally:
        if not a.keep:
            shutil.rmtree(tree_dir, ignore_errors=True)

    print_report(mutants)
    if a.out:
        _write_json(a.out, {"source": str(source), "commit": _git_head(source),
                            "date": time.strftime("%Y-%m-%d"),
                            "mutants": [dict(module=m.target.module, function=m.function,
                                             line=m.line, kind=m.kind, desc=m.desc,
                                             status=m.status, seconds=round(m.seconds, 1),
                                             equivalent=m.equivalent, failed=m.failed)
                                        for m in mutants]})
    return 0


if __name__ == "__main__":
    sys.exit(main())
