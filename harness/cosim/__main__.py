"""``python -m harness.cosim``: see :mod:`harness.cosim.cli`."""

from harness.cosim.cli import main
from harness.fmu_exit import exit_now

if __name__ == "__main__":
    status = main()
    exit_now(status)  # skip the exit-time clean-up of a loaded pythonfmu library (docs/fmi.md)
    raise SystemExit(status)
