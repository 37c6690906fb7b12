"""The FMU against the core: the same numbers, to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from skijump_fmu import simulate
from skijump_fmu.interface import INPUT_NAMES, OUTPUT_NAMES

TOLERANCE = 1e-12  # relative, or absolute where |value| < 1
# fmpy and np.interp interpolate the input signals with different formulas, so the applied inputs differ in
# the last bit; ratios such as cop_from_toe = moment / force amplify that to a few 1e-12.
INPUT_TOLERANCE = 1e-10


def test_k120_hrs_equals_the_core_on_every_output(fmpy_k120_1ms, core_k120_1ms, gap):
    fmu, core = fmpy_k120_1ms, core_k120_1ms
    assert len(fmu) == len(core) == 12001
    assert np.array_equal(fmu["time"], core["time"])
    assert set(OUTPUT_NAMES) <= set(fmu.dtype.names)
    worst = {name: gap(fmu[name], core[name]) for name in OUTPUT_NAMES}
    assert max(worst.values()) <= TOLERANCE, {k: v for k, v in worst.items() if v > TOLERANCE}


def test_inputs_reach_the_core(fmu, gap):
    """Time-varying wind and joint-moment offsets, interpolated at communication points by both sides."""
    from fmpy import simulate_fmu

    t = np.linspace(0.0, 2.0, 9)
    signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in INPUT_NAMES])
    signals["time"] = t
    signals["wind_x"] = -3.0 * np.sin(t)
    signals["wind_y"] = 0.5 * t
    signals["knee_moment_offset"] = 20.0 * np.sin(3 * t)
    signals["ankle_moment_offset"] = -5.0 * t
    signals["hip_moment_offset"] = 4.0 * np.cos(t)
    params = {"c_d": 0.31, "c_f": 0.03, "start_distance": 47.0}
    fmu_result = simulate_fmu(fmu, start_time=0.0, stop_time=2.0, output_interval=1e-3, start_values=params,
                              input=signals)
    core_result = simulate(parameters=params, stop_time=2.0, output_interval=1e-3, inputs=signals)
    worst = {name: gap(fmu_result[name], core_result[name]) for name in OUTPUT_NAMES}
    assert max(worst.values()) <= INPUT_TOLERANCE, {k: v for k, v in worst.items() if v > INPUT_TOLERANCE}
    # the inputs did act: the driven body moved its knee
    assert np.ptp(fmu_result["knee_angle"]) > 0.01


def test_runs_on_to_the_stop_time_with_outputs_frozen_after_takeoff(fmpy_k120_1ms):
    r = fmpy_k120_1ms
    assert r["time"][-1] == pytest.approx(12.0)
    after = np.nonzero(r["takeoff"] > 0.5)[0]
    assert after.size, "no take-off within 12 s"
    first = after[0]
    assert np.all(r["takeoff"][first:] > 0.5)
    assert 7.0 < r["takeoff_time"][first] < 8.5 and 20.0 < r["takeoff_speed"][first] < 28.0
    frozen = r[first:]
    for name in OUTPUT_NAMES:
        assert np.all(frozen[name] == frozen[name][0]), name
    assert np.all(r["phase"][first:] == 3)


def test_outputs_at_t0_are_the_posture_at_rest(fmpy_k120_1ms):
    r0 = fmpy_k120_1ms[0]
    assert r0["time"] == 0.0 and r0["distance"] == 0.0 and r0["speed"] == 0.0
    assert r0["normal_force"] > 0.0 and r0["x_toe"] < 0.0
    assert r0["takeoff"] == 0.0 and r0["takeoff_speed"] == 0.0
