"""skijump_inrun harness: paper scenarios, figures, release-distance solving and Dask sweeps.

The harness drives ``dist/skijump_inrun.fmu`` through fmpy (:mod:`harness.backend`) and reads every
result by name. See ``docs/harness.md``.
"""

__all__ = ["analysis", "backend", "figures", "run", "scenario", "solve", "sweep"]
