"""The driven 4-DOF body: equivalence with the rigid dummy, offsets and absolute moments."""

from __future__ import annotations

import numpy as np
import pytest

from skijump_fmu import InrunModel, simulate
from skijump_fmu.interface import OUTPUT_NAMES


def test_zero_offsets_reproduce_the_rigid_dummy():
    rigid = simulate({}, stop_time=8.0, output_interval=1e-3)
    driven = simulate({"driven": 1}, stop_time=8.0, output_interval=1e-3)
    for joint, start in (("ankle", 50.0), ("knee", 77.0), ("hip", 32.0)):
        assert np.max(np.abs(driven[f"{joint}_angle"] - start)) < 1e-9
    for name in OUTPUT_NAMES:
        scale = max(np.max(np.abs(rigid[name])), 1.0)
        assert np.max(np.abs(driven[name] - rigid[name])) <= 1e-6 * scale, name


def run_with(offsets, mode=0, until=1.0):
    model = InrunModel(moment_mode=mode, start_distance=60.0)
    model.initialize()
    model.inputs.update(offsets)
    model.advance(until)
    return model.outputs()


def test_positive_knee_offset_extends_the_knee():
    out = run_with({"knee_moment_offset": 20.0}, until=0.3)
    assert out["knee_angle"] > 77.5 and out["knee_rate"] > 0.0
    flex = run_with({"knee_moment_offset": -20.0}, until=0.3)
    assert flex["knee_angle"] < 76.5


@pytest.mark.parametrize("joint,start", [("ankle", 50.0), ("hip", 32.0)])
def test_positive_offset_extends_each_joint(joint, start):
    out = run_with({f"{joint}_moment_offset": 10.0}, until=0.3)
    assert out[f"{joint}_angle"] > start + 0.5


def test_absolute_mode_with_zero_input_collapses_the_posture():
    out = run_with({}, mode=1, until=0.4)
    assert out["knee_angle"] < 70.0 and out["hip_angle"] < 30.0
    assert out["knee_moment"] == 0.0 and out["hip_moment"] == 0.0


def test_absolute_mode_with_the_holding_moments_holds():
    model = InrunModel(start_distance=60.0)
    model.initialize()
    hold = model.outputs()
    absolute = InrunModel(moment_mode=1, start_distance=60.0, c_d=0.0)
    absolute.initialize()
    # On a drag-free straight the holding moments are constant; applying them absolutely holds.
    ref = InrunModel(start_distance=60.0, c_d=0.0)
    ref.initialize()
    ref_out = ref.outputs()
    absolute.inputs.update(ankle_moment_offset=ref_out["ankle_moment"], knee_moment_offset=ref_out["knee_moment"],
                           hip_moment_offset=ref_out["hip_moment"])
    absolute.advance(1.0)
    out = absolute.outputs()
    assert abs(out["knee_angle"] - 77.0) < 1e-6 and abs(out["hip_angle"] - 32.0) < 1e-6
    assert hold["knee_moment"] > 0.0


def test_joint_positions_follow_the_posture():
    """The joint-position outputs sit at the segment lengths of the body, in both modes, and move
    when a moment offset bends the posture."""
    from skijump_fmu.body import Body

    leg, thigh, ub = (s.length for s in Body().segments[1:])
    for params in ({}, {"driven": 1}):
        r = simulate(params, stop_time=6.0, output_interval=0.05)
        for (a, b), length in ((("ankle", "knee"), leg), (("knee", "hip"), thigh), (("hip", "head"), ub)):
            d = np.hypot(r[f"x_{b}"] - r[f"x_{a}"], r[f"y_{b}"] - r[f"y_{a}"])
            assert np.max(np.abs(d - length)) < 1e-12
    still = simulate({"start_distance": 60.0}, stop_time=0.5, output_interval=0.05)
    pushed = InrunModel(start_distance=60.0)
    pushed.initialize()
    pushed.inputs["knee_moment_offset"] = 30.0
    pushed.advance(0.5)
    assert abs(pushed.outputs()["y_hip"] - still["y_hip"][-1]) > 1e-3
