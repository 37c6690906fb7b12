"""Scenario files: the shipped ones validate against the FMU; a user's errors name the key at fault."""

from __future__ import annotations

import numpy as np
import pytest

from harness import backend
from harness.cli import main
from harness.scenario import ScenarioError, load, shipped_dir, shipped_names

SHIPPED = ("k120-hrs", "k120-lrs", "k90-lrs", "hs140-2008", "k120-fis-cubic", "k120-realistic-equipment",
           "k120-headwind-3", "k120-gusty-wind")


@pytest.fixture(scope="module")
def variables(fmu):
    """The FMU's variables from its modelDescription.xml."""
    return backend.variables(fmu)


def write(tmp_path, text, name="user.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_required_scenario_is_shipped_and_valid(variables):
    assert set(SHIPPED) <= set(shipped_names())
    for name in SHIPPED:
        sc = load(name, variables)
        assert sc.name == name
        assert sc.stop_time > 0 and 0 < sc.output_interval <= sc.stop_time
        for k, v in sc.parameters.items():
            info = variables[k]
            assert info.min is None or v >= info.min, (name, k)
            assert info.max is None or v <= info.max, (name, k)


def test_inheritance_overrides_the_base_and_never_inherits_paper_values(variables):
    hrs, lrs, k90 = load("k120-hrs", variables), load("k120-lrs", variables), load("k90-lrs", variables)
    assert (hrs.parameters["c_d"], hrs.parameters["c_f"], hrs.parameters["start_distance"]) == (0.93, 0.08, 70.0)
    assert (lrs.parameters["c_d"], lrs.parameters["c_f"], lrs.parameters["start_distance"]) == (0.31, 0.03, 47.0)
    assert lrs.parameters["curve_radius"] == 105.0  # from the base
    assert k90.parameters["curve_radius"] == 90.0 and k90.parameters["c_d"] == 0.31
    assert hrs.paper["inrun_time"] == 7.64 and lrs.paper["inrun_time"] == 5.85
    assert load("k120-headwind-3", variables).paper == {}
    assert load("k120-headwind-3", variables).inputs == {"wind_x": -3.0}
    assert load("k120-fis-cubic", variables).parameters["profile"] == 1


def test_gusty_wind_time_series_reaches_the_input_array(variables):
    sc = load("k120-gusty-wind", variables)
    data = np.genfromtxt(shipped_dir() / "gusty-wind.csv", delimiter=",", names=True)
    arr = sc.input_array()
    assert arr.dtype.names[0] == "time"
    assert set(arr.dtype.names[1:]) == {"wind_x", "wind_y"}
    inside = data["time"] <= sc.stop_time
    np.testing.assert_allclose(np.interp(data["time"][inside], arr["time"], arr["wind_x"]), data["wind_x"][inside])
    assert arr["time"][-1] >= sc.stop_time
    assert np.mean(data["wind_x"]) < -1.0  # a headwind on average


def test_constant_inputs_become_a_two_row_signal_and_zero_inputs_none(variables):
    arr = load("k120-headwind-3", variables).input_array()
    assert list(arr["time"]) == [0.0, 9.5] and list(arr["wind_x"]) == [-3.0, -3.0]
    assert load("k120-hrs", variables).input_array() is None


@pytest.mark.parametrize(("text", "key", "fragment"), [
    ('base = "k120-hrs"\nstop_time = 3\n', "stop_time", "unknown key"),
    ('[parameters]\ncdd = 0.5\n', "parameters.cdd", "unknown parameter"),
    ('[parameters]\nc_d = 5.0\n', "parameters.c_d", "valid range [0, 3]"),
    ('[parameters]\nbody_mass = 10\n', "parameters.body_mass", "out of range"),
    ('[parameters]\nc_f = "low"\n', "parameters.c_f", "must be a number"),
    ('[parameters]\nprofile = 0.5\n', "parameters.profile", "must be an integer"),
    ('[inputs]\nwind_z = 1.0\n', "inputs.wind_z", "unknown input"),
    ('[inputs.wind_x]\ncsv = "nope.csv"\n', "inputs.wind_x.csv", "not found"),
    ('[inputs.wind_x]\nfile = "gusty.csv"\n', "inputs.wind_x.file", "unknown key"),
    ('[simulation]\nstop_time = -1\n', "simulation.stop_time", "must be in (0, 600] s"),
    ('[simulation]\nstop_time = 1\noutput_interval = 2\n', "simulation.output_interval", "(0, stop_time"),
    ('[simulation]\nstep_size = 0.001\n', "simulation.step_size", "unknown key"),
    ('[paper]\ntake_off_speed = 24\n', "paper.take_off_speed", "unknown summary key"),
    ('base = "k121-hrs"\n', "scenario", "unknown scenario 'k121-hrs'"),
    ('parameters = 3\n', "parameters", "must be a table"),
    ('[parameters\n', "toml", "not valid TOML"),
])
def test_invalid_user_scenarios_name_the_key(tmp_path, variables, text, key, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load(path, variables)
    assert info.value.key == key
    assert f"{key}:" in str(info.value) and fragment in str(info.value)


def test_csv_without_the_column_names_the_key_not_the_content(tmp_path, variables):
    (tmp_path / "w.csv").write_text("time,wx\n0,1\n1,2\n")
    path = write(tmp_path, '[inputs.wind_x]\ncsv = "w.csv"\n')
    with pytest.raises(ScenarioError, match=r"inputs\.wind_x\.csv: w\.csv has no column 'wind_x' in its header row$"):
        load(path, variables)


def test_cli_validate_reports_the_key_and_fails(tmp_path, fmu, capsys):
    bad = write(tmp_path, 'base = "k120-hrs"\n[parameters]\nc_f = 0.9\n')
    good = write(tmp_path, 'base = "k120-lrs"\n[parameters]\nstart_distance = 50.0\n', "good.toml")
    assert main(["validate", str(good), "--fmu", fmu]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["validate", str(bad), "--fmu", fmu]) == 2
    err = capsys.readouterr().err
    assert "parameters.c_f: value 0.9 out of range; valid range [0, 0.5]" in err


def test_a_folder_named_like_a_shipped_scenario_does_not_hide_it(tmp_path, monkeypatch):
    """`run k120-lrs` from a folder holding the results of `run k120-hrs --out k120-hrs`: k120-lrs's base
    k120-hrs is still the shipped scenario."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "k120-hrs").mkdir()
    assert load("k120-lrs").parameters == load(str(shipped_dir() / "k120-lrs.toml")).parameters
    assert load("k120-hrs").name == "k120-hrs"
