"""Rates of moment change within constant contact, steps at contact events, the 10-ms metric (synthetic data)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.analysis import event_jumps, max_change_within, results_table, segment_rates

T = np.round(np.arange(0.0, 0.2 + 1e-12, 1e-3), 6)
EVENTS = np.where(T < 0.1, 0, 1)  # one contact event between t = 0.099 and 0.100


def test_a_step_at_a_contact_event_is_not_differenced():
    m = np.where(T < 0.1, 100.0, 170.0) + 50.0 * T  # 50 N.m/s ramp everywhere, +70 N.m step at the event
    rate = segment_rates(T, m, EVENTS)
    np.testing.assert_allclose(rate, 50.0, rtol=1e-9)  # the step never shows up as a rate
    naive = np.gradient(m, T)
    assert naive.max() > 30000.0  # what differencing across the event would have claimed
    np.testing.assert_allclose(event_jumps(m, EVENTS), [70.05], rtol=1e-9)


def test_segments_of_one_sample_have_no_rate():
    ev = EVENTS.copy()
    ev[50] = 7  # a lone sample between two events
    rate = segment_rates(T, np.sin(T), ev)
    assert math.isnan(rate[50]) and np.isfinite(rate[49]) and np.isfinite(rate[51])


def test_largest_change_within_10_ms_spans_the_step():
    m = np.where(T < 0.1, 100.0, 170.0) + 50.0 * T
    assert max_change_within(T, m) == pytest.approx(70.0 + 50.0 * 0.010, rel=1e-9)
    ramp = 1000.0 * T  # 1000 N.m/s: 10 N.m in 10 ms
    assert max_change_within(T, ramp) == pytest.approx(10.0, rel=1e-9)
    assert max_change_within(T, ramp, window=0.02) == pytest.approx(20.0, rel=1e-9)


def test_the_10_ms_metric_is_undefined_for_coarse_output():
    t = np.arange(0.0, 1.0, 0.05)
    assert math.isnan(max_change_within(t, t * 3.0))
    assert math.isnan(max_change_within(t[:1], t[:1]))


def test_results_table_puts_paper_values_beside_ours():
    table = results_table([("k120-hrs", {"takeoff_speed": 23.69, "inrun_time": 7.63}, {"takeoff_speed": 24.2})],
                          keys=["takeoff_speed", "inrun_time"])
    lines = table.splitlines()
    assert lines[0].split() == ["quantity", "unit", "k120-hrs", "paper", "dev."]
    assert lines[2].split() == ["takeoff_speed", "m/s", "23.69", "24.20", "-2.1%"]
    assert lines[3].split() == ["inrun_time", "s", "7.63"]
