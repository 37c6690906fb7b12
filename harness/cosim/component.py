"""One FMU in the master: :class:`FmuComponent`, a configured :class:`harness.fmu.FmuInstance`.

The component knows its variables (from the model description) before the run; the FMU instance itself is
created by :meth:`FmuComponent.instantiate` at the start of every run and freed at its end, so one component
can be run many times.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from harness.fmu import WARNING, FmuError, FmuInstance, extracted, variable_of
from harness.paths import FmuNotFoundError, find_fmu
from skijump_fmu.interface import Variable


class CouplingError(RuntimeError):
    """The co-simulation could not be set up or continued (bad name, conflicting parameters, a refused call)."""


def locate(name: str, fmu_path) -> Path:
    """``fmu_path`` as given if it is a file or a path with folders; a bare file name that is not in the current
    folder is looked up in :mod:`harness.paths`' order. :class:`CouplingError` naming ``name`` if not found."""
    path = Path(fmu_path)
    given = path if path.is_file() or len(path.parts) > 1 else None  # a bare name not here: the lookup order
    try:
        return find_fmu(given, name=path.name)
    except FmuNotFoundError as err:
        raise CouplingError(f"{name}: {err}") from None


class FmuComponent:
    """One FMU in the master, its variables addressed by name.

    Args:
        name: instance name, the prefix of its variables in connections (``name.variable``).
        fmu_path: the ``.fmu`` file.
        start_values: parameter and input start values by name (interface units), set in initialisation mode.
        log_categories: if given, the only log categories enabled (``fmi2SetDebugLogging``), e.g. to keep a
            controller that logs every call quiet; None leaves the FMU's own choice for ``loggingOn``.
    """

    def __init__(self, name: str, fmu_path, start_values: Mapping | None = None,
                 log_categories: Sequence[str] | None = None):
        self.name = name
        self.fmu_path = locate(name, fmu_path)
        _, md = extracted(self.fmu_path)
        self.variables: dict[str, Variable] = {v.name: variable_of(v) for v in md.modelVariables}
        self.outputs = [n for n, v in self.variables.items() if v.causality == "output"]
        self.inputs = [n for n, v in self.variables.items() if v.causality == "input"]
        self.start_values = dict(start_values or {})
        self.log_categories = None if log_categories is None else list(log_categories)
        self.instance: FmuInstance | None = None
        for key in self.start_values:
            self.var(key)

    def var(self, name: str) -> Variable:
        try:
            return self.variables[name]
        except KeyError:
            raise CouplingError(f"{self.name} has no variable {name!r}") from None

    def start(self, name: str) -> float:
        """The value a variable has before anything drives it: its start value here, else the FMU's, else 0."""
        value = self.start_values.get(name, self.var(name).start)
        return 0.0 if value is None else float(value)

    def log_text(self) -> str:
        """Every distinct discard/error message of the current instance (an error at initialisation included)."""
        return self.instance.log_text() if self.instance is not None else ""

    def _failure(self, what: str) -> CouplingError:
        log = self.log_text()
        return CouplingError(f"{self.name} {what}{': ' + log if log else ''}")

    # --- one run ------------------------------------------------------------------------------------------------
    def instantiate(self, start_time: float) -> None:
        """A fresh instance, initialised with the start values at ``start_time`` (s)."""
        self.instance = FmuInstance(self.fmu_path, self.name)
        if self.log_categories is not None:
            self.instance.fmu.setDebugLogging(True, self.log_categories)
        try:
            self.instance.initialize(start_time, self.start_values)
        except FmuError as err:
            raise CouplingError(str(err)) from err

    def set(self, values: Mapping) -> None:
        if values and self.instance.set(values) > WARNING:
            raise self._failure(f"refused the inputs {', '.join(values)}")

    def get(self, names: Iterable[str] | None = None) -> dict:
        """Variables by name (default: every output)."""
        try:
            return self.instance.get(names)
        except FmuError as err:
            raise CouplingError(str(err)) from err

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` by ``h`` (s); :class:`CouplingError` with the FMU's messages if refused."""
        status = self.instance.do_step(t, h)
        if status > WARNING:
            raise self._failure(f"failed the step at t = {t:.6g} s (status {status})")

    # --- FMU state (fmi2GetFMUstate / fmi2SetFMUstate): restart from a saved point ------------------------------
    def get_state(self):
        """The current instance's FMU state (an opaque handle; free it with :meth:`free_state`)."""
        return self.instance.get_state()

    def set_state(self, state) -> None:
        """Back to a state from :meth:`get_state`; :class:`CouplingError` with the FMU's messages if refused."""
        if self.instance.set_state(state) > WARNING:
            raise self._failure("refused its saved FMU state")

    def free_state(self, state) -> None:
        self.instance.free_state(state)

    def free(self) -> None:
        if self.instance is not None:
            self.instance.free()
            self.instance = None
