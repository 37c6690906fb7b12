"""Solve the release distance that gives a target take-off speed, as the paper chose its 70 m and 47 m."""

from __future__ import annotations

from dataclasses import dataclass

from scipy.optimize import brentq

from harness import backend
from harness.scenario import Scenario

# The take-off speed is interpolated to the edge by the FMU and the internal step is fixed, so a coarse
# output interval gives the same take-off speed; it only saves output work while solving.
SOLVE_OUTPUT_INTERVAL = 0.05


@dataclass
class SolveResult:
    """Release distance (m) and the take-off speed (m/s) it gives; ``evaluations`` simulations were run."""

    start_distance: float
    takeoff_speed: float
    evaluations: int
    history: list


def takeoff_speed(scenario: Scenario, start_distance: float, fmu_path=None, backend_name=None) -> float:
    """Take-off speed (m/s) of ``scenario`` released ``start_distance`` m before E1."""
    params = {**scenario.parameters, "start_distance": float(start_distance)}
    res = backend.simulate(params, scenario.stop_time, max(scenario.output_interval, SOLVE_OUTPUT_INTERVAL),
                           scenario.input_array(), fmu_path=fmu_path, backend=backend_name)
    if not bool(res["takeoff"][-1]):
        raise backend.SimulationError(f"no take-off by stop_time = {scenario.stop_time:g} s at start_distance = "
                                      f"{start_distance:g} m; raise simulation.stop_time")
    return float(res["takeoff_speed"][-1])


def solve_start_distance(scenario: Scenario, target: float, tol: float = 0.002, fmu_path=None,
                         backend_name=None, low: float = 0.5, high: float | None = None) -> SolveResult:
    """Release distance (m) for take-off speed ``target`` (m/s), by Brent's method on [low, straight_length].

    Args:
        scenario: the scenario whose other settings are kept.
        target: wanted take-off speed, m/s.
        tol: tolerance on the speed, m/s (the distance is refined until the speed is within it).
        low, high: bracket of release distances, m (high defaults to the straight's length).

    Raises:
        ValueError: the target is not reachable inside the bracket.
    """
    if high is None:
        high = float(scenario.parameters.get("straight_length", 95.0))
    history = []

    def f(d):
        v = takeoff_speed(scenario, d, fmu_path, backend_name)
        history.append((float(d), v))
        return v - target

    f_low, f_high = f(low), f(high)
    if f_low * f_high > 0:
        raise ValueError(f"target take-off speed {target:g} m/s is outside [{history[0][1]:.3f}, "
                         f"{history[1][1]:.3f}] m/s reachable with start_distance in [{low:g}, {high:g}] m")
    # speed grows like sqrt(distance): dv/dd > ~0.1 m/s per m near 70 m, so xtol = tol / 5 m is ample
    d = brentq(f, low, high, xtol=tol / 5.0, rtol=1e-12)
    v = takeoff_speed(scenario, d, fmu_path, backend_name)
    history.append((float(d), v))
    return SolveResult(float(d), v, len(history), history)
