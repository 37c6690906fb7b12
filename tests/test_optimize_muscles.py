"""The muscle inversion of harness/optimize/muscles.py against the muscle model it inverts."""

from __future__ import annotations

import numpy as np
import pytest

from harness.optimize.muscles import onset_ms, relative_force, required_excitations
from skijump_fmu.muscle import MuscleModel, MuscleParameters
from skijump_fmu.muscle.model import _derive, ce_velocity

POSTURE = np.array([50.0, 77.0, 32.0])


def test_force_velocity_inverse_round_trips():
    p = MuscleParameters()
    d = _derive(p)
    f = np.linspace(0.05, 1.45, 60)[:, None] * np.ones(3)
    v = ce_velocity(f, d, p.a_rel, p.ecc_asymptote, p.ecc_limit)
    assert relative_force(v, d, p) == pytest.approx(f, rel=1e-9)


def test_isometric_hold_needs_the_equilibrium_activation():
    t = np.arange(0.0, 0.2, 1e-3)
    moments = np.tile([90.0, 44.0, 94.0], (len(t), 1))
    req = required_excitations(t, np.tile(POSTURE, (len(t), 1)), moments)
    expected = MuscleModel().equilibrium_activation(moments[0], POSTURE)
    assert req["a"] == pytest.approx(np.tile(expected, (len(t), 1)), rel=1e-9)
    assert req["u"] == pytest.approx(req["a"], rel=1e-9)
    assert all(req["feasible"].values())


def test_the_required_excitation_makes_the_muscle_deliver_the_moment():
    """A 30 N.m rise in 60 ms at fixed posture: the muscle stepped with the inverted excitations reproduces it."""
    h = 1e-3
    t = np.arange(0.0, 0.3, h)
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - 0.1) / 0.06, 0.0, 1.0))  # smooth: a corner needs u < 0
    moments = np.column_stack([50.0 + 30.0 * ramp, 40.0 + 20.0 * ramp, 80.0 + 30.0 * ramp])
    angles = np.tile(POSTURE, (len(t), 1))
    req = required_excitations(t, angles, moments)
    assert all(req["feasible"].values())
    model = MuscleModel()
    model.initialize(POSTURE, req["a"][0])
    produced = [model.moments()]
    for k in range(len(t) - 1):
        model.step(POSTURE, np.zeros(3), req["u"][k], h)
        produced.append(model.moments())
    err = np.max(np.abs(np.array(produced) - moments), axis=0)
    assert np.all(err < 1.5), err  # N.m: the excitations are held over 1 ms steps, the inversion is continuous
    # the excitation leads the moment: it must rise before the moment does (activation and SEE take time)
    for i in range(3):
        assert onset_ms(req["u"][:, i], t, 0.13, 0.0) > onset_ms(moments[:, i], t, 0.13, 0.0)
