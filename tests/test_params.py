"""Parameters: defaults from Table 2.1, validation, TOML round trip, clear errors."""

import math

import pytest

from twin.errors import InvalidParameter, TwinError, UnknownName
from twin.params import (
    DEFAULT_PARAMS_FILE,
    ORIENTATIONS,
    TubeParams,
    TwinParams,
    load_params,
    save_params,
    tendon_index,
)


def test_defaults_match_thesis_table_2_1():
    p = TwinParams()
    assert p.tube.second_moment_m4 == pytest.approx(2.844e-15, rel=1e-3)
    assert p.tendon.area_m2 == pytest.approx(1.267e-8, rel=1e-3)
    assert p.tube_tendon_stiffness_pa == pytest.approx(10.91e9, rel=2e-3)
    assert p.sma.stress_slope_pa_k == pytest.approx(3.5e6)
    assert p.thermal.max_current_a == pytest.approx(0.325, abs=1e-3)


def test_default_file_equals_defaults():
    assert load_params(DEFAULT_PARAMS_FILE) == TwinParams()


def test_toml_round_trip(tmp_path):
    p = TwinParams().replace(sim={"n_segments": 12}, rig={"orientation": "horizontal-y"})
    save_params(p, tmp_path / "p.toml")
    assert load_params(tmp_path / "p.toml") == p


@pytest.mark.parametrize(
    ("section", "key", "value", "match"),
    [
        ("tube", "length_m", -0.1, r"tube.length_m = -0.1 m: allowed range \(0.0, 1.0\]"),
        ("tube", "youngs_modulus_pa", math.nan, "tube.youngs_modulus_pa"),
        ("sim", "n_segments", 1, r"sim.n_segments = 1 1: allowed range \[2, 200\]"),
        ("sim", "n_segments", 2.5, "sim.n_segments = 2.5: expected an integer"),
        ("sim", "integrator", "rk4", "sim.integrator = 'rk4': expected one of discrete"),
        ("tendon", "prestrain", "a lot", "tendon.prestrain = 'a lot': expected a number"),
        (
            "rig",
            "orientation",
            "upright",
            "rig.orientation = 'upright': expected one of tip-up, tip-down, horizontal-x, "
            "horizontal-y, none$",
        ),
        ("rig", "gravity_m_s2", 0.0, r"rig.gravity_m_s2 = 0.0 m/s\^2: allowed range \(0.0"),
    ],
)
def test_invalid_values_name_field_value_and_range(section, key, value, match):
    with pytest.raises(InvalidParameter, match=match):
        TwinParams().replace(**{section: {key: value}})


def test_invalid_parameter_is_twin_error_and_value_error():
    with pytest.raises(TwinError):
        TubeParams(length_m=0.0)
    with pytest.raises(ValueError):
        TubeParams(length_m=0.0)


def test_inner_diameter_must_be_below_outer():
    with pytest.raises(InvalidParameter, match="must be below tube.outer_diameter_m"):
        TubeParams(inner_diameter_m=1e-3)


def test_toml_unknown_key_is_rejected(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[tube]\nlenght_m = 0.1\n")
    with pytest.raises(InvalidParameter, match="unknown key.*lenght_m.*allowed: .*length_m"):
        load_params(f)


def test_toml_unknown_section_is_rejected(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[tubes]\nlength_m = 0.1\n")
    with pytest.raises(InvalidParameter, match="unknown key.*tubes"):
        load_params(f)


def test_toml_wrong_type_is_rejected(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[sim]\ntimestep_s = "fast"\n')
    with pytest.raises(InvalidParameter, match="sim.timestep_s = 'fast': expected a number"):
        load_params(f)


def test_malformed_toml_names_the_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[sim\n")
    with pytest.raises(InvalidParameter, match="p.toml: not valid TOML"):
        load_params(f)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(InvalidParameter, match="cannot read parameter file"):
        load_params(tmp_path / "nope.toml")


def test_unknown_tendon_name_lists_the_allowed_ones():
    assert tendon_index("yz+") == 2
    with pytest.raises(UnknownName, match="unknown tendon 'xz'; expected one of xz\\+, xz-"):
        tendon_index("xz")


def test_camera_names_must_be_the_two_rig_cameras():
    p = TwinParams()
    cams = (p.rig.cameras[0], p.rig.cameras[0])
    with pytest.raises(InvalidParameter, match="rig.cameras"):
        p.replace(rig={"cameras": cams})


@pytest.mark.parametrize(
    ("orientation", "gravity"),
    [
        ("tip-up", (0.0, 0.0, -9.81)),
        ("tip-down", (0.0, 0.0, 9.81)),
        ("horizontal-x", (-9.81, 0.0, 0.0)),
        ("horizontal-y", (0.0, -9.81, 0.0)),
        ("none", (0.0, 0.0, 0.0)),
    ],
)
def test_orientation_names_the_gravity_vector(orientation, gravity):
    rig = TwinParams().replace(rig={"orientation": orientation}).rig
    assert rig.gravity_vector_m_s2 == gravity
    assert rig.orientation_description.startswith(f"{orientation}: ")
    assert "gravity (" in rig.orientation_description


def test_default_orientation_is_tip_up_as_before():
    p = load_params()
    assert p.rig.orientation == "tip-up"
    assert p.rig.gravity_vector_m_s2 == (0.0, 0.0, -9.81)
    assert set(ORIENTATIONS) == {"tip-up", "tip-down", "horizontal-x", "horizontal-y", "none"}


def test_a_bad_orientation_in_a_file_is_one_line_naming_the_choices(tmp_path, capsys):
    from twin.app.cli import main

    f = tmp_path / "p.toml"
    f.write_text('[rig]\norientation = "sideways"\n')
    with pytest.raises(InvalidParameter, match="rig.orientation = 'sideways': expected one of"):
        load_params(f)
    assert main(["run", "arc", "--params", str(f), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rig.orientation = 'sideways'" in err[0] and "tip-up" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("vector", "orientation"),
    [([0.0, 0.0, -9.81], "tip-up"), ([0.0, 0.0, 0.0], "none"), ([-9.81, 0.0, 0.0], "horizontal-x")],
)
def test_a_former_sim_gravity_vector_reads_as_its_orientation(vector, orientation):
    """Files and logs written before ``rig.orientation`` (``params_json`` of a recorded run)."""
    data = TwinParams().to_dict()
    del data["rig"]["orientation"], data["rig"]["gravity_m_s2"]
    data["sim"]["gravity_m_s2"] = vector
    p = TwinParams.from_dict(data)
    assert p.rig.orientation == orientation
    assert p.rig.gravity_vector_m_s2 == tuple(vector)


def test_a_former_sim_gravity_vector_that_names_no_orientation_is_refused():
    data = {"sim": {"gravity_m_s2": [0.0, 5.0, -8.0]}}
    with pytest.raises(InvalidParameter, match=r"sim.gravity_m_s2 = .*rig.orientation \(one of"):
        TwinParams.from_dict(data)
    data = {"sim": {"gravity_m_s2": [0.0, 0.0, 0.0]}, "rig": {"orientation": "tip-up"}}
    with pytest.raises(InvalidParameter, match="disagrees with params.rig.orientation"):
        TwinParams.from_dict(data)
    with pytest.raises(InvalidParameter, match="unknown key.*gravity_m_s2"):
        TwinParams().replace(sim={"gravity_m_s2": (0.0, 0.0, 0.0)})
