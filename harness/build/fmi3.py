"""Build ``skijump_inrun_fmi3.fmu``, the FMI 3.0 Co-Simulation twin of ``skijump_inrun.fmu`` (docs/fmi3.md).

:func:`build_fmi3` raises; :func:`build_or_explain` prints and returns an exit status (used by
``python build_fmu.py`` and ``skijump-harness build-fmu``).

Steps:

1. pythonfmu3 (tested: 0.3.4) builds the FMU from ``fmu_src/skijump_inrun_fmi3.py``, bundling the core
   ``skijump_fmu``, the bundle loader and the adapter logic shared with the FMI 2.0 face
   (``fmu_src/inrun_slave.py``) into ``resources/``. pythonfmu3's binaries are kept as they are
   (``x86_64-linux`` and ``x86_64-windows``; no shim).
2. ``modelDescription.xml`` is rewritten from the variable table (:data:`skijump_fmu.interface.VARIABLES`),
   after checking that pythonfmu3 registered exactly the table's variables with the expected types and value
   references: units, min/max, start values, ``<Enumeration declaredType=...>`` with ``<TypeDefinitions>``,
   the independent ``time``, ``<ModelStructure>``, the capability flags under their FMI 3 names, and no
   ``generationDateAndTime``. pythonfmu3's variable classes cannot express min/max, silently drop FMI 2
   spellings of the flags and default ``canHandleVariableCommunicationStepSize`` to false.
3. The zip is rewritten reproducibly (sorted entries, fixed timestamps, an ``instantiationToken`` derived from
   the content) without ``sources/`` (pythonfmu3's C++ wrapper, not a compilable source FMU).
4. ``fmpy.validation.validate_fmu`` must report no problem, otherwise nothing is written.

Without pythonfmu3 (or without its binary for this platform) nothing is built and the reason is given;
the FMI 2.0 build does not depend on this one.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from harness.build.common import (
    AUTHOR,
    LICENSE,
    core_package_dir,
    fmt,
    project_version,
    set_range,
    sources_dir,
    unit_definitions,
    write_fmu,
    zip_entries,
)
from harness.build.inrun import MODEL_IDENTIFIER, START_TIME, STEP_SIZE, STOP_TIME  # the FMI 2.0 twin's

FMU_NAME = f"{MODEL_IDENTIFIER}_fmi3.fmu"
PYTHONFMU3_REQUIREMENT = "pythonfmu3~=0.3.4"
TESTED_VERSIONS = ("0.3.4",)
CAPABILITIES = {"needsExecutionTool": "true", "canBeInstantiatedOnlyOncePerProcess": "false",
                "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
                "canHandleVariableCommunicationStepSize": "true"}
# Child order of <fmiModelDescription> in fmi3ModelDescription.xsd.
XSD_ORDER = ("ModelExchange", "CoSimulation", "ScheduledExecution", "UnitDefinitions", "TypeDefinitions",
             "LogCategories", "DefaultExperiment", "ModelVariables", "ModelStructure", "Annotations")
#: The independent variable FMI 3 requires (value reference: the row after the table's last).
TIME_DESCRIPTION = "Simulation time on the host's clock (the independent variable)."
#: The table's descriptions of the two hidden Booleans speak of the FMI 2 shim; in this FMU:
FMI3_DESCRIPTIONS = {
    "initialization_failed": "True once initialisation has rejected the parameters (fmi3ExitInitializationMode "
                             "still returns fmi3OK, pythonfmu3 ignores the failure; every fmi3DoStep then returns "
                             "fmi3Error); internal, not part of the interface contract.",
    "state_rejected": "True if the last fmi3SetFMUState or fmi3DeserializeFMUState was refused (the call still "
                      "returns fmi3OK and the FMU keeps its state); internal, not part of the interface contract.",
}


class Fmi3Unavailable(RuntimeError):
    """pythonfmu3 cannot build here (not installed, or no binary for this platform); the message says why."""


class Fmi3BuildError(RuntimeError):
    """The FMI 3 build ran and failed; the message says why."""


def pythonfmu3_builder():
    """pythonfmu3's builder module, or :class:`Fmi3Unavailable` with the reason and the fix."""
    try:
        builder = importlib.import_module("pythonfmu3.builder")
    except ImportError as err:
        raise Fmi3Unavailable(
            f"the Python package 'pythonfmu3' is not importable from {sys.executable} ({err}). Install it with: "
            f"{sys.executable} -m pip install '{PYTHONFMU3_REQUIREMENT}' (or the project's [fmi3] extra)") from err
    if not builder.FmuBuilder.has_binary():
        from pythonfmu3.osutil import get_platform

        raise Fmi3Unavailable(f"pythonfmu3 {pythonfmu3_version()} ships no binary for this platform "
                              f"({get_platform()}); its wheels have x86_64-linux and x86_64-windows only")
    return builder


