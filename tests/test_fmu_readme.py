"""The README's "Using the FMU in other tools" snippets run as written and print the right take-off."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, build_env, finished

SNIPPET = re.compile(r"<!-- fmu-snippet (\w+) -->\n```python\n(.*?)```", re.DOTALL)
TOOLS = ("fmpy", "libcosimpy", "ecospy")


def snippets() -> dict[str, str]:
    return dict(SNIPPET.findall((ROOT / "README.md").read_text(encoding="utf-8")))


def test_there_is_a_snippet_per_importer():
    assert set(snippets()) == set(TOOLS)


@pytest.mark.parametrize("tool", TOOLS)
def test_snippet_runs_and_prints_the_takeoff(fmu, fmpy_k120_1ms, tmp_path, tool):
    import importlib.util

    if importlib.util.find_spec(tool) is None:
        pytest.skip(f"{tool} is not installed")
    (tmp_path / "dist").mkdir()
    shutil.copy(fmu, tmp_path / "dist" / "skijump_inrun.fmu")
    env = build_env()
    if tool == "ecospy":
        env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(Path(sys.prefix) / "lib"),
                                                             env.get("LD_LIBRARY_PATH")) if p)
    proc = subprocess.run([sys.executable, "-c", snippets()[tool]], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300, check=False)
    assert finished(proc, last_line_prefix="take-off at"), (proc.returncode, proc.stdout, proc.stderr[-2000:])
    match = re.search(r"take-off at ([\d.]+) s, ([\d.]+) m/s", proc.stdout)
    assert match, proc.stdout
    time, speed = float(match.group(1)), float(match.group(2))
    assert time == pytest.approx(float(fmpy_k120_1ms["takeoff_time"][-1]), abs=1e-4)
    assert speed == pytest.approx(float(fmpy_k120_1ms["takeoff_speed"][-1]), abs=1e-4)
