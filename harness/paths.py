"""Where the FMUs are built and where every command looks for them (standard library only).

One lookup order, for every FMU the project ships (``skijump_inrun.fmu``, ``skijump_inrun_integers.fmu``,
``skijump_inrun_fmi3.fmu``, ``muscle_torque.fmu``, ``pd_controller.fmu``) and in every command:

1. the path given on the command line (``--fmu`` and the like), and only that if given;
2. ``$SKIJUMP_FMU``: the in-run FMU itself; the other FMUs are looked for in its folder;
3. ``./dist/`` in the current directory;
4. ``dist/`` of the source checkout the harness runs from (an editable install or a clone);
5. the user's build folder, ``$XDG_DATA_HOME/skijump_inrun/dist`` (default ``~/.local/share/skijump_inrun/dist``),
   where ``skijump-harness build-fmu`` writes when the harness is not run from a checkout.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

FMU_ENV = "SKIJUMP_FMU"
INRUN_FMU = "skijump_inrun.fmu"
#: The folder holding ``harness/`` (a checkout's root, or site-packages once installed).
PACKAGE_PARENT = Path(__file__).resolve().parent.parent


class FmuNotFoundError(FileNotFoundError):
    """No FMU to drive; the message lists where it was looked for and how to build it."""


def checkout_root() -> Path | None:
    """The source checkout the harness runs from, or None once installed (no ``pyproject.toml`` beside it)."""
    return PACKAGE_PARENT if (PACKAGE_PARENT / "pyproject.toml").is_file() else None


def user_build_dir() -> Path:
    """The user's build folder (``$XDG_DATA_HOME/skijump_inrun/dist``, default ``~/.local/share/...``)."""
    data_home = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data_home) / "skijump_inrun" / "dist"


def default_build_dir() -> Path:
    """Where a build writes by default: the checkout's ``dist/``, else the user's build folder."""
    root = checkout_root()
    return root / "dist" if root is not None else user_build_dir()


def fmu_candidates(name: str = INRUN_FMU, path: str | os.PathLike | None = None) -> list[Path]:
    """The places looked at for the FMU file ``name``, in the order of the module docstring."""
    if path:
        return [Path(path)]
    candidates = []
    if os.environ.get(FMU_ENV):
        env = Path(os.environ[FMU_ENV])
        candidates.append(env if name == INRUN_FMU else env.parent / name)
    candidates.append(Path.cwd() / "dist" / name)
    root = checkout_root()
    if root is not None:
        candidates.append(root / "dist" / name)
    candidates.append(user_build_dir() / name)
    return list(dict.fromkeys(candidates))  # cwd may be the checkout


def find_fmu(path: str | os.PathLike | None = None, name: str = INRUN_FMU) -> Path:
    """The FMU ``name`` (absolute), from ``path`` or the lookup order; :class:`FmuNotFoundError` if none."""
    candidates = fmu_candidates(name, path)
    for candidate in candidates:
        if candidate.is_file():
            if not zipfile.is_zipfile(candidate):
                raise FmuNotFoundError(f"{candidate} is not an FMU (not a zip file)")
            return candidate.resolve()
    raise FmuNotFoundError(
        f"{name} not found (looked at {', '.join(str(c) for c in candidates)}); build it with "
        f"`skijump-harness build-fmu` (or `python build_fmu.py` in a checkout), or pass its path"
        + (f" / set {FMU_ENV}" if name == INRUN_FMU else ""))
