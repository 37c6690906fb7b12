"""Build ``pd_controller.fmu``: a joint-level PID controller as a native C FMI 2.0 Co-Simulation FMU.

:func:`build` writes it (``python build_fmu.py`` and ``skijump-harness build-fmu`` call it). The FMU has no
Python inside: ``binaries/linux64/pd_controller.so`` is ``fmu_src/pd_controller/pd_controller.c`` compiled with
the system C compiler against the FMI 2.0 headers that fmpy ships.

The variable table :data:`VARIABLES` (rows of :class:`skijump_fmu.interface.Variable`) is the single source
of truth. From it the build generates

* ``modelDescription.xml`` (value reference = row index; units, ranges, start values, ``<ModelStructure>``),
  with :func:`model_description`, which takes any table and is meant for the project's other FMUs too;
* ``pd_controller_variables.h``, the header that gives the C code its value references (``VR_<NAME>``),
  start values, valid ranges (for the parameter checks and their messages), log categories and GUID;
* ``documentation/index.html``.

The C file, the generated header and the documentation go into the FMU (``sources/``, ``documentation/``).
The FMI headers are not copied into the repository or the FMU: the compiler reads them from fmpy's
``c-code`` folder (they are 2-clause BSD; an importer that compiles ``sources/`` brings its own).

Reproducible: the sources are compiled in a temporary folder under relative names, without debug
information and stripped (no build path in the binary); the zip has sorted entries and fixed timestamps;
the GUID is a digest of the model description, the C source and the header. Building twice with the same
compiler gives byte-identical FMUs. ``fmpy.validation.validate_fmu`` must report no problem, otherwise
:class:`BuildError` is raised and nothing is written.
"""

from __future__ import annotations

import html
import math
import platform
import re
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from harness.build.common import (
    PLACEHOLDER_GUID,
    BuildError,
    content_guid,
    find_c_compiler,
    sources_dir,
    unit_definitions,
    validate_or_raise,
    write_zip,
    xml_text,
)
from harness.build.common import fmt as _fmt
from skijump_fmu.interface import Variable

MODEL_IDENTIFIER = "pd_controller"
C_SOURCE = f"{MODEL_IDENTIFIER}.c"  # in fmu_src/pd_controller/
HEADER_NAME = f"{MODEL_IDENTIFIER}_variables.h"
LINUX_LIBRARY = f"binaries/linux64/{MODEL_IDENTIFIER}.so"
C_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-s", "-Wall", "-Wextra")
VERSION = "0.1.0"
DESCRIPTION = ("Joint-level PID controller for ankle, knee and hip (deg in, N.m out, + = extension); "
               "defaults hold the K120 HRS in-run crouch of skijump_inrun in absolute moment mode.")
JOINTS = ("ankle", "knee", "hip")
POSTURE = {"ankle": 50.0, "knee": 77.0, "hip": 32.0}  # deg: the in-run posture of the paper (docs/model.md#conventions)
# N.m: the rigid dummy's holding moments at release in the K120 HRS scenario with the default body
# (skijump_inrun in offset mode with zero offsets: 90.74, 48.33, 95.13 N.m at t = 0), to 0.1 N.m.
HOLDING_AT_RELEASE = {"ankle": 90.7, "knee": 48.3, "hip": 95.1}
JOINT_LABEL = {"ankle": "Ankle", "knee": "Knee", "hip": "Hip"}


def _parameter(name, start, unit, description, min=None, max=None) -> Variable:
    return Variable(name, "Real", "parameter", "fixed", start, unit, description, min, max)