def pythonfmu3_version() -> str:
    try:
        return importlib.metadata.version("pythonfmu3")
    except importlib.metadata.PackageNotFoundError:
        return "?"


# --- modelDescription.xml ------------------------------------------------------------------------------
def fmi3_tag(var) -> str:
    """The element of a table row in FMI 3: Float64, Int32, Enumeration (accessed as Int64) or Boolean."""
    if var.kind == "Real":
        return "Float64"
    if var.kind == "Integer":
        return "Enumeration" if var.declared_type else "Int32"
    return "Boolean"


def postprocess_model_description(xml_bytes: bytes, variables, version: str) -> ET.Element:
    """The ``<fmiModelDescription>`` of the FMU, rewritten from the table (instantiationToken still to be set)."""
    from skijump_fmu.interface import UNITS

    root = ET.fromstring(xml_bytes)
    _check_registration(root, variables)
    attrib = {"fmiVersion": "3.0", "modelName": MODEL_IDENTIFIER, "instantiationToken": "",
              "description": root.get("description") or "", "author": AUTHOR,
              "version": version, "license": LICENSE,
              "generationTool": f"{root.get('generationTool')} + skijump_inrun harness.build",
              "variableNamingConvention": "flat"}
    new = ET.Element("fmiModelDescription", attrib)
    ET.SubElement(new, "CoSimulation", {"modelIdentifier": MODEL_IDENTIFIER, **CAPABILITIES})
    unit_definitions(new, {v.unit for v in variables if v.kind == "Real"} | {"s"}, UNITS)
    new.append(_type_definitions(variables))
    categories = root.find("LogCategories")
    if categories is not None:
        new.append(categories)
    ET.SubElement(new, "DefaultExperiment", {"startTime": fmt(START_TIME), "stopTime": fmt(STOP_TIME),
                                             "stepSize": fmt(STEP_SIZE)})
    new.append(_model_variables(variables))
    new.append(_model_structure(variables))
    tags = [child.tag for child in new]
    if tags != sorted(tags, key=XSD_ORDER.index):
        raise Fmi3BuildError(f"model description children out of the FMI 3 XSD order: {tags}")
    return new


def _check_registration(root: ET.Element, variables) -> None:
    """pythonfmu3 registered exactly the table's variables, with their types and value references, then time."""
    if root.get("fmiVersion") != "3.0" or root.find("CoSimulation") is None:
        raise Fmi3BuildError("pythonfmu3 did not write an FMI 3.0 Co-Simulation model description")
    raw = list(root.find("ModelVariables"))
    expected = [(v.name, str(i), "Int64" if fmi3_tag(v) == "Enumeration" else fmi3_tag(v))
                for i, v in enumerate(variables)] + [("time", str(len(variables)), "Float64")]
    found = [(e.get("name"), e.get("valueReference"), e.tag) for e in raw]
    if found != expected:
        wrong = next((f, e) for f, e in zip(found + [None] * len(expected), expected + [None] * len(found))
                     if f != e)
        raise Fmi3BuildError(f"the FMU's variables are not the table's (found, expected): {wrong}")
    if raw[-1].get("causality") != "independent":
        raise Fmi3BuildError("the last variable of the FMU is not the independent variable time")


def _type_definitions(variables) -> ET.Element:
    from skijump_fmu.interface import ENUMERATIONS

    types = ET.Element("TypeDefinitions")
    for name in dict.fromkeys(v.declared_type for v in variables if v.declared_type):
        enum = ENUMERATIONS[name]
        element = ET.SubElement(types, "EnumerationType", {"name": name, "description": enum.description})
        for item, value, description in enum.items:
            ET.SubElement(element, "Item", {"name": item, "value": str(value), "description": description})
    return types


