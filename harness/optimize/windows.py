"""The co-simulation master run window by window, restarting from saved FMU states (issue 11, item 3).

:class:`Stepper` runs a :class:`harness.cosim.master.CoSimulation` (same exchange at every communication
point, same recorded columns) opened once and advanced a number of communication steps at a time;
:meth:`~Stepper.save` and :meth:`~Stepper.restore` take every FMU's state
(fmi2GetFMUstate / fmi2SetFMUstate) with the master's step counter, so a candidate of an optimisation window
starts from the window's saved state instead of being re-simulated from release.

:class:`ExcitationSchedule` is the muscle FMU's input: piecewise-linear excitations per joint between knots,
a controller on the muscle FMU (the master zero-order holds it over each communication step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.controllers import JOINTS, Controller
from harness.cosim.master import CoSimulation, _Recorder

EXCITATION_INPUTS = tuple(f"{j}_excitation" for j in JOINTS)


class ExcitationSchedule(Controller):
    """Excitations (1) of the three extensors, linear between knots, constant outside them.

    Args:
        times: (K,) knot times, s, increasing. values: (K, 3) excitations at the knots (ankle, knee, hip),
            clipped to [0, 1] when applied (the muscle FMU clips further to [min_activation, 1]).
    """

    def __init__(self, times, values):
        self.times = np.asarray(times, float)
        self.values = np.array(values, float).reshape(len(self.times), len(JOINTS))

    def at(self, t: float) -> np.ndarray:
        """The excitations at ``t`` (s), in [0, 1]."""
        u = [np.interp(t, self.times, self.values[:, i]) for i in range(len(JOINTS))]
        return np.clip(u, 0.0, 1.0)

    def __call__(self, t, outputs):
        return dict(zip(EXCITATION_INPUTS, self.at(t).tolist(), strict=True))


@dataclass
class SavedPoint:
    """A communication point to restart from: step index, rows recorded so far, inputs applied, FMU states."""

    step_index: int
    n_rows: int
    applied: dict
    fmu_states: dict


class Stepper:
    """A :class:`~harness.cosim.master.CoSimulation`, opened at ``start_time`` and advanced a number of
    communication steps at a time (:meth:`advance`), restartable from saved points.

    Communication points are ``t0 + k h`` and every step is the master's own (``CoSimulation._step``), so a
    run advanced in pieces, with or without restores in between, records what one ``run`` would.
    """

    def __init__(self, sim: CoSimulation, start_time: float = 0.0):
        self.sim = sim
        self.t0, self.k = float(start_time), 0
        self.recorder = _Recorder(sim.fmus, sim.main)
        self.status, self.message = "ok", ""
        self.y = sim._start(self.t0, self.recorder)

    @property
    def time(self) -> float:
        return self.t0 + self.k * self.sim.step

    def _took_off(self) -> bool:
        return self.sim.stop_at_takeoff and bool(self.y[self.sim.main].get("takeoff", False))

    def advance(self, n_steps: int) -> str:
        """``n_steps`` communication steps (fewer if the run ends: a refused step, the stop condition, the
        take-off); the status (``"ok"``, ``"failed"``, ``"condition"``)."""
        sim, h = self.sim, self.sim.step
        for _ in range(n_steps):
            if self.status != "ok" or self._took_off():
                break
            t, t_next = self.t0 + self.k * h, self.t0 + (self.k + 1) * h
            failure = sim._step(self.k, t, t_next - t, self.y, self.recorder)
            self.recorder.add(t, self.y)
            if failure:
                self.status, self.message = "failed", failure
                break
            self.k += 1
            self.y = sim._outputs()
            end = sim._end(t_next, self.y)
            if end and end[0] != "ok":
                self.status, self.message = end
        return self.status

    def rows(self, since: int = 0) -> np.ndarray:
        """The rows recorded from row ``since`` (outputs at a communication point, inputs applied from it) and
        the current point's outputs, as the master's structured array (columns by name)."""
        rec, sim = self.recorder, self.sim
        last = [self.time, *(self.y[sim.main][o] for o in sim.fmus[sim.main].outputs)]
        last += [self.y[n][o] for n, c in sim.fmus.items() if n != sim.main for o in c.outputs]
        last += [rec.applied[n].get(i, c.start(i)) for n, c in sim.fmus.items() for i in c.inputs]
        rows = [*rec.rows[since:], last]
        return np.array([tuple(float(v) for v in r) for r in rows], dtype=[(c, np.float64) for c in rec.columns])

    def save(self) -> SavedPoint:
        """The current communication point (free it with :meth:`release`)."""
        applied = {n: dict(v) for n, v in self.recorder.applied.items()}
        return SavedPoint(self.k, len(self.recorder.rows), applied, self.sim.get_state())

    def restore(self, point: SavedPoint) -> None:
        """Back to ``point``: every FMU's state, the step index, the rows and inputs of then; outputs re-read."""
        self.sim.set_state(point.fmu_states)
        self.k = point.step_index
        del self.recorder.rows[point.n_rows:]
        self.recorder.applied = {n: dict(v) for n, v in point.applied.items()}
        self.status, self.message = "ok", ""
        self.y = self.sim._outputs()

    def release(self, point: SavedPoint) -> None:
        self.sim.free_state(point.fmu_states)

    def close(self) -> None:
        for comp in self.sim.fmus.values():
            comp.free()