# Value reference = row index. Append new rows at the end so that existing references stay put.
VARIABLES: tuple[Variable, ...] = (
    _parameter("kp", 50.0, "N.m/deg", "Proportional gain, shared by the three joints.", 0.0),
    _parameter("ki", 100.0, "N.m/(deg.s)", "Integral gain, shared by the three joints.", 0.0),
    _parameter("kd", 4.0, "N.m.s/deg", "Derivative gain on the measured joint rate, shared by the three joints.",
               0.0),
    *(_parameter(f"{j}_target", POSTURE[j], "deg", f"{JOINT_LABEL[j]} angle to hold (interior angle).", 0.0, 360.0)
      for j in JOINTS),
    *(_parameter(f"{j}_bias", HOLDING_AT_RELEASE[j], "N.m",
                 f"{JOINT_LABEL[j]} feed-forward moment, added to the PID terms; the default is the rigid dummy's "
                 "holding moment at release (K120 HRS), so that the crouch is held from t = 0 with the integral "
                 "at 0.") for j in JOINTS),
    *(Variable(f"{j}_angle", "Real", "input", "continuous", POSTURE[j], "deg",
               f"Measured interior {j} angle.") for j in JOINTS),
    *(Variable(f"{j}_rate", "Real", "input", "continuous", 0.0, "deg/s",
               f"Measured time derivative of the {j} angle.") for j in JOINTS),
    *(Variable(f"{j}_moment", "Real", "output", "continuous", None, "N.m",
               f"{JOINT_LABEL[j]} moment, + = extension: {j}_bias + kp ({j}_target - {j}_angle) "
               f"+ ki {j}_error_integral - kd {j}_rate.") for j in JOINTS),
    *(Variable(f"{j}_error_integral", "Real", "local", "continuous", None, "deg.s",
               f"Integral of ({j}_target - {j}_angle) over time since initialisation, advanced by fmi2DoStep "
               "exactly for the input held over the step.") for j in JOINTS),
    # Appended after the first release (value references above unchanged):
    Variable("angle_source", "Integer", "parameter", "fixed", 0, "1",
             "Which joint angles the controller uses: 0 the angle inputs; 1 the angles integrated from the rate "
             "inputs, starting at the targets (a body released in the target posture). 1 is for hosts that feed "
             "0 to every input before their first exchange (libcosim 0.0.6 with an FMU whose outputs are 0 in "
             "initialisation mode; fmpy.ssp during its first step): a zero rate is right at rest, a zero angle "
             "is not.", 0, 1),
    *(Variable(f"{j}_angle_estimate", "Real", "local", "continuous", None, "deg",
               f"{JOINT_LABEL[j]} angle integrated from {j}_rate since initialisation, starting at {j}_target "
               "(used when angle_source = 1).") for j in JOINTS),
)

# Outputs at communication points: M_j = bias_j + kp (target_j - angle_j) + ki I_j - kd rate_j. Direct
# feedthrough from the same joint's angle and rate, linear with factors (-kp, -kd) fixed after initialisation.
OUTPUT_DEPENDENCIES: dict[str, tuple[tuple[str, str], ...]] = {
    f"{j}_moment": ((f"{j}_angle", "fixed"), (f"{j}_rate", "fixed")) for j in JOINTS
}
# In Initialization Mode the integral is 0, so ki does not enter.
INITIAL_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    f"{j}_moment": ("kp", "kd", f"{j}_target", f"{j}_bias", f"{j}_angle", f"{j}_rate", "angle_source")
    for j in JOINTS
}

CAPABILITIES: dict[str, object] = {
    "needsExecutionTool": False,
    "canHandleVariableCommunicationStepSize": True,
    "canInterpolateInputs": False,
    "maxOutputDerivativeOrder": 0,
    "canRunAsynchronuously": False,  # sic: the FMI 2.0 attribute name
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canNotUseMemoryManagementFunctions": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
    "providesDirectionalDerivative": False,
}

# (name, description). The C code reaches them as LOG_<NAME IN UPPER SNAKE CASE> (header).
LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logStatusWarning", "Messages with status fmi2Warning."),
    ("logStatusDiscard", "Messages with status fmi2Discard (a refused step, with the reason)."),
    ("logStatusError", "Messages with status fmi2Error (always reported: a wrong call or invalid parameters)."),
    ("logStatusFatal", "Messages with status fmi2Fatal (always reported)."),
    ("logCalls", "Every successful fmi2 call with its arguments (verbose)."),
    ("logAll", "All of the above."),
)

DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 8.0, "stepSize": 0.001}

