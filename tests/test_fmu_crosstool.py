"""Other importers run the K120 HRS scenario and agree with fmpy."""

from __future__ import annotations

import pytest
from conftest import K120_HRS, run_importer

AGREEMENT = 1e-9  # relative, on the take-off speed


def _fmpy_takeoff(result):
    return float(result["takeoff_speed"][-1]), float(result["takeoff_time"][-1])


@pytest.mark.parametrize("tool", ["libcosimpy", "ecospy"])
def test_takeoff_speed_agrees_with_fmpy(fmu, fmpy_k120_1ms, tool):
    speed, time = _fmpy_takeoff(fmpy_k120_1ms)
    assert speed > 0.0
    result = run_importer(tool, fmu, parameters=K120_HRS, stop=9.0, step=1e-3)
    assert result["finished"], (result["returncode"], result["stderr"][-2000:])
    assert result["time"] == pytest.approx(9.0, abs=2e-3)
    assert abs(result["takeoff_speed"] - speed) <= AGREEMENT * speed, (result["takeoff_speed"], speed)
    assert abs(result["takeoff_time"] - time) <= AGREEMENT * time, (result["takeoff_time"], time)
