"""Communication-step independence: the fixed internal step decides the trajectory, not the importer."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import K120_HRS

TOLERANCE = 1e-6  # relative, on take-off time and speed
STOP = 9.0  # past the take-off (about 7.6 s)


def _takeoff(time, speed):
    return float(time), float(speed)


@pytest.fixture(scope="module")
def reference(fmpy_k120_1ms):
    r = fmpy_k120_1ms
    return _takeoff(r["takeoff_time"][-1], r["takeoff_speed"][-1])


@pytest.mark.parametrize("interval", [2e-3, 10e-3])
def test_fixed_intervals_give_the_same_takeoff(fmu, fmpy_k120_1ms, reference, interval):
    from fmpy import simulate_fmu

    r = simulate_fmu(fmu, start_time=0.0, stop_time=STOP, output_interval=interval, start_values=K120_HRS)
    assert r["time"][1] == pytest.approx(interval)
    time, speed = _takeoff(r["takeoff_time"][-1], r["takeoff_speed"][-1])
    assert abs(time - reference[0]) <= TOLERANCE * reference[0]
    assert abs(speed - reference[1]) <= TOLERANCE * reference[1]
    # and the trajectory at shared communication points
    stride = round(interval / 1e-3)
    shared = fmpy_k120_1ms[: len(r) * stride : stride]
    assert np.allclose(r["time"], shared["time"], rtol=0, atol=1e-9)
    for name in ("distance", "speed", "normal_force", "knee_moment"):
        assert np.max(np.abs(r[name] - shared[name]) / np.maximum(np.abs(shared[name]), 1.0)) <= TOLERANCE, name


def test_variable_schedule_gives_the_same_takeoff(make_slave, reference):
    """Steps of 0.4 ms to 15.7 ms, none a multiple of the internal step, cycled."""
    slave = make_slave()
    assert slave.initialize(K120_HRS) == 0
    sizes = itertools.cycle([4e-4, 1.3e-3, 7.1e-3, 2.2e-3, 1.57e-2, 9e-4, 3.3e-3])
    steps = 0
    while slave.time < STOP:
        assert slave.do_step(next(sizes)) == 0, slave.messages[-3:]
        steps += 1
    assert steps > 1000
    time, speed = slave.get("takeoff_time"), slave.get("takeoff_speed")
    assert abs(time - reference[0]) <= TOLERANCE * reference[0]
    assert abs(speed - reference[1]) <= TOLERANCE * reference[1]


def test_a_nonzero_start_time_shifts_only_the_clock(fmu, reference):
    from fmpy import simulate_fmu

    r = simulate_fmu(fmu, start_time=2.0, stop_time=2.0 + STOP, output_interval=1e-2, start_values=K120_HRS)
    assert r["time"][0] == 2.0
    assert abs(r["takeoff_time"][-1] - (reference[0] + 2.0)) <= TOLERANCE * reference[0]
    assert abs(r["takeoff_speed"][-1] - reference[1]) <= TOLERANCE * reference[1]