def _model_variables(variables) -> ET.Element:
    model_variables = ET.Element("ModelVariables")
    for index, var in enumerate(variables):
        tag = fmi3_tag(var)
        element = ET.SubElement(model_variables, tag, {
            "name": var.name, "valueReference": str(index),
            "description": FMI3_DESCRIPTIONS.get(var.name, var.description),
            "causality": var.causality, "variability": var.variability})
        if tag == "Enumeration":
            element.set("declaredType", var.declared_type)
        if tag == "Float64":
            element.set("unit", var.unit)
        if tag in ("Float64", "Int32", "Enumeration"):
            set_range(element, var)
        if var.causality in ("parameter", "input"):
            element.set("start", fmt(var.start))
    ET.SubElement(model_variables, "Float64", {
        "name": "time", "valueReference": str(len(variables)), "description": TIME_DESCRIPTION,
        "causality": "independent", "variability": "continuous", "unit": "s"})
    return model_variables


def _model_structure(variables) -> ET.Element:
    structure = ET.Element("ModelStructure")
    for index, var in enumerate(variables):
        if var.causality == "output":
            ET.SubElement(structure, "Output", {"valueReference": str(index)})
    for index, var in enumerate(variables):
        if var.causality in ("output", "calculatedParameter"):  # all have initial="calculated"
            ET.SubElement(structure, "InitialUnknown", {"valueReference": str(index)})
    return structure


# --- build ------------------------------------------------------------------------------------------------
def build_fmi3(out_dir: Path) -> dict:
    """Build, post-process and validate ``out_dir/skijump_inrun_fmi3.fmu``; return a summary dict.

    Raises:
        Fmi3Unavailable: pythonfmu3 cannot build here (nothing is written).
        Fmi3BuildError: the build or its validation failed (nothing is written).
    """
    builder = pythonfmu3_builder()
    try:
        validation = importlib.import_module("fmpy.validation")
    except ImportError as err:
        raise Fmi3Unavailable(f"fmpy (which validates the FMU) is not importable: {err}") from err
    from harness.build.documentation import documentation_entries
    from skijump_fmu.interface import VARIABLES

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / FMU_NAME
    with tempfile.TemporaryDirectory(prefix="skijump_build_fmi3_") as tmp:
        tmp = Path(tmp)
        try:
            src = sources_dir()
            built = builder.FmuBuilder.build_FMU(
                src / f"{MODEL_IDENTIFIER}_fmi3.py", dest=tmp / "raw",
                project_files=[core_package_dir(), src / "bundle.py", src / "inrun_slave.py"],
                **{k: v == "true" for k, v in CAPABILITIES.items()})
        except Exception as err:  # pythonfmu3 imports and instantiates the slave: report whatever it raised
            raise Fmi3BuildError(f"pythonfmu3 {pythonfmu3_version()} failed to build the FMU: "
                                 f"{type(err).__name__}: {err}") from err
        with zipfile.ZipFile(built) as zin:
            root = postprocess_model_description(zin.read("modelDescription.xml"), VARIABLES, project_version())
        candidate = tmp / FMU_NAME
        # without sources/: pythonfmu3's C++ wrapper, not a compilable source FMU
        entries = {**zip_entries(Path(built), skip_prefixes=("sources/",)), **documentation_entries()}
        token = write_fmu(entries, root, candidate, token_attribute="instantiationToken")
        problems = validation.validate_fmu(str(candidate))
        if problems:
            raise Fmi3BuildError(f"fmpy.validation.validate_fmu reported problems in {FMU_NAME}; nothing written:\n  "
                                 + "\n  ".join(map(str, problems)))
        target.write_bytes(candidate.read_bytes())
    with zipfile.ZipFile(target) as z:
        names = z.namelist()
    return {"fmu": target, "token": token, "size": target.stat().st_size, "pythonfmu3": pythonfmu3_version(),
            "platforms": sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2}),
            "variables": len(VARIABLES) + 1}


def build_or_explain(out_dir: Path) -> int:
    """Build the FMI 3 FMU and print a summary; if pythonfmu3 cannot build here, say why. Returns an exit
    status: 0 if built or unavailable (the FMI 2 build stands on its own), 1 if the build failed."""
    try:
        summary = build_fmi3(out_dir)
    except Fmi3Unavailable as err:
        print(f"fmi3       not built: {err}", file=sys.stderr)
        return 0
    except Fmi3BuildError as err:
        print(f"build: error (FMI 3.0): {err}", file=sys.stderr)
        return 1
    untested = "" if summary["pythonfmu3"] in TESTED_VERSIONS else f" (untested; tested: {', '.join(TESTED_VERSIONS)})"
    print(f"fmi3       {summary['fmu']}  ({summary['size'] / 1024:.0f} KiB, FMI 3.0 Co-Simulation, pythonfmu3 "
          f"{summary['pythonfmu3']}{untested}; {', '.join(summary['platforms'])}; token {summary['token']}; "
          "validate_fmu: no problems)")
    return 0