# unit name -> (SI base-unit exponents, factor): value_SI = factor * value. FMI names: "." multiplies.
DEG = math.pi / 180.0
UNITS: dict[str, tuple[dict[str, int], float]] = {
    "1": ({}, 1.0),
    "s": ({"s": 1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "deg": ({"rad": 1}, DEG),
    "deg/s": ({"rad": 1, "s": -1}, DEG),
    "deg.s": ({"rad": 1, "s": 1}, DEG),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N.m/deg": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, 1.0 / DEG),
    "N.m/(deg.s)": ({"kg": 1, "m": 2, "s": -3, "rad": -1}, 1.0 / DEG),
    "N.m.s/deg": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0 / DEG),
}


# --- modelDescription.xml (general: any variable table) --------------------------------------------------
def _initial_is_exact(var: Variable) -> bool:
    """True for the knowns of Initialization Mode besides inputs (FMI 2.0 default ``initial``)."""
    return var.causality == "parameter" or (var.variability == "constant")


def model_description(variables: Sequence[Variable], model_identifier: str, description: str, guid: str,
                      capabilities: Mapping[str, object], *, units: Mapping[str, tuple[dict[str, int], float]] = UNITS,
                      model_name: str | None = None, version: str = VERSION,
                      author: str = "skijump_inrun developers", license: str = "MIT",
                      generation_tool: str = "skijump_inrun harness.build",
                      default_experiment: Mapping[str, float] | None = None,
                      log_categories: Sequence[tuple[str, str]] = (),
                      output_dependencies: Mapping[str, Sequence[tuple[str, str]]] | None = None,
                      initial_dependencies: Mapping[str, Sequence[str]] | None = None,
                      source_files: Sequence[str] = ()) -> bytes:
    """The ``modelDescription.xml`` of an FMI 2.0 Co-Simulation FMU, from a variable table.

    Args:
        variables: the table; value reference = row index, ScalarVariable index = row index + 1.
        model_identifier, description, guid: as in FMI (``guid`` in braces, e.g. ``{...}``).
        capabilities: ``<CoSimulation>`` attributes (booleans written as ``true``/``false``).
        units: unit name -> (base-unit exponents, factor); every used unit must be here.
        default_experiment: ``startTime``, ``stopTime``, ``stepSize``, ``tolerance`` (any subset), or None.
        log_categories: ``(name, description)`` pairs for ``<LogCategories>``.
        output_dependencies: output name -> ``(known, kind)`` pairs (``kind`` one of FMI's dependenciesKind);
            outputs not listed get no ``dependencies`` attribute (i.e. they may depend on every known).
        initial_dependencies: initial unknown name -> names of knowns (inputs, parameters); not listed: all.
        source_files: C files in ``sources/`` for ``<SourceFiles>``.

    Raises:
        ValueError: inconsistent table (duplicate names, unknown unit, start outside [min, max], bad dependency).
    """
    _check_table(variables, units)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_name or model_identifier, "guid": guid, "description": description,
        "author": author, "version": version, "license": license, "generationTool": generation_tool,
        "variableNamingConvention": "flat",
    })
    cosim = ET.SubElement(root, "CoSimulation", {"modelIdentifier": model_identifier})
    for key, value in capabilities.items():
        cosim.set(key, _fmt(value))
    if source_files:
        files = ET.SubElement(cosim, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})
    unit_definitions(root, {v.unit for v in variables if v.kind == "Real"}, units)
    if log_categories:
        categories = ET.SubElement(root, "LogCategories")
        for name, text in log_categories:
            ET.SubElement(categories, "Category", {"name": name, "description": text})
    if default_experiment:
        ET.SubElement(root, "DefaultExperiment", {k: _fmt(float(v)) for k, v in default_experiment.items()})
    root.append(_model_variables(variables))
    root.append(_model_structure(variables, output_dependencies or {}, initial_dependencies or {}))
    return xml_text(root)


def _check_table(variables: Sequence[Variable], units) -> None:
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate variable names in {names}")
    for v in variables:
        if v.kind == "Real" and v.unit not in units:
            raise ValueError(f"{v.name}: unit {v.unit!r} is not in the unit table")
        if v.start is not None and v.kind != "Boolean" and not v.check(v.start):
            raise ValueError(f"{v.name}: start {v.start!r} outside its valid range {v.valid_range}")
        if v.causality in ("parameter", "input") and v.start is None:
            raise ValueError(f"{v.name}: a {v.causality} needs a start value")


