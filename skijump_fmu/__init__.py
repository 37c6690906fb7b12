"""skijump_fmu: the pure model core of skijump_inrun (numpy/scipy only, no FMI import).

The 4-segment rigid dummy of Ettema, Braten & Bobbert (2005) on a curved in-run, with a
finite support base, per-segment drag and lift, snow friction, wind, and a driven 4-DOF
body for controllers and muscle models. See README.md and docs/model.md.
"""

from .errors import InputError, ParameterError
from .hill import HILL_PRESETS, HillGeometry, Track
from .model import InrunModel, simulate

__all__ = ["HILL_PRESETS", "HillGeometry", "InputError", "InrunModel", "ParameterError", "Track", "simulate"]
__version__ = "0.1.0"
