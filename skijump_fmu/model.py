"""The in-run model: parameters, fixed-step integration with exact events, outputs, state.

Integration: classical RK4 on a fixed internal grid ``t_n = n * internal_step``. A step also
ends at the caller's target time (so inputs change exactly at communication points), and is
split at every contact event: the toe or the back contact passing E1 or E2, and the toe
passing the take-off edge. Within a step the formulas of the current track pieces are kept
(continued analytically), the event time is found by Newton iteration on the RK4 step length
(to 1e-15 s), and the step resumes from the event on the new pieces. A curvature jump is
therefore never smeared across a step.

State: ``y = (sigma, v, W)`` for the rigid dummy; ``y = (sigma, ankle, knee, hip, sigma_d,
ankle_d, knee_d, hip_d, W)`` for the driven body (m, rad, m/s, rad/s, J), ``W`` the dissipated
energy. Everything mutable lives in :attr:`InrunModel._state`, so :meth:`get_state` /
:meth:`set_state` are exact.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from . import interface
from .body import Body
from .dynamics import DrivenBody, RigidDummy
from .errors import InputError, ParameterError
from .hill import CURVE, STRAIGHT, TABLE, HillGeometry, Track

_EPS_T = 1e-12  # s: times closer than this are the same grid point


class Event:
    """A contact event at toe coordinate ``sigma`` (m); ``piece`` = (contact, new piece)."""

    __slots__ = ("name", "sigma", "contact", "piece")

    def __init__(self, name, sigma, contact, piece):
        self.name, self.sigma, self.contact, self.piece = name, sigma, contact, piece


def _hermite(t, ta, ya, fa, tb, yb, fb):
    """Cubic Hermite dense output of an RK4 interval at time t (tuples or arrays)."""
    dt = tb - ta
    x = (t - ta) / dt
    x2 = x * x
    x3 = x2 * x
    h00, h10, h01, h11 = 2 * x3 - 3 * x2 + 1, (x3 - 2 * x2 + x) * dt, 3 * x2 - 2 * x3, (x3 - x2) * dt
    if isinstance(ya, tuple):
        return tuple(h00 * a + h10 * b + h01 * c + h11 * e for a, b, c, e in zip(ya, fa, yb, fb))
    return h00 * ya + h10 * fa + h01 * yb + h11 * fb


def _validate(p: dict) -> None:
    """Range checks from the variable table, then the cross-parameter conditions."""
    for var in interface.PARAMETERS:
        value = p[var.name]
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ParameterError(var.name, float("nan"), var.valid_range, f"not a number ({value!r})")
        if not var.check(value):
            raise ParameterError(var.name, float(value), var.valid_range)
        if var.kind == "Integer" and value != int(value):
            raise ParameterError(var.name, float(value), var.valid_range, "must be an integer")
    if p["start_distance"] > p["straight_length"]:
        raise ParameterError("start_distance", p["start_distance"], f"(0, straight_length = {p['straight_length']:g}]",
                             "the release must lie on the first straight")
    gamma = math.radians(p["straight_angle"])
    if p["c_f"] >= math.tan(gamma):
        raise ParameterError("c_f", p["c_f"], f"[0, tan(straight_angle) = {math.tan(gamma):.4f})",
                             "the dummy would not start sliding")


class InrunModel:
    """Ski jumper on the in-run: rigid dummy or driven body.

    Usage: set :attr:`parameters` (interface names and units), call :meth:`initialize`, set
    :attr:`inputs`, call :meth:`advance` and read :meth:`outputs`.

    Args:
        **parameters: parameter overrides (interface names and units: deg, m, kg, ...).
    """

    def __init__(self, **parameters):
        self.parameters: dict = dict(interface.PARAMETER_DEFAULTS)
        unknown = set(parameters) - set(self.parameters)
        if unknown:
            raise KeyError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        self.parameters.update(parameters)
        self.inputs: dict = {name: 0.0 for name in interface.INPUT_NAMES}
        self._state: dict | None = None
        self._derived = None

    # -- set-up -----------------------------------------------------------------------------
    def initialize(self) -> None:
        """Validate the parameters, build hill, body and dynamics, and set the state at t = 0.

        Raises:
            ParameterError: naming the parameter, its value and the valid range.
        """
        p = dict(self.parameters)
        _validate(p)
        track = Track(HillGeometry(p["straight_length"], p["straight_angle"], p["curve_radius"], p["table_length"],
                                   p["table_angle"], int(p["profile"])))
        length = p["contact_length"]
        limit = min(track.curve_length, track.geometry.table_length)
        if length > limit:
            raise ParameterError("contact_length", length, f"[0.05, {limit:g}] (the curve and the table)",
                                 "the support base must fit on the curve and on the table")
        body = Body(p["body_mass"], p["body_height"], p["equipment_mass"], p["ski_mass"], p["ski_length"], length)
        posture = tuple(math.radians(p[k]) for k in ("ankle_angle_start", "knee_angle_start", "hip_angle_start"))
        body.check_posture(*posture)
        rigid = RigidDummy(track, body, posture, p["c_d"], p["c_f"], p["lift_ratio"], p["air_density"])
        driven = DrivenBody(track, body, p["c_d"], p["c_f"], p["lift_ratio"], p["air_density"])
        events = self._events(track, length)
        self._derived = {"params": p, "track": track, "body": body, "rigid": rigid, "driven": driven,
                         "events": events, "posture": posture, "sigma0": -p["start_distance"]}
        node = {"t": 0.0, "y": (-p["start_distance"], p["start_speed"], 0.0), "config": (STRAIGHT, STRAIGHT),
                "next_event": 0, "takeoff": False}
        # Inputs enter at the first advance(); the outputs at t = 0 are those of zero inputs.
        self._state = {"t": 0.0, "node": node, "lookahead": None, "driven": False, "takeoff": None,
                       "inputs": {name: 0.0 for name in interface.INPUT_NAMES}, "cache": None}
        if int(p["driven"]) == 1 or int(p["moment_mode"]) == 1:
            self._switch_to_driven()

    @staticmethod
    def _events(track: Track, length: float) -> list[Event]:
        back_e1 = track.toe_sigma_with_back_at(0.0, length)
        e2 = track.curve_length
        events = [Event("toe_E1", 0.0, 0, CURVE), Event("back_E1", back_e1, 1, CURVE), Event("toe_E2", e2, 0, TABLE),
                  Event("back_E2", e2 + length, 1, TABLE), Event("edge", track.edge, 0, None)]
        events = [e for e in events if e.sigma <= track.edge]
        events.sort(key=lambda e: (e.sigma, e.name == "edge"))
        return events

    def _switch_to_driven(self) -> None:
        """From the rigid dummy to the driven body at the current node (exact: same pose and rates)."""
        st = self._state
        st["node"] = dict(st["node"], y=self._driven_vector(st["node"]["y"]), f=None)
        st["driven"] = True
        st["lookahead"] = None
        st["cache"] = None

    def _driven_vector(self, y):
        """Driven-body state for a rigid-dummy state (same pose, zero joint rates)."""
        sigma, v, work = y
        a, k, h = self._derived["posture"]
        return np.array([sigma, a, k, h, v, 0.0, 0.0, 0.0, work])

    def _output_view(self):
        """Configuration, state, event count, inputs and mode that the outputs use now.

        Outputs are algebraic in the inputs, so inputs set since the last :meth:`advance`
        (for example during FMI initialisation) are reflected at once; non-finite ones are
        not (advance rejects them)."""
        st = self._state
        config, y, nxt = self._current()
        inputs = st["inputs"]
        if self.inputs != inputs:  # a C-level dict comparison: cheap when nothing changed
            pending = {name: float(self.inputs[name]) for name in interface.INPUT_NAMES}
            if all(math.isfinite(v) for v in pending.values()):
                inputs = pending
        driven = st["driven"]
        if not driven and any(inputs[n] != 0.0 for n in interface.INPUT_NAMES[:3]):
            y, driven = self._driven_vector(y), True
        return config, y, nxt, inputs, driven

    # -- public state -----------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Current time (s)."""
        return self._require()["t"]

    def _require(self) -> dict:
        if self._state is None:
            raise RuntimeError("InrunModel.initialize() must be called first")
        return self._state

    def get_state(self):
        """A deep, picklable copy of the whole mutable state (plus the immutable derived model)."""
        self._require()
        return {"state": copy.deepcopy(self._state), "derived": self._derived, "parameters": dict(self.parameters),
                "inputs": dict(self.inputs)}

    def set_state(self, saved) -> None:
        """Restore a state from :meth:`get_state` exactly."""
        self._state = copy.deepcopy(saved["state"])
        self._derived = saved["derived"]
        self.parameters = dict(saved["parameters"])
        self.inputs = dict(saved["inputs"])

    # -- integration ------------------------------------------------------------------------
    def _hold_mode(self) -> bool:
        return int(self._derived["params"]["moment_mode"]) == 0

    def _deriv(self, y, config, inputs):
        wx, wy = inputs["wind_x"], inputs["wind_y"]
        if not self._state["driven"]:
            sdd, pd = self._derived["rigid"].evaluate(config, y[0], y[1], wx, wy)
            return (y[1], sdd, pd)
        tau = (inputs["ankle_moment_offset"], inputs["knee_moment_offset"], inputs["hip_moment_offset"])
        qdd, pd = self._derived["driven"].evaluate(config, y[:4], y[4:8], tau, wx, wy, self._hold_mode())
        return np.concatenate([y[4:8], qdd, [pd]])

    def _rk4(self, y, h, config, inputs, k1=None):
        f = self._deriv
        if k1 is None:
            k1 = f(y, config, inputs)
        if not self._state["driven"]:
            k2 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k1)), config, inputs)
            k3 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k2)), config, inputs)
            k4 = f(tuple(a + h * b for a, b in zip(y, k3)), config, inputs)
            return tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4))
        k2 = f(y + 0.5 * h * k1, config, inputs)
        k3 = f(y + 0.5 * h * k2, config, inputs)
        k4 = f(y + h * k3, config, inputs)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _speed_index(self) -> int:
        return 4 if self._state["driven"] else 1

    def _locate(self, y, fy, y1, h, config, inputs, sigma_event):
        """Step length tau in (0, h] at which the RK4 step from (y, derivative fy) reaches
        sigma_event, and the state there; y1 is the full step's end."""
        iv = self._speed_index()
        s0, s1 = y[0], y1[0]
        tau = h * (sigma_event - s0) / (s1 - s0) if s1 > s0 else h
        for _ in range(30):
            yt = self._rk4(y, tau, config, inputs, fy)
            speed = yt[iv]
            if speed <= 0.0:
                break
            dtau = (yt[0] - sigma_event) / speed
            tau = min(max(tau - dtau, 0.0), h)
            if abs(dtau) < 1e-15:
                break
        return tau, self._with_sigma(self._rk4(y, tau, config, inputs, fy), sigma_event)

    def _integrate(self, node: dict, t_end: float, inputs: dict) -> tuple[list, dict]:
        """Integrate from ``node`` to ``t_end`` (within one grid cell), splitting at events.

        Returns the dense-output intervals ``(ta, ya, fa, tb, yb, fb, config)`` and the end node.
        """
        events = self._derived["events"]
        t, y, config, nxt = node["t"], node["y"], node["config"], node["next_event"]
        intervals = []
        # The node's derivative is the next step's first stage: computed once.
        fa = node["f"] if node.get("f") is not None else self._deriv(y, config, inputs)
        fb = fa
        while True:
            h = t_end - t
            if h <= _EPS_T:
                break
            y1 = self._rk4(y, h, config, inputs, fa)
            ev = events[nxt] if nxt < len(events) else None
            if ev is None or y1[0] < ev.sigma:
                fb = self._deriv(y1, config, inputs)
                intervals.append((t, y, fa, t_end, y1, fb, config))
                t, y = t_end, y1
                break
            tau, ye = self._locate(y, fa, y1, h, config, inputs, ev.sigma)
            intervals.append((t, y, fa, t + tau, ye, self._deriv(ye, config, inputs), config))
            t, y, nxt = t + tau, ye, nxt + 1
            if ev.piece is None:
                return intervals, {"t": t, "y": y, "config": config, "next_event": nxt, "takeoff": True, "f": None}
            cfg = list(config)
            cfg[ev.contact] = ev.piece
            config = tuple(cfg)
            fa = fb = self._deriv(y, config, inputs)
        return intervals, {"t": t, "y": y, "config": config, "next_event": nxt, "takeoff": False, "f": fb}

    def _with_sigma(self, y, sigma):
        if isinstance(y, tuple):
            return (sigma,) + y[1:]
        y = y.copy()
        y[0] = sigma
        return y

    def _commit(self, end: dict) -> None:
        st = self._state
        st["node"] = end
        st["lookahead"] = None
        if end["takeoff"]:
            frozen = self._outputs_at(end["config"], end["y"], end["next_event"])
            frozen.update(phase=3, takeoff=True, takeoff_time=end["t"],
                          takeoff_speed=float(end["y"][self._speed_index()]))
            st["takeoff"] = frozen

    def advance(self, t_end: float) -> None:
        """Integrate from :attr:`time` to ``t_end`` (s) with the current inputs.

        The internal trajectory lives on the fixed grid ``n * internal_step`` plus the
        contact events; outputs between grid points come from cubic Hermite dense output.
        A change of inputs is the only thing that adds a node at a communication point, so
        with constant inputs the trajectory does not depend on the communication step at all.

        Raises:
            InputError: an input is not finite (the state is left unchanged).
            ValueError: ``t_end`` is before the current time.
        """
        st = self._require()
        for name in interface.INPUT_NAMES:
            value = self.inputs[name]
            if not math.isfinite(value):
                raise InputError(name, value)
        if t_end < st["t"] - _EPS_T:
            raise ValueError(f"t_end = {t_end!r} s is before the current time {st['t']!r} s")
        inputs = st["inputs"]
        if self.inputs != inputs:
            inputs = {name: float(self.inputs[name]) for name in interface.INPUT_NAMES}
        if st["takeoff"] is not None:
            st["t"] = max(st["t"], t_end)
            st["inputs"] = inputs
            return
        if inputs != st["inputs"]:
            # Inputs change at the current time: make it a node, then drop the look-ahead.
            if st["t"] > st["node"]["t"] + _EPS_T:
                _, end = self._integrate(st["node"], st["t"], st["inputs"])
                self._commit(end)
            st["node"] = dict(st["node"], f=None)  # its derivative depends on the inputs
            st["lookahead"] = None
            st["inputs"] = inputs
            st["cache"] = None
            if not st["driven"] and any(inputs[n] != 0.0 for n in interface.INPUT_NAMES[:3]):
                self._switch_to_driven()
        h = float(self._derived["params"]["internal_step"])
        while st["takeoff"] is None:
            if st["lookahead"] is None:
                t_node = st["node"]["t"]
                t_grid = (math.floor(t_node / h + 1e-9) + 1) * h
                st["lookahead"] = self._integrate(st["node"], t_grid, st["inputs"])
            intervals, end = st["lookahead"]
            if end["t"] > t_end + _EPS_T:
                break
            self._commit(end)
        st["t"] = t_end
        st["cache"] = None

    def _current(self):
        """Configuration, state vector and event count at the current time (dense output)."""
        st = self._state
        node = st["node"]
        t = st["t"]
        if st["lookahead"] is None or t <= node["t"] + _EPS_T:
            return node["config"], node["y"], node["next_event"]
        intervals, end = st["lookahead"]
        nxt = node["next_event"]
        for ta, ya, fa, tb, yb, fb, config in intervals:
            if t <= tb + _EPS_T:
                return config, _hermite(t, ta, ya, fa, tb, yb, fb), nxt
            nxt += 1
        return end["config"], end["y"], end["next_event"]

    # -- outputs ----------------------------------------------------------------------------
    def _outputs_at(self, config, y, next_event, inputs=None, driven=None) -> dict:
        """Interface outputs for a state; for the rigid dummy ``y`` may hold arrays (vectorised)."""
        st = self._state
        d = self._derived
        inputs = st["inputs"] if inputs is None else inputs
        driven = st["driven"] if driven is None else driven
        wx, wy = inputs["wind_x"], inputs["wind_y"]
        if driven:
            tau = (inputs["ankle_moment_offset"], inputs["knee_moment_offset"], inputs["hip_moment_offset"])
            r = d["driven"].evaluate(config, y[:4], y[4:8], tau, wx, wy, self._hold_mode(), full=True)
            angles, rates, speed = y[1:4], y[5:8], y[4]
        else:
            r = d["rigid"].evaluate(config, y[0], y[1], wx, wy, full=True)
            angles, rates, speed = d["posture"], (0.0, 0.0, 0.0), y[1]
        deg = 180.0 / math.pi
        out = {"distance": y[0] - d["sigma0"], "speed": speed}
        for name in ("x_toe", "y_toe", "x_com", "y_com", "vx_com", "vy_com", "normal_force", "normal_force_front",
                     "normal_force_back", "friction_force", "drag_force", "lift_force", "cop_from_toe", "cop_arm",
                     "moment_normal", "moment_friction", "moment_air", "moment_total", "angular_momentum",
                     "ankle_moment", "knee_moment", "hip_moment", "mechanical_energy", "x_ankle", "y_ankle",
                     "x_knee", "y_knee", "x_hip", "y_hip", "x_head", "y_head"):
            out[name] = r[name]
        out["foot_angle"] = r["foot_angle"] * deg
        for i, joint in enumerate(("ankle", "knee", "hip")):
            out[f"{joint}_angle"] = angles[i] * deg
            out[f"{joint}_rate"] = rates[i] * deg
        cop = out["cop_from_toe"]
        out["cop_on_base"] = (0.0 <= cop) & (cop <= d["params"]["contact_length"])
        out["dissipated_energy"] = y[-1]
        out["phase"] = config[0]
        out["contact_events"] = next_event
        out.update(takeoff=False, takeoff_time=0.0, takeoff_speed=0.0, total_mass=d["body"].total_mass)
        return out

    def snapshot(self):
        """Cheap record of the current output state, turned into outputs later by
        :meth:`outputs_of_snapshots` (vectorised for the rigid dummy)."""
        st = self._require()
        if st["takeoff"] is not None:
            return ("frozen", st["takeoff"])
        config, y, nxt, inputs, driven = self._output_view()
        return ((driven, config, nxt, tuple(inputs.values())), y)

    def outputs_of_snapshots(self, snapshots: list) -> dict[str, np.ndarray]:
        """Output columns for a list of :meth:`snapshot` records (interface units).

        Consecutive records of the rigid dummy with equal contact configuration and inputs
        are evaluated in one vectorised pass.
        """
        n = len(snapshots)
        columns = {name: np.empty(n) for name in interface.OUTPUT_NAMES}

        def put(sl, out):
            for name, col in columns.items():
                col[sl] = out[name]

        i = 0
        while i < n:
            key, y = snapshots[i]
            j = i + 1
            while j < n and key != "frozen" and snapshots[j][0] == key:
                j += 1
            if key == "frozen":
                put(i, y)
            else:
                driven, config, nxt, values = key
                inputs = dict(zip(interface.INPUT_NAMES, values, strict=True))
                if driven:
                    for k in range(i, j):
                        put(k, self._outputs_at(config, snapshots[k][1], nxt, inputs, True))
                else:
                    arrays = tuple(np.array([snapshots[k][1][c] for k in range(i, j)]) for c in range(3))
                    put(slice(i, j), self._outputs_at(config, arrays, nxt, inputs, False))
            i = j
        return columns

    def outputs(self) -> dict:
        """Every output of the interface (plus ``total_mass``) at the current time (interface units)."""
        st = self._require()
        if st["takeoff"] is not None:
            return dict(st["takeoff"])
        config, y, nxt, inputs, driven = self._output_view()
        cache = st["cache"]
        if cache is None or cache[0] != inputs:
            out = self._outputs_at(config, y, nxt, inputs, driven)
            if driven:  # numpy scalars -> plain Python scalars for the FMU adapter
                out = {k: v if isinstance(v, (bool, int)) else float(v) for k, v in out.items()}
            cache = st["cache"] = (inputs, out)
        return dict(cache[1])

    @property
    def events(self) -> list[Event]:
        """The contact events of this hill and base, in the order they occur."""
        self._require()
        return list(self._derived["events"])

    @property
    def track(self) -> Track:
        """The evaluated in-run profile."""
        self._require()
        return self._derived["track"]


