"""Build every FMU the project ships, from a checkout or from the installed package.

=========================  ======================================================================
``skijump_inrun.fmu``      the in-run model, FMI 2.0 Co-Simulation (:mod:`harness.build.inrun`)
``skijump_inrun_integers`` the same, enumerations declared as plain Integers (for libcosim)
``skijump_inrun_fmi3.fmu`` its FMI 3.0 twin, if pythonfmu3 can build here (:mod:`harness.build.fmi3`)
``muscle_torque.fmu``      the Hill-type muscle torque generators (:mod:`harness.build.muscle`)
``pd_controller.fmu``      the native C PID controller, if a C compiler is found (:mod:`harness.build.controller`)
=========================  ======================================================================

Entry points: ``python build_fmu.py`` in a checkout and ``skijump-harness build-fmu`` anywhere; both call
:func:`main`. The default output folder is :func:`harness.paths.default_build_dir`, where every command of
the harness looks (:mod:`harness.paths`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from harness.build.common import BuildError
from harness.paths import default_build_dir

__all__ = ["BuildError", "TARGETS", "build_all", "main"]

TARGETS = ("inrun", "fmi3", "muscle", "controller")


def _build_inrun(out_dir: Path, reference: bool) -> int:
    from harness.build import inrun

    inrun.print_summary(inrun.build(out_dir, reference=reference))
    return 0


def _build_fmi3(out_dir: Path, reference: bool) -> int:
    from harness.build.fmi3 import build_or_explain

    return build_or_explain(out_dir)  # 0 if built or unavailable here (it says why), 1 if it failed


def _build_muscle(out_dir: Path, reference: bool) -> int:
    from harness.build import muscle

    print("\n".join(muscle.summary_lines(muscle.build(out_dir))))
    return 0


def _build_controller(out_dir: Path, reference: bool) -> int:
    from harness.build import common, controller

    compiler, why = common.find_c_compiler()
    if compiler is None:  # a machine without a C compiler still gets the Python FMUs
        print(f"controller not built: {why}; install a C compiler (e.g. gcc) or set CC", file=sys.stderr)
        return 0
    print("\n".join(controller.summary_lines(controller.build(out_dir))))
    return 0


_BUILDERS = {"inrun": _build_inrun, "fmi3": _build_fmi3, "muscle": _build_muscle, "controller": _build_controller}


def build_all(out_dir: Path, targets=TARGETS, reference: bool = True) -> int:
    """Build ``targets`` (names of :data:`TARGETS`) into ``out_dir``, printing a summary of each.

    Returns 0 if all built (or were skipped with the reason: no pythonfmu3, no C compiler), else 1. The first
    :class:`BuildError` stops the build; FMUs already written stay.
    """
    status = 0
    for target in TARGETS:
        if target in targets:
            try:
                status |= _BUILDERS[target](Path(out_dir), reference)
            except BuildError as err:
                print(f"build: error ({target}): {err}", file=sys.stderr)
                return 1
    return status


def parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Build the project's FMUs (in-run FMI 2.0 and its Integers "
                                "variant, FMI 3.0 twin, muscle model, C controller).")
    add_arguments(p)
    return p


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The build's options, shared by ``build_fmu.py`` and ``skijump-harness build-fmu``."""
    p.add_argument("--out-dir", type=Path, default=None,
                   help=f"output folder (default: {default_build_dir()}, where every command looks)")
    p.add_argument("--only", action="append", choices=TARGETS, metavar="TARGET",
                   help=f"build only this FMU (repeatable; one of {', '.join(TARGETS)})")
    p.add_argument("--fmu-only", action="store_true", help="skip the in-run FMU's cross-check files")
    p.add_argument("--no-fmi3", action="store_true", help="skip the FMI 3.0 FMU")


def run(args: argparse.Namespace) -> int:
    targets = tuple(args.only or TARGETS)
    if args.no_fmi3:
        targets = tuple(t for t in targets if t != "fmi3")
    return build_all(args.out_dir or default_build_dir(), targets, reference=not args.fmu_only)


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    return run(parser(prog).parse_args(argv))