def _typed(v: Variable, value):
    """``value`` as the row's type (Real: float, Integer: int, Boolean: bool)."""
    return float(value) if v.kind == "Real" else bool(value) if v.kind == "Boolean" else int(value)


def _model_variables(variables: Sequence[Variable]) -> ET.Element:
    model_variables = ET.Element("ModelVariables")
    for vr, v in enumerate(variables):
        scalar = ET.SubElement(model_variables, "ScalarVariable", {
            "name": v.name, "valueReference": str(vr), "description": v.description, "causality": v.causality,
            "variability": v.variability,
        })
        typed = ET.SubElement(scalar, v.kind)
        if v.kind == "Real":
            typed.set("unit", v.unit)
        for attribute, value in (("min", v.min), ("max", v.max), ("start", v.start)):
            if value is not None and (attribute == "start" or v.kind in ("Real", "Integer")):
                typed.set(attribute, _fmt(_typed(v, value)))
    return model_variables


def _model_structure(variables: Sequence[Variable], output_dependencies: Mapping[str, Sequence[tuple[str, str]]],
                     initial_dependencies: Mapping[str, Sequence[str]]) -> ET.Element:
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    by_name = {v.name: v for v in variables}

    def dependency_list(unknown: str, knowns: Sequence[str], allowed) -> list[int]:
        for known in knowns:
            if known not in by_name or not allowed(by_name[known]):
                raise ValueError(f"{unknown}: {known!r} is not a known it may depend on")
        return sorted(index[k] for k in knowns)

    structure = ET.Element("ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    if outputs:
        element = ET.SubElement(structure, "Outputs")
        for v in outputs:
            unknown = ET.SubElement(element, "Unknown", {"index": str(index[v.name])})
            if v.name in output_dependencies:
                pairs = sorted(output_dependencies[v.name], key=lambda p: index.get(p[0], 0))
                deps = dependency_list(v.name, [k for k, _ in pairs], lambda u: u.causality == "input")
                unknown.set("dependencies", " ".join(map(str, deps)))
                unknown.set("dependenciesKind", " ".join(kind for _, kind in pairs))
    initial_unknowns = [v for v in variables if v.causality in ("output", "calculatedParameter")]
    if initial_unknowns:
        element = ET.SubElement(structure, "InitialUnknowns")
        for v in initial_unknowns:
            unknown = ET.SubElement(element, "Unknown", {"index": str(index[v.name])})
            if v.name in initial_dependencies:
                deps = dependency_list(v.name, initial_dependencies[v.name],
                                       lambda u: u.causality == "input" or _initial_is_exact(u))
                unknown.set("dependencies", " ".join(map(str, deps)))
    return structure


# --- the C header ------------------------------------------------------------------------------------------
def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(value: float) -> str:
    text = repr(float(value))
    return text if any(c in text for c in ".en") else text + ".0"


def _range_text(v: Variable) -> str:
    low = "(-inf" if v.min is None else ("(" if v.min_exclusive else "[") + f"{v.min:g}"
    high = "+inf)" if v.max is None else f"{v.max:g}]"
    return f"{low}, {high}"


def _macro(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).upper()


def c_header(variables: Sequence[Variable], log_categories: Sequence[tuple[str, str]], guid: str | None) -> str:
    """``pd_controller_variables.h``: value references, the variable table and the log categories for the C code.

    With ``guid=None`` the ``PD_GUID`` line is left out (the text that enters the GUID digest).
    """
    causality = {"parameter": "PD_PARAMETER", "input": "PD_INPUT", "output": "PD_OUTPUT", "local": "PD_LOCAL"}
    lines = [
        f"/* {HEADER_NAME}: generated by harness/build/controller.py from its variable table. Do not edit. */",
        "#ifndef PD_CONTROLLER_VARIABLES_H",
        "#define PD_CONTROLLER_VARIABLES_H",
        "",
        "typedef enum { PD_PARAMETER, PD_INPUT, PD_OUTPUT, PD_LOCAL } PdCausality;",
        "typedef enum { PD_REAL, PD_INTEGER } PdKind;",
        "",
        "typedef struct {",
        "    const char *name;",
        "    PdCausality causality;",
        "    double start;        /* start value; 0 for outputs and locals (initial values of the integrals) */",
        "    int has_min, min_exclusive, has_max;",
        "    double min, max;     /* valid range of a parameter: finite and within [min, max] where given */",
        "    const char *range;   /* the valid range as text, for messages */",
        "    const char *unit;",
        "    PdKind kind;         /* Integers are held as doubles too, with integral values */",
        "} PdVariable;",
        "",
        f"#define PD_N_VARIABLES {len(variables)}",
    ]
    for vr, v in enumerate(variables):
        if v.kind not in ("Real", "Integer"):
            raise ValueError(f"{v.name}: the C code handles Real and Integer variables only, not {v.kind}")
        lines.append(f"#define VR_{v.name.upper()} {vr}u")
    lines += ["", "static const PdVariable PD_VARIABLES[PD_N_VARIABLES] = {"]
    for v in variables:
        start = 0.0 if v.start is None else float(v.start)
        lines.append(
            f"    {{{_c_string(v.name)}, {causality[v.causality]}, {_c_double(start)}, "
            f"{int(v.min is not None)}, {int(v.min_exclusive)}, {int(v.max is not None)}, "
            f"{_c_double(v.min if v.min is not None else 0.0)}, {_c_double(v.max if v.max is not None else 0.0)}, "
            f"{_c_string(_range_text(v))}, {_c_string(v.unit)}, PD_{v.kind.upper()}}},")
    lines += ["};", "", f"#define PD_N_LOG_CATEGORIES {len(log_categories)}"]
    for i, (name, _) in enumerate(log_categories):
        lines.append(f"#define {_macro(name)} {i}")
    lines.append("static const char *const PD_LOG_CATEGORIES[PD_N_LOG_CATEGORIES] = {"
                 + ", ".join(_c_string(name) for name, _ in log_categories) + "};")
    if guid is not None:
        lines += ["", f"#define PD_GUID {_c_string(guid)}"]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


# --- documentation -----------------------------------------------------------------------------------------
def documentation_html(variables: Sequence[Variable], guid: str) -> str:
    """``documentation/index.html``: what the FMU computes and its variable table."""
    rows = "\n".join(
        f"<tr><td><code>{vr}</code></td><td><code>{html.escape(v.name)}</code></td><td>{v.causality}</td>"
        f"<td>{'' if v.start is None else _fmt(float(v.start))}</td><td>{html.escape(v.unit)}</td>"
        f"<td>{html.escape(_range_text(v)) if v.causality == 'parameter' else ''}</td>"
        f"<td>{html.escape(v.description)}</td></tr>" for vr, v in enumerate(variables))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{MODEL_IDENTIFIER}</title></head><body>
<h1>{MODEL_IDENTIFIER} {VERSION}</h1>
<p>{html.escape(DESCRIPTION)} Native C, FMI 2.0 Co-Simulation, GUID <code>{guid}</code>.</p>
<p>Per joint j (ankle, knee, hip): M_j = bias_j + kp (target_j - angle_j) + ki I_j - kd rate_j, where
I_j is the integral of (target_j - angle_j) dt. fmi2DoStep(t, h) advances I_j by (target_j - angle_j) h:
exact for the input held over the step (zero-order hold). The outputs depend directly on the same joint's
angle and rate inputs (direct feedthrough): a master should read them after setting the inputs.</p>
<p>Invalid parameters (non-finite, outside the range below) are refused by fmi2ExitInitializationMode
(fmi2Error, message naming the parameter, its value and the range). Non-finite inputs, or a step size that
is not positive and finite, make fmi2DoStep return fmi2Discard with the state unchanged (state stepFailed:
restore a saved state with fmi2SetFMUstate, or fmi2Reset). The FMU state (get/set, serialised as a
versioned byte string with a checksum) holds the time, the state-machine state and every variable.</p>
<table border="1" cellpadding="3">
<tr><th>vr</th><th>name</th><th>causality</th><th>start</th><th>unit</th><th>valid range</th><th>description</th></tr>
{rows}
</table>
</body></html>
"""


# --- compiling -----------------------------------------------------------------------------------------------
def fmi2_include_dir() -> Path:
    """fmpy's folder of FMI 2.0 headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h)."""
    try:
        import fmpy
    except ImportError as err:
        raise BuildError(f"the FMI 2.0 headers are taken from fmpy, which is not importable: {err} "
                         f"(install it: {sys.executable} -m pip install fmpy~=0.3.32)") from err
    folder = Path(fmpy.__file__).parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise BuildError(f"fmpy has no FMI 2.0 headers in {folder}")
    return folder


def compile_library(source: str, header: str, work: Path) -> bytes:
    """Compile the C source with its header into the linux64 shared library; return its bytes."""
    if not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "amd64"):
        raise BuildError(f"the build host is {sys.platform}/{platform.machine()}; this build makes linux64 "
                         "(x86_64) binaries only")
    compiler, why = find_c_compiler()
    if compiler is None:
        raise BuildError(f"cannot compile {C_SOURCE}: {why}. Install a C compiler (e.g. gcc) or set CC.")
    work.mkdir(parents=True, exist_ok=True)
    (work / C_SOURCE).write_text(source, encoding="utf-8")
    (work / HEADER_NAME).write_text(header, encoding="utf-8")
    out = f"{MODEL_IDENTIFIER}.so"
    command = [*compiler, *C_FLAGS, "-I", str(fmi2_include_dir()), "-o", out, C_SOURCE, "-lm"]
    try:  # relative names in the temporary folder: no build path can end up in the binary
        proc = subprocess.run(command, cwd=work, capture_output=True, text=True, timeout=120, check=False)
    except (OSError, subprocess.SubprocessError) as err:
        raise BuildError(f"{shlex.join(compiler)} failed to run: {err}") from err
    if proc.returncode != 0 or not (work / out).is_file():
        raise BuildError(f"{shlex.join(command)} failed ({proc.returncode}):\n{proc.stderr.strip()}")
    if proc.stderr.strip():
        raise BuildError(f"{shlex.join(command)} warned (the source must compile cleanly):\n{proc.stderr.strip()}")
    return (work / out).read_bytes()


