"""The package as users install it: every package in the wheel, and a plain (non-editable) install that builds
the FMUs and runs the paper's scenario from another directory, finding the FMU by the one lookup order."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, build_env

from harness import paths
from harness.scenario import tomllib

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_every_python_package_of_the_checkout_is_listed_for_the_wheel():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("harness", "skijump_fmu")
             for p in (ROOT / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert found | {"harness.fmu_src"} == listed


def test_the_light_run_extra_has_no_dask():
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert not any("dask" in r or "tqdm" in r for r in extras["run"])
    assert "scipy" not in " ".join(PYPROJECT["project"]["dependencies"])


def test_one_lookup_order_for_every_fmu(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setenv(paths.FMU_ENV, str(tmp_path / "env" / "skijump_inrun.fmu"))
    order = paths.fmu_candidates("muscle_torque.fmu")
    assert order[0] == tmp_path / "env" / "muscle_torque.fmu"  # the other FMUs: in $SKIJUMP_FMU's folder
    assert order[1] == tmp_path / "dist" / "muscle_torque.fmu"
    assert order[-1] == tmp_path / "data" / "skijump_inrun" / "dist" / "muscle_torque.fmu"
    assert paths.fmu_candidates(path="x.fmu") == [Path("x.fmu")]
    (tmp_path / "dist").mkdir()
    (tmp_path / "dist" / "pd_controller.fmu").write_bytes(b"not a zip")  # ./dist comes before the checkout's
    with pytest.raises(paths.FmuNotFoundError, match="not an FMU"):
        paths.find_fmu(name="pd_controller.fmu")
    with pytest.raises(paths.FmuNotFoundError, match="build-fmu"):
        paths.find_fmu(name="no_such.fmu")


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """A fresh venv with a wheel of this checkout installed (not editable); its dependencies are this
    interpreter's (a .pth file), so that nothing but the project itself is installed again."""
    tmp = tmp_path_factory.mktemp("installed")
    wheels, source = tmp / "wheels", tmp / "source"  # a copy: setuptools writes build/ into the source tree
    top_level = {".git", ".venv", "dist", "build", "results"}
    shutil.copytree(ROOT, source, ignore=lambda folder, names: [
        n for n in names if (Path(folder) == ROOT and n in top_level) or n == "__pycache__" or n.endswith(
            (".egg-info", "_cache"))])
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(source)],
                          capture_output=True, text=True, env=build_env(), cwd=tmp, check=False, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (wheel,) = wheels.glob("skijump_inrun-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    (Path(purelib) / "_skijump_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    proc = subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                          capture_output=True, text=True, env=build_env(), cwd=tmp, check=False, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in build_env().items() if k not in ("PYTHONPATH", paths.FMU_ENV)}
    env["XDG_DATA_HOME"] = str(tmp / "data")
    return {"wheel": wheel, "venv": venv, "python": python, "cwd": elsewhere, "env": env,
            "user_dist": tmp / "data" / "skijump_inrun" / "dist"}


def test_the_wheel_carries_the_fmu_sources_and_the_scenarios(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    for name in ("harness/fmu_src/skijump_inrun.py", "harness/fmu_src/inrun_slave.py", "harness/fmu_src/bundle.py",
                 "harness/fmu_src/skijump_inrun_fmi3.py", "harness/fmu_src/muscle_torque.py",
                 "harness/fmu_src/shim/fmi2_status_shim.c", "harness/fmu_src/pd_controller/pd_controller.c",
                 "harness/scenarios/k120-hrs.toml", "harness/build/inrun.py", "skijump_fmu/muscle/__init__.py"):
        assert name in names, name
    assert not [n for n in names if n.startswith(("tests/", "dist/", "fmu_src/"))]


def test_a_plain_install_builds_the_fmus_and_runs_k120_from_another_directory(installed):
    run = {"cwd": installed["cwd"], "env": installed["env"], "capture_output": True, "text": True, "check": False}
    where = subprocess.run([str(installed["python"]), "-c", "import harness; print(harness.__file__)"], **run)
    assert str(installed["venv"]) in where.stdout, where.stdout + where.stderr  # the installed copy, not ours
    harness_cli = installed["venv"] / "bin" / "skijump-harness"
    proc = subprocess.run([str(harness_cli), "build-fmu", "--fmu-only"], timeout=900, **run)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for name in ("skijump_inrun.fmu", "skijump_inrun_integers.fmu", "muscle_torque.fmu"):
        assert (installed["user_dist"] / name).is_file(), proc.stdout + proc.stderr
    proc = subprocess.run([str(harness_cli), "run", "k120-hrs", "--no-gif", "--out", "k120"], timeout=900, **run)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "takeoff_speed" in proc.stdout and "Traceback" not in proc.stderr
    out = installed["cwd"] / "k120"
    assert (out / "summary.json").is_file() and list(out.glob("*.png")), sorted(os.listdir(out))
