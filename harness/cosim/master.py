"""The fixed-step co-simulation master: FMUs and Python controllers, Jacobi or Gauss-Seidel.

Algorithm
---------
Fixed communication step ``h``; communication points ``t_k = t0 + k h`` (computed as ``t0 + k h``, no drift);
each FMU is stepped from ``t_k`` by ``t_{k+1} - t_k`` (exactly as ``fmpy.simulate_fmu`` does). At each ``t_k``:

* **Jacobi**: every FMU's connected inputs are set from the outputs at ``t_k``, every controller is evaluated
  on its plant's outputs at ``t_k``; then every FMU steps ``t_k -> t_k + h``.
* **Gauss-Seidel**: FMUs step one after another in ``order``; each first takes its inputs from the latest
  outputs, so an FMU later in the order sees the outputs at ``t_k + h`` of those before it.

Controllers are algebraic blocks evaluated at the communication points and held over the step (zero-order
hold), in both orderings. Before the first step, connected inputs are exchanged once at ``t0`` (after
initialisation) so that the row recorded at ``t0`` is consistent; ``zero_first_inputs=True`` instead feeds 0
into every connected FMU input during the first step, as ``fmpy.ssp.simulate_ssp`` does (for cross-checks).

Results: a structured array read by name: ``time``, the main FMU's outputs under their plain names, every other
component's outputs as ``component.name`` and the applied inputs as ``in.component.name``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from harness.controllers import Controller
from harness.cosim.component import CouplingError, FmuComponent

Outputs = dict[str, dict]  # component name -> {output name: value}


@dataclass
class CouplingResult:
    """One co-simulation: the result (structured array by name), status and the parameters used.

    Attributes:
        result: ``time`` then the main FMU's outputs (plain names), other components' outputs
            (``component.name``) and the applied inputs (``in.component.name``), one row per communication point.
        status: ``"ok"`` (reached the stop time or take-off), ``"failed"`` (a component refused a step; the
            message says which and why; the rows end at the last good communication point) or ``"condition"``
            (the stop condition was met; the message says what).
        message: failure message, ``""`` if ok.
        step: communication step, s. ordering: ``"jacobi"`` or ``"gauss-seidel"``.
        parameters: start values by component.
    """

    result: np.ndarray
    status: str
    message: str
    step: float
    ordering: str
    parameters: dict = field(default_factory=dict)


class _Recorder:
    """Rows of the result: outputs at a communication point and the inputs applied from it."""

    def __init__(self, fmus: Mapping[str, FmuComponent], main: str):
        self.fmus, self.main = fmus, main
        others = [(n, c) for n, c in fmus.items() if n != main]
        self.columns = (["time", *fmus[main].outputs] + [f"{n}.{o}" for n, c in others for o in c.outputs]
                        + [f"in.{n}.{i}" for n, c in fmus.items() for i in c.inputs])
        self.applied: dict[str, dict] = {name: {} for name in fmus}
        self.rows: list[list[float]] = []

    def add(self, t: float, y: Outputs) -> None:
        row = [t, *(y[self.main][o] for o in self.fmus[self.main].outputs)]
        for name, comp in self.fmus.items():
            if name != self.main:
                row += [y[name][o] for o in comp.outputs]
        for name, comp in self.fmus.items():
            row += [self.applied[name].get(i, comp.start(i)) for i in comp.inputs]
        self.rows.append(row)

    def array(self) -> np.ndarray:
        return np.array([tuple(float(v) for v in r) for r in self.rows], dtype=[(c, np.float64) for c in self.columns])


class CoSimulation:
    """The master. Build it, then :meth:`run`.

    Args:
        fmus: the FMU components; the first is the main one (its outputs are recorded under plain names).
        connections: ``("src.output", "dst.input")`` pairs; every input may be driven once.
        controllers: ``(controller, plant_name)`` pairs; the controller's returned names are plant inputs.
        step: communication step, s (> 0).
        ordering: ``"jacobi"`` or ``"gauss-seidel"`` (for FMU-to-FMU connections).
        order: FMU names in Gauss-Seidel order (default: the order of ``fmus``).
        zero_first_inputs: feed 0 into every connected FMU input during the first step (``fmpy.ssp``'s behaviour).
        stop_at_takeoff: end the run at the first communication point where the main FMU's ``takeoff`` is true.
        stop_condition: None or ``f(t, outputs_of_main) -> str | None``, checked at every communication point; a
            string ends the run with status ``"condition"`` and that message (e.g. ``systems.posture_limit``).
    """

    def __init__(self, fmus: Sequence[FmuComponent], connections: Sequence[tuple[str, str]] = (),
                 controllers: Sequence[tuple[Controller, str]] = (), step: float = 1e-3,
                 ordering: str = "jacobi", order: Sequence[str] | None = None, zero_first_inputs: bool = False,
                 stop_at_takeoff: bool = True, stop_condition: Callable[[float, dict], str | None] | None = None):
        if not (step > 0 and math.isfinite(step)):
            raise CouplingError(f"step must be a positive number of seconds, got {step!r}")
        if ordering not in ("jacobi", "gauss-seidel"):
            raise CouplingError(f"ordering must be 'jacobi' or 'gauss-seidel', got {ordering!r}")
        self.fmus = {f.name: f for f in fmus}
        if len(self.fmus) != len(fmus) or not fmus:
            raise CouplingError("give one or more FMU components with distinct names")
        self.main = fmus[0].name
        self.step = float(step)
        self.ordering = ordering
        self.order = list(order or self.fmus)
        if sorted(self.order) != sorted(self.fmus):
            raise CouplingError(f"order {self.order} must name every FMU once: {list(self.fmus)}")
        self.zero_first_inputs = zero_first_inputs
        self.stop_at_takeoff = stop_at_takeoff
        self.stop_condition = stop_condition
        self.connections = [self._connection(src, dst) for src, dst in connections]
        self._driven = {(dc, dv) for _, _, dc, dv in self.connections}
        if len(self._driven) != len(self.connections):
            raise CouplingError("an input is driven twice: " + ", ".join(dst for _, dst in connections))
        self.controllers = [self._controller(ctrl, plant) for ctrl, plant in controllers]

    def _split(self, ref: str) -> tuple[str, str]:
        comp, _, var = ref.partition(".")
        if comp not in self.fmus or not var:
            raise CouplingError(f"{ref!r}: expected 'component.variable' with component in {list(self.fmus)}")
        return comp, var

    def _connection(self, src: str, dst: str) -> tuple[str, str, str, str]:
        (sc, sv), (dc, dv) = self._split(src), self._split(dst)
        if sv not in self.fmus[sc].outputs:
            raise CouplingError(f"{src} is not an output")
        if dv not in self.fmus[dc].inputs:
            raise CouplingError(f"{dst} is not an input")
        return sc, sv, dc, dv

    def _controller(self, ctrl: Controller, plant: str) -> tuple[Controller, str]:
        """Check the plant and apply the plant parameters the controller needs (refusing a conflict)."""
        if plant not in self.fmus:
            raise CouplingError(f"controller plant {plant!r} is not an FMU component")
        for key, value in getattr(ctrl, "parameters", {}).items():
            have = self.fmus[plant].start_values.get(key)
            if have is not None and have != value:
                raise CouplingError(f"{type(ctrl).__name__} needs {plant}.{key} = {value}, got {have}")
            self.fmus[plant].var(key)
            self.fmus[plant].start_values[key] = value
        return ctrl, plant

    # --- one communication step ---------------------------------------------------------------------------------
    def _inputs_for(self, name: str, y: Outputs, u_ctrl: Outputs, zero: bool) -> dict:
        vals = {dv: 0.0 if zero else y[sc][sv] for sc, sv, dc, dv in self.connections if dc == name}
        vals.update(u_ctrl.get(name, {}))
        return vals

    def _controllers(self, t: float, y: Outputs) -> Outputs:
        out: Outputs = {}
        for ctrl, plant in self.controllers:
            u = ctrl(t, dict(y[plant]))
            for key in u:
                if key not in self.fmus[plant].inputs:
                    raise CouplingError(f"{type(ctrl).__name__} returned {key!r}, not an input of {plant}")
                if (plant, key) in self._driven:
                    raise CouplingError(f"{type(ctrl).__name__} returned {plant}.{key}, which a connection "
                                        "already drives")
            out.setdefault(plant, {}).update({k: float(v) for k, v in u.items()})
        return out

    def _apply(self, name: str, values: dict, recorder: _Recorder) -> None:
        self.fmus[name].set(values)
        recorder.applied[name].update(values)

    def _outputs(self) -> Outputs:
        return {name: comp.get() for name, comp in self.fmus.items()}

    def _start(self, t0: float, recorder: _Recorder) -> Outputs:
        """Instantiate, reset the controllers, exchange once at ``t0``; the outputs at ``t0``."""
        for comp in self.fmus.values():
            comp.instantiate(t0)
        y = self._outputs()
        for ctrl, plant in self.controllers:
            ctrl.reset(t0, dict(y[plant]))
        u_ctrl = self._controllers(t0, y)
        for name in self.fmus:
            values = self._inputs_for(name, y, u_ctrl, zero=False)
            if not self.zero_first_inputs:
                self._apply(name, values, recorder)
        return self._outputs()

    def _step(self, k: int, t: float, h: float, y_start: Outputs, recorder: _Recorder) -> str | None:
        """Inputs and ``fmi2DoStep`` of every FMU from ``t`` by ``h``; None, or why a component failed."""
        zero = k == 0 and self.zero_first_inputs
        u_ctrl = self._controllers(t, y_start)
        latest = {name: dict(v) for name, v in y_start.items()}
        gauss_seidel = self.ordering == "gauss-seidel"
        for name in self.order:
            try:  # Gauss-Seidel: the latest outputs, of the FMUs already stepped too
                self._apply(name, self._inputs_for(name, latest if gauss_seidel else y_start, u_ctrl, zero), recorder)
                self.fmus[name].do_step(t, h)
            except CouplingError as err:
                return str(err)
            if gauss_seidel:
                latest[name] = self.fmus[name].get()
        return None

    def _end(self, t: float, y: Outputs) -> tuple[str, str] | None:
        """(status, message) if the run ends at ``t`` with outputs ``y``, else None."""
        if self.stop_at_takeoff and bool(y[self.main].get("takeoff", False)):
            return "ok", ""
        why = self.stop_condition(t, y[self.main]) if self.stop_condition else None
        return ("condition", str(why)) if why else None

    # --- FMU states: every component's, to restart a run from a saved communication point -----------------------
    def get_state(self) -> dict:
        """Every component's FMU state by name (fmi2GetFMUstate); free them with :meth:`free_state`."""
        return {name: comp.get_state() for name, comp in self.fmus.items()}

    def set_state(self, state: Mapping) -> None:
        """Every component back to its state in ``state`` (from :meth:`get_state`)."""
        for name, value in state.items():
            self.fmus[name].set_state(value)

    def free_state(self, state: Mapping) -> None:
        for name, value in state.items():
            self.fmus[name].free_state(value)

    def run(self, stop_time: float, start_time: float = 0.0) -> CouplingResult:
        """Simulate from ``start_time`` to ``stop_time`` (s); the FMUs are instantiated and freed here."""
        t0, h = float(start_time), self.step
        n_steps = int(math.floor((float(stop_time) - t0) / h + 1e-9))
        recorder = _Recorder(self.fmus, self.main)
        status, message = "ok", ""
        try:
            y = self._start(t0, recorder)
            for k in range(n_steps):
                t, t_next = t0 + k * h, t0 + (k + 1) * h
                failure = self._step(k, t, t_next - t, y, recorder)
                recorder.add(t, y)
                if failure:
                    status, message = "failed", failure
                    break
                y = self._outputs()
                end = self._end(t_next, y)
                if end:
                    recorder.add(t_next, y)
                    status, message = end
                    break
            else:
                recorder.add(t0 + n_steps * h, y)
        finally:
            for comp in self.fmus.values():
                comp.free()
        params = {name: dict(c.start_values) for name, c in self.fmus.items()}
        return CouplingResult(recorder.array(), status, message, h, self.ordering, params)