def simulate(parameters: dict | None = None, stop_time: float = 12.0, output_interval: float = 1e-3,
             inputs: np.ndarray | None = None) -> np.ndarray:
    """Run the model and return every output at ``t = 0, dt, 2 dt, ..., stop_time``.

    Args:
        parameters: parameter overrides (interface names and units).
        stop_time: end time (s).
        output_interval: communication step (s).
        inputs: optional structured array with ``time`` (s) first and input columns; at each
            communication point the inputs are set to their linear interpolation, as fmpy does.

    Returns:
        Structured array with ``time`` and every name of :data:`~skijump_fmu.interface.OUTPUT_NAMES`.
    """
    model = InrunModel(**(parameters or {}))
    model.initialize()
    n = int(round(stop_time / output_interval))
    times = [i * output_interval for i in range(n + 1)]
    if times[-1] < stop_time - _EPS_T:
        times.append(stop_time)
    names = interface.OUTPUT_NAMES
    columns = [] if inputs is None else list(inputs.dtype.names[1:])

    def apply_inputs(t):
        for c in columns:
            model.inputs[c] = float(np.interp(t, inputs["time"], inputs[c]))

    # As fmpy does: inputs at t_k are set before the step from t_k; the row at t_k+1 is
    # recorded after that step, before the inputs of t_k+1 are set.
    apply_inputs(times[0])
    snapshots = [model.snapshot()]
    for t in times[1:]:
        model.advance(t)
        snapshots.append(model.snapshot())
        apply_inputs(t)
    result = np.zeros(len(times), dtype=[("time", float)] + [(k, float) for k in names])
    result["time"] = times
    for name, column in model.outputs_of_snapshots(snapshots).items():
        result[name] = column
    return result
