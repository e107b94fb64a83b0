"""Mutation probe of the paper-equation kernels (not in CI; ``make mutation``).

Each mutant is one small deliberate bug in one ``@njit`` kernel: an arithmetic operator
swapped (+ ↔ −, * ↔ /), a comparison's strictness flipped (< ↔ <=, > ↔ >=), or a float
constant perturbed (c → 1.5c, 0 → 1). A mutant is *killed* when the module's test files
fail with it (pytest ``-x``; a timeout also counts as killed and is reported as such).

Mutants never touch the repository: the package and its tests are copied to ``--tree``
(default ``/work/mut-tree``), which runs with its own numba cache (``NUMBA_CACHE_DIR``
inside the copy). Numba invalidates a cached function only when its own file changes, so
before every mutant the cache entries of the mutated module and of every package module
importing it (transitively) are deleted; the composed loops are regenerated anyway because
their name carries the package's source digest. The copy is removed at the end unless
``--keep``.

Usage::

    .venv/bin/python benchmarks/mutation.py                   # all targets
    .venv/bin/python benchmarks/mutation.py --only region --budget-min 20
    .venv/bin/python benchmarks/mutation.py --list            # show the mutants only

Run it under ``nice``: every mutant recompiles the kernels its tests use (5-15 s each).
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Target:
    """Kernels of one module, optionally only the lines after ``after`` (a source marker)."""
    module: str                      # path relative to the repository
    functions: tuple[str, ...]
    tests: tuple[str, ...]
    after: str | None = None         # only lines after this marker inside the function
    max_mutants: int = 0             # 0: all sites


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
           ("tests/test_computed_torque.py",), max_mutants=6),
    Target("rehab_envs/patients/tremor.py", ("tremor_1d", "tremor_force"),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/slacking.py", ("effort_update",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/spasticity.py", ("spastic_1d",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/patients/fatigue.py", ("three_cc_r_1d",),
           ("tests/test_mutants_patients.py", "tests/test_patients_kernel.py"), max_mutants=4),
    Target("rehab_envs/plants/rrr.py", ("_mcg",), ("tests/test_mutants_plants.py", "tests/test_rrr.py"),
           max_mutants=5),
    Target("rehab_envs/plants/five_bar.py", ("branch_dynamics", "_task_dynamics"),
           ("tests/test_mutants_plants.py", "tests/test_five_bar.py"), max_mutants=5),
    # Peng et al.: branch Jacobians J_i, J̇_i and the robot's task-space Jacobian
    Target("rehab_envs/plants/five_bar.py",
           ("branch_jacobian", "branch_jacobian_dot", "_robot_jacobian", "branch_geometry"),
           ("tests/test_mutants_plants.py", "tests/test_five_bar.py"), max_mutants=6),
    # Chen et al. eqs 6-10: M(q), its derivatives, gravity, arm dynamics
    Target("rehab_envs/plants/ntuh_arm.py",
           ("mass_matrix_and_derivs", "gravity_torque", "arm_dynamics"),
           ("tests/test_mutants_plants.py", "tests/test_ntuh_arm.py"), max_mutants=8),
    # eq 1: robot-to-human torque mapping
    Target("rehab_envs/plants/ntuh_arm.py", ("robot_to_human_torque",),
           ("tests/test_mutants_plants.py", "tests/test_ntuh_arm.py"), max_mutants=4),
    # eqs 2-5: the F/T sensor path (wrenches, transforms, torque reconstruction)
    Target("rehab_envs/plants/ntuh_arm.py",
           ("sensor_wrenches", "_ft_transform", "torque_from_sensors", "_min_norm_wrench"),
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
)

#: the issue's two survivors, as text replacements (module, old, new, description)
NAMED = (
    ("rehab_envs/controllers/region.py",
     "mu_x = math.sin(0.5 * math.pi * (a_r - r) / (a_r - a_h)) ** 2", "mu_x = 1.0",
     "issue 14 (a): robot-dominant μ_x(Δx) replaced by 1"),
    ("rehab_envs/controllers/region.py", "    if r <= a_h:\n        region = 0",
     "    if r <= 0.5 * a_h:\n        region = 0",
     "issue 14 (b): H-DR boundary of the interaction law at a_h/2"),
    ("rehab_envs/controllers/region.py",
     "(a_r - r) / (a_r - a_h)) ** 2", "(a_r - r) / (a_r - 0.5 * a_h)) ** 2",
     "issue 14 (b'): μ_x's inner radius at a_h/2"),
)
NAMED_TESTS = ("tests/test_mutants_region.py", "tests/test_region.py")

_BINSWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
_CMPSWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}
_SYM = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Lt: "<", ast.LtE: "<=",
        ast.Gt: ">", ast.GtE: ">="}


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


def _is_njit(fn: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) for d in fn.decorator_list)


def _sites(tree: ast.Module, target: Target, lines: list[str]):
    """Yield (node, kind, desc, function, line) of every mutation site of ``target``."""
    for fn in tree.body:
        if not (isinstance(fn, ast.FunctionDef) and fn.name in target.functions and _is_njit(fn)):
            continue
        first = fn.lineno
        if target.after:
            hits = [i + 1 for i in range(fn.lineno - 1, fn.end_lineno) if target.after in lines[i]]
            if not hits:
                raise ValueError(f"{target.module}:{fn.name}: marker {target.after!r} not found")
            first = hits[0]
        subscripts = {id(n) for s in ast.walk(fn) if isinstance(s, ast.Subscript)
                      for n in ast.walk(s.slice)}
        for node in ast.walk(fn):
            ln = getattr(node, "lineno", 0)
            if ln < first or id(node) in subscripts:
                continue              # layout indices are not equations
            if isinstance(node, ast.BinOp) and type(node.op) in _BINSWAP:
                a, b = type(node.op), _BINSWAP[type(node.op)]
                yield node, "op", f"{_SYM[a]} -> {_SYM[b]} in `{ast.unparse(node)[:60]}`", fn.name, ln
            elif isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _CMPSWAP:
                a, b = type(node.ops[0]), _CMPSWAP[type(node.ops[0])]
                yield node, "cmp", f"{_SYM[a]} -> {_SYM[b]} in `{ast.unparse(node)[:60]}`", fn.name, ln
            elif (isinstance(node, ast.Constant) and isinstance(node.value, float)):
                new = 1.0 if node.value == 0.0 else 1.5 * node.value
                yield node, "const", f"{node.value!r} -> {new!r} (line `{lines[ln - 1].strip()[:60]}`)", fn.name, ln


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
            step = len(ms) / cap                 # deterministic, spread over the function
            ms = [ms[int(i * step)] for i in range(cap)]
        out += ms
    return out


def mutated_source(src: str, index: int) -> str:
    tree = ast.parse(src)
    for i, node in enumerate(ast.walk(tree)):
        if i != index:
            continue
        if isinstance(node, ast.BinOp):
            node.op = _BINSWAP[type(node.op)]()
        elif isinstance(node, ast.Compare):
            node.ops = [_CMPSWAP[type(node.ops[0])]()]
        elif isinstance(node, ast.Constant):
            node.value = 1.0 if node.value == 0.0 else 1.5 * node.value
        return ast.unparse(tree) + "\n"
    raise IndexError(index)


def dependents(tree_dir: Path, module: str) -> set[str]:
    """Stems of the package modules that import ``module`` (transitively), and its own."""
    pkg = tree_dir / "rehab_envs"
    files = list(pkg.rglob("*.py"))
    dotted = {f: ".".join(f.relative_to(tree_dir).with_suffix("").parts) for f in files}
    imports = {f: f.read_text() for f in files}
    want = {".".join(Path(module).with_suffix("").parts)}
    grew = True
    while grew:
        grew = False
        for f, text in imports.items():
            d = dotted[f]
            if d in want:
                continue
            if any(re.search(rf"\b{re.escape(w)}\b", text) or
                   re.search(rf"from {re.escape(w.rsplit('.', 1)[0])} import .*\b{w.rsplit('.', 1)[1]}\b", text)
                   for w in want):
                want.add(d)
                grew = True
    return {w.rsplit(".", 1)[1] for w in want}


def clear_cache(cache: Path, stems: set[str]) -> None:
    if not cache.exists():
        return
    for f in cache.rglob("*"):
        if f.is_file() and f.name.split(".", 1)[0] in stems:
            f.unlink()


def make_tree(tree_dir: Path) -> None:
    if tree_dir.exists():
        shutil.rmtree(tree_dir)
    ign = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for d in ("rehab_envs", "tests", "configs", "agents"):
        if (ROOT / d).exists():
            shutil.copytree(ROOT / d, tree_dir / d, ignore=ign)
    for f in ("pyproject.toml", "evaluate.py", "train.py", "README.md"):
        if (ROOT / f).exists():
            shutil.copy2(ROOT / f, tree_dir / f)


def run_tests(tree_dir: Path, tests, timeout_s: float) -> tuple[str, float, str]:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(tree_dir / ".numba")
    env["REHAB_ENVS_CACHE_DIR"] = str(tree_dir / ".cache")
    env["PYTHONPATH"] = str(tree_dir)
    env["MPLBACKEND"] = "Agg"
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "--rootdir", str(tree_dir), *[t for t in tests if (tree_dir / t).exists()]]
    t0 = time.time()
    try:
        r = subprocess.run(cmd, cwd=tree_dir, env=env, capture_output=True, text=True,
                           timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return "timeout", time.time() - t0, ""
    tail = (r.stdout + r.stderr).strip().splitlines()[-3:]
    return ("survived" if r.returncode == 0 else "killed"), time.time() - t0, " | ".join(tail)


def check_copy_is_imported(tree_dir: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(tree_dir), NUMBA_CACHE_DIR=str(tree_dir / ".numba"))
    out = subprocess.run([sys.executable, "-c", "import rehab_envs; print(rehab_envs.__file__)"],
                         cwd=tree_dir, env=env, capture_output=True, text=True, check=True).stdout
    if not Path(out.strip()).resolve().is_relative_to(tree_dir.resolve()):
        raise SystemExit(f"mutation: the copy is not the imported package ({out.strip()})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tree", type=Path, default=Path("/work/mut-tree"))
    ap.add_argument("--only", default="", help="substring of the module paths to mutate")
    ap.add_argument("--budget-min", type=float, default=35.0, help="stop after this wall time")
    ap.add_argument("--timeout-s", type=float, default=300.0, help="per mutant")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--max-per-target", type=int, default=0, help="cap every target (0: TARGETS' caps)")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the copy")
    ap.add_argument("--named", action="store_true",
                    help="run only the issue's named mutants (NAMED)")
    a = ap.parse_args(argv)

    targets = [t for t in TARGETS if a.only in t.module]
    mutants = enumerate_mutants(targets, a.max_per_target)
    if a.list:
        for m in mutants:
            print(f"{m.target.module}:{m.line} {m.function} {m.kind}: {m.desc}")
        print(f"{len(mutants)} mutants")
        return 0
    tree_dir = a.tree.resolve()
    if tree_dir == ROOT or ROOT in tree_dir.parents and tree_dir.name != "mut-tree":
        raise SystemExit("mutation: --tree must not be the repository itself")
    make_tree(tree_dir)
    check_copy_is_imported(tree_dir)
    if a.named:
        try:
            for mod, old, new, desc in NAMED:
                path = tree_dir / mod
                orig = path.read_text()
                if orig.count(old) != 1:
                    raise SystemExit(f"mutation: named mutant {desc!r} does not apply once")
                clear_cache(tree_dir / ".numba", dependents(tree_dir, mod))
                path.write_text(orig.replace(old, new))
                try:
                    st, sec, det = run_tests(tree_dir, NAMED_TESTS, a.timeout_s)
                finally:
                    path.write_text(orig)
                print(f"{st:9s} {sec:5.0f} s  {desc}: {det}", flush=True)
        finally:
            if not a.keep:
                shutil.rmtree(tree_dir, ignore_errors=True)
        return 0
    t_start = time.time()
    try:
        for t in dict.fromkeys(m.target.tests for m in mutants):   # baselines must pass
            st, sec, det = run_tests(tree_dir, t, a.timeout_s * 3)
            print(f"baseline {' '.join(t)}: {st} in {sec:.0f} s", flush=True)
            if st != "survived":
                raise SystemExit(f"mutation: baseline fails, fix first: {det}")
        for m in mutants:
            if time.time() - t_start > a.budget_min * 60:
                m.status = "not run (budget)"
                continue
            path = tree_dir / m.target.module
            orig = path.read_text()
            clear_cache(tree_dir / ".numba", dependents(tree_dir, m.target.module))
            path.write_text(mutated_source(orig, m.index))
            try:
                m.status, m.seconds, m.detail = run_tests(tree_dir, m.target.tests, a.timeout_s)
            finally:
                path.write_text(orig)
            print(f"{m.status:9s} {m.seconds:5.0f} s  {m.target.module}:{m.line} {m.function} "
                  f"{m.kind}: {m.desc}", flush=True)
        clear_cache(tree_dir / ".numba", {Path(t.module).stem for t in targets})
    finally:
        if not a.keep:
            shutil.rmtree(tree_dir, ignore_errors=True)

    print("\nmutation score per module (killed incl. timeouts / run; not run by budget):")
    for mod in dict.fromkeys(m.target.module for m in mutants):
        ms = [m for m in mutants if m.target.module == mod]
        run = [m for m in ms if m.status in ("killed", "survived", "timeout")]
        k = sum(m.status in ("killed", "timeout") for m in run)
        print(f"  {mod}: {k}/{len(run)} killed, {len(ms) - len(run)} not run")
    surv = [m for m in mutants if m.status == "survived"]
    if surv:
        print("\nsurvivors:")
        for m in surv:
            print(f"  {m.target.module}:{m.line} {m.function} {m.kind}: {m.desc}")
    if a.out:
        a.out.write_text(json.dumps([dict(module=m.target.module, function=m.function,
                                          line=m.line, kind=m.kind, desc=m.desc,
                                          status=m.status, seconds=round(m.seconds, 1))
                                     for m in mutants], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
