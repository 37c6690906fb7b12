"""The optimiser's QP solver (harness/optimize/qp.py) on problems with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from harness.optimize.qp import InfeasibleError, solve_qp


def test_box_constrained_least_squares_is_clipped():
    # min (c0 - 3)^2 + (c1 + 3)^2 subject to c0 <= 1, -c1 <= 1: the answer is the box corner (1, -1)
    c, info = solve_qp(np.eye(2), np.array([-3.0, 3.0]), np.array([[1.0, 0.0], [0.0, -1.0]]), np.array([1.0, 1.0]))
    assert c == pytest.approx([1.0, -1.0], abs=1e-12)
    assert info["max_violation"] == 0.0


def test_rate_limited_step_ramps_at_the_cap():
    """Track a unit step from 0 with |c_k - c_k-1| <= r: the optimum ramps at the cap, then holds 1.

    The same structure as a joint moment that must follow the rigid dummy's jump under a rate cap."""
    n, r = 40, 0.1
    target = np.ones(n)
    diff = np.eye(n) - np.eye(n, k=-1)  # c_k - c_{k-1}, with c_{-1} = 0
    c, _ = solve_qp(np.eye(n), -target, np.vstack([diff, -diff]), np.full(2 * n, r), mu=1e-12)
    ramp = np.minimum(r * np.arange(1, n + 1), 1.0)
    assert c == pytest.approx(ramp, abs=1e-7)


def _slsqp(s, r, g, b):
    return minimize(lambda x: 0.5 * np.sum((s @ x + r) ** 2), np.zeros(s.shape[1]), jac=lambda x: s.T @ (s @ x + r),
                    constraints=[{"type": "ineq", "fun": lambda x: b - g @ x, "jac": lambda x: -g}],
                    method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000})


def test_random_problems_agree_with_slsqp():
    rng = np.random.default_rng(7)
    for _ in range(5):
        s, r = rng.normal(size=(30, 6)), rng.normal(size=30)
        g, b = rng.normal(size=(20, 6)), rng.uniform(0.05, 0.3, 20)
        c, info = solve_qp(s, r, g, b, mu=1e-12)
        ref = _slsqp(s, r, g, b)
        assert info["max_violation"] <= 1e-9
        assert 0.5 * np.sum((s @ c + r) ** 2) <= ref.fun + 1e-9
        assert c == pytest.approx(ref.x, abs=1e-6)


def test_infeasible_constraints_are_reported():
    with pytest.raises(InfeasibleError):
        solve_qp(np.eye(1), np.zeros(1), np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]))