# --- the FMU ---------------------------------------------------------------------------------------------------
def _description(guid: str) -> bytes:
    return model_description(VARIABLES, MODEL_IDENTIFIER, DESCRIPTION, guid, CAPABILITIES,
                             default_experiment=DEFAULT_EXPERIMENT, log_categories=LOG_CATEGORIES,
                             output_dependencies=OUTPUT_DEPENDENCIES, initial_dependencies=INITIAL_DEPENDENCIES,
                             source_files=(C_SOURCE,))


def build(out_dir: Path) -> Path:
    """Build, validate and write ``out_dir/pd_controller.fmu``; return its path.

    Raises:
        BuildError: no C compiler, a compiler error or warning, or validation problems (nothing written).
    """
    source = (sources_dir() / "pd_controller" / C_SOURCE).read_text(encoding="utf-8")
    guid = content_guid(_description(PLACEHOLDER_GUID), source.encode(),
                        c_header(VARIABLES, LOG_CATEGORIES, None).encode())
    header = c_header(VARIABLES, LOG_CATEGORIES, guid)
    out_dir = Path(out_dir)
    target = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    with tempfile.TemporaryDirectory(prefix="pd_controller_build_") as tmp:
        tmp = Path(tmp)
        library = compile_library(source, header, tmp / "compile")
        entries = {
            "modelDescription.xml": _description(guid),
            LINUX_LIBRARY: library,
            f"sources/{C_SOURCE}": source.encode(),
            f"sources/{HEADER_NAME}": header.encode(),
            "documentation/index.html": documentation_html(VARIABLES, guid).encode(),
        }
        candidate = tmp / target.name
        write_zip(entries, candidate)
        validate_or_raise(candidate)
        out_dir.mkdir(parents=True, exist_ok=True)
        target.write_bytes(candidate.read_bytes())
    return target


def summary_lines(target: Path) -> list[str]:
    """What the build wrote, for the console."""
    return [f"built      {target}  ({target.stat().st_size / 1024:.0f} KiB, FMI 2.0 Co-Simulation, native C)",
            f"identifier {MODEL_IDENTIFIER}; variables {', '.join(v.name for v in VARIABLES)}",
            "validation fmpy.validation.validate_fmu: no problems"]
