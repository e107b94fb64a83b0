"""The package works outside the checkout: populations ship inside it, users can add more."""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from rehab_envs.patients import make_patient
from rehab_envs.patients.population import POPULATION_DIR, available_populations

ROOT = Path(__file__).resolve().parents[1]
BUILTIN = {"healthy", "mild", "moderate", "severe", "spastic", "tremor", "fatiguing", "mixed"}


def test_builtin_populations_live_inside_the_package():
    assert POPULATION_DIR.is_relative_to(ROOT / "rehab_envs")
    assert BUILTIN <= set(available_populations())


def test_user_directory_adds_populations(tmp_path, monkeypatch):
    (tmp_path / "weak.yaml").write_text("params:\n  strength: 0.2\n")
    monkeypatch.setenv("REHAB_ENVS_PATIENT_DIR", str(tmp_path))
    names = set(available_populations())
    assert "weak" in names and BUILTIN <= names          # added, not replacing
    assert make_patient("weak").sample_params(__import__("numpy").random.default_rng(0)).strength == 0.2
    moderate = make_patient("moderate")          # still the builtin (strength U[0.3, 0.6])
    assert moderate.name == "moderate"
    assert 0.3 <= moderate.sample_params(np.random.default_rng(0)).strength <= 0.6


def test_a_user_population_shadowing_a_builtin_is_an_error(tmp_path, monkeypatch):
    (tmp_path / "moderate.yaml").write_text("params:\n  strength: 0.9\n")
    monkeypatch.setenv("REHAB_ENVS_PATIENT_DIR", str(tmp_path))
    with pytest.raises(ValueError, match="defined twice"):
        make_patient("moderate")


def test_a_missing_user_directory_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv("REHAB_ENVS_PATIENT_DIR", str(tmp_path / "nope"))
    with pytest.raises(ValueError, match="is not a directory"):
        make_patient("moderate")


@pytest.mark.slow
def test_a_wheel_installed_in_a_fresh_venv_makes_the_default_env(tmp_path):
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(wheels), str(ROOT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = wheels.glob("rehab_envs-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # the dependencies (numpy, numba, mujoco, gymnasium, ...) come from this venv's
    # site-packages, appended after the fresh one's, so the package itself is the wheel's
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                        "--no-deps", str(whl)], capture_output=True, text=True)
    if r.returncode != 0:  # pip without --python support: install with the wheel's files
        import zipfile
        zipfile.ZipFile(whl).extractall(site)
    code = ("import gymnasium as gym, rehab_envs, pathlib; "
            "assert pathlib.Path(rehab_envs.__file__).is_relative_to(pathlib.Path(r'%s')), "
            "rehab_envs.__file__; "
            "env = gym.make('rehab_envs/FiveBarCT-v0'); obs, info = env.reset(seed=0); "
            "print(info['patient']['population'], obs.shape)" % site)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "REHAB_ENVS_PATIENT_DIR")}
    env["REHAB_ENVS_CACHE_DIR"] = str(tmp_path / "cache")
    r = subprocess.run([py, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["mixed", "(15,)"]      # every id defaults to mixed
