"""The build: a valid, reproducible FMU that carries its own core package."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest
from conftest import ROOT, build_env, finished


def test_validate_fmu_reports_no_problems(fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(fmu) == []


def test_fmutool_check_passes(fmu):
    pytest.importorskip("fmu_manipulation_toolbox")
    code = ("import sys\nfrom fmu_manipulation_toolbox.cli.fmutool import fmutool\n"
            "sys.argv = ['fmutool', '-input', sys.argv[1], '-check']\nsys.exit(fmutool())\n")
    proc = subprocess.run([sys.executable, "-c", code, fmu], capture_output=True, text=True, check=False,
                          env=build_env())
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    assert "seems to be compliant with FMI-2.0" in output, output
    assert "No semantic error" in output, output
    assert "ERROR" not in output, output


def test_zip_layout(fmu):
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
    # The core is bundled under a unique name (a digest of its sources), so nothing a host has
    # imported can shadow it; the adapter imports that name.
    from build_fmu import bundle_name

    core = f"resources/{bundle_name()}/"
    assert bundle_name().startswith("skijump_inrun_core_")
    assert {"modelDescription.xml", "binaries/linux64/skijump_inrun.so", "binaries/win64/skijump_inrun.dll",
            "resources/slavemodule.txt", "resources/skijump_inrun.py", core + "__init__.py",
            core + "interface.py", core + "model.py"} <= names
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    assert not [n for n in names if n.startswith("resources/skijump_fmu/")]
    with zipfile.ZipFile(fmu) as z:
        adapter = z.read("resources/skijump_inrun.py").decode()
    assert f'CORE_PACKAGE = "{bundle_name()}"' in adapter
    bundled = {n.removeprefix(core) for n in names if n.startswith(core)}
    shipped = {p.relative_to(ROOT / "skijump_fmu").as_posix() for p in (ROOT / "skijump_fmu").rglob("*.py")
               if "__pycache__" not in p.parts}
    assert shipped <= bundled


def test_summary_names_platforms_and_size(fmu_build):
    out = fmu_build["stdout"]
    assert "linux64" in out and "win64" in out
    assert "KiB" in out and "validate_fmu: no problems" in out


def test_build_is_reproducible(fmu_build, tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out-dir", str(tmp_path), "--fmu-only"],
                          capture_output=True, text=True, env=build_env(), cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "skijump_inrun.fmu").read_bytes() == fmu_build["fmu"].read_bytes()


def test_missing_build_package_is_named(tmp_path):
    blocker = tmp_path / "block" / "pythonfmu"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ModuleNotFoundError('blocked', name='pythonfmu')\n")
    env = build_env()
    env["PYTHONPATH"] = str(tmp_path / "block")
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out-dir", str(tmp_path / "out")],
                          capture_output=True, text=True, env=env, cwd=tmp_path, check=False)
    assert proc.returncode != 0
    assert "'pythonfmu" in proc.stderr and "pip install" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out" / "skijump_inrun.fmu").exists()


def test_fmu_runs_on_its_bundled_core(fmu, tmp_path):
    """The FMU imports its core from its own resources/, even when the host has imported the source
    tree's skijump_fmu first (modules are shared per process)."""
    from build_fmu import bundle_name

    code = (
        "import sys\n"
        "import skijump_fmu\n"
        "from fmpy import simulate_fmu\n"
        f"r = simulate_fmu({fmu!r}, stop_time=0.05, output_interval=0.01)\n"
        f"print(sys.modules[{bundle_name()!r}].__file__)\n"
        "print(r['distance'][-1])\n"
    )
    env = build_env()
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                          check=False)
    assert finished(proc, last_line_prefix=""), (proc.returncode, proc.stderr)
    module_file, distance = proc.stdout.split()[-2:]
    assert "resources" in module_file and not module_file.startswith(str(ROOT))
    assert float(distance) > 0.0
