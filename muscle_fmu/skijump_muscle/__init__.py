"""skijump_muscle: joint-level Hill-type muscle torque generators (pure model, numpy only).

The import name is unique on purpose: the muscle FMU bundles this package, and two pythonfmu FMUs in one process
share ``sys.modules`` (see FMI_NOTES.md).
"""

from .model import (
    JOINT_PARAMETERS,
    JOINTS,
    SHARED_PARAMETERS,
    MuscleModel,
    MuscleParameters,
    MuscleState,
    ce_velocity,
    force_length,
    pee_moment,
    see_moment,
)

__all__ = [
    "JOINTS",
    "JOINT_PARAMETERS",
    "SHARED_PARAMETERS",
    "MuscleModel",
    "MuscleParameters",
    "MuscleState",
    "ce_velocity",
    "force_length",
    "pee_moment",
    "see_moment",
]
