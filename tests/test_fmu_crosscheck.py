"""The FMI cross-check artefacts written by build_fmu.py: valid, and reproduced by a fresh simulation."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import MODEL_IDENTIFIER

# fmpy 0.3.32's validate_result imports scipy.ndimage.filters, deprecated in SciPy
pytestmark = pytest.mark.filterwarnings("ignore:Please import:DeprecationWarning")


def test_artefacts_follow_the_cross_check_rules(fmu_build, tmp_path):
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu

    # <fmi version>/<type>/<platform>/<tool>/<tool version>/<model>/ as in the fmi-cross-check repository
    model_dir = tmp_path / "2.0" / "cs" / "linux64" / "skijump_inrun" / "0.1.0" / MODEL_IDENTIFIER
    model_dir.mkdir(parents=True)
    for key in ("fmu", "ref", "in", "opt"):
        shutil.copy(fmu_build[key], model_dir)
    assert validate_test_fmu(str(model_dir)) == []


def test_options_are_the_default_experiment(fmu_build):
    from fmpy.util import read_ref_opt_file

    opts = read_ref_opt_file(str(fmu_build["opt"]))
    assert (opts["StartTime"], opts["StopTime"], opts["StepSize"]) == (0.0, 12.0, 0.001)


def test_a_fresh_simulation_validates_against_the_reference(fmu_build):
    """As a cross-check tool does: read the options, inputs and reference, simulate, validate_result."""
    from fmpy import simulate_fmu
    from fmpy.cross_check import validate_result
    from fmpy.util import read_csv, read_ref_opt_file

    opts = read_ref_opt_file(str(fmu_build["opt"]))
    reference = read_csv(str(fmu_build["ref"]))
    inputs = read_csv(str(fmu_build["in"]))
    result = simulate_fmu(str(fmu_build["fmu"]), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                          output_interval=opts["StepSize"], input=inputs, output=list(reference.dtype.names[1:]))
    assert validate_result(result, reference, opts["StartTime"], opts["StopTime"]) is None
    # and it is the same run, not merely inside the band
    stride = round((reference["time"][1] - reference["time"][0]) / opts["StepSize"])
    for name in reference.dtype.names[1:]:
        assert np.allclose(result[name][::stride], reference[name], rtol=1e-12, atol=1e-12), name


def test_validation_catches_a_wrong_result(fmu_build):
    """The band check can fail: a result with the speed scaled by 1.3 does not validate."""
    from fmpy.cross_check import validate_result
    from fmpy.util import read_csv

    reference = read_csv(str(fmu_build["ref"]))
    wrong = reference.copy()
    wrong["speed"] = wrong["speed"] * 1.3
    assert validate_result(wrong, reference, 0.0, 12.0) is not None
