"""The configuration model: validation messages, TOML round trip, presets."""

import math

import pytest

from rig_sim.config import RigConfig, parse_assignment
from rig_sim.errors import ConfigError
from rig_sim.presets import PRESETS, load_config

NOMINAL = PRESETS["nominal"]

INVALID = [
    ({"tank2.radius_m": -0.1}, "tank2.radius_m = -0.1 m must be > 0"),
    ({"tank2.radius_m": 0.0}, "tank2.radius_m = 0 m must be > 0"),
    ({"tank3.fill_height_m": 0.0}, "tank3.fill_height_m = 0 m must be > 0"),
    ({"tank2.fill_height_m": -0.01}, "must be > 0"),
    ({"tank2.fill_height_m": 0.195}, "tank2.fill_height_m = 0.195 m must be < 2*radius_m = 0.195 m"),
    ({"tank2.fill_height_m": 0.3}, "must be < 2*radius_m"),
    ({"tank2.fill_height_m": 0.02}, 'set model.shape_functions = "integrated"'),
    ({"friction.cstar_a": -1e-3}, "friction.cstar_a = -0.001 must be >= 0"),
    ({"friction.n_s": -1.0}, "friction.n_s = -1 must be >= 0"),
    ({"run.spin_rps": 0.0}, "run.spin_rps = 0 rev/s must be > 0"),
    ({"run.spin_rps": math.nan}, "run.spin_rps = nan must be finite"),
    ({"main_body.mass_kg": math.inf}, "must be finite"),
    ({"main_body.inertia_kgm2": [1.0, 1.0, 5.0]}, "triangle rule"),
    ({"main_body.inertia_kgm2": [1.0, 2.0]}, "must be a list of 3 numbers"),
    ({"run.environment": "moon"}, "run.environment = 'moon' must be one of ground, space"),
    ({"run.spin_rps": "fast"}, "run.spin_rps = 'fast' must be a number"),
    ({"run.spin_rps": True}, "must be a number"),
    ({"liquid.name": 3}, "must be a string"),
    ({"run.initial_nutation_deg": 20.0}, "must be < run.stop_nutation_deg"),
    ({"tank2.center_m": [0.0, 0.05, 0.145]}, "must lie off the spin axis"),
    ({"frction.cstar_a": 1.0}, "unknown key 'frction.cstar_a'; did you mean 'friction.cstar_a'?"),
    ({"tank9.radius_m": 1.0}, "unknown key"),
]


@pytest.mark.parametrize("overrides, message", INVALID)
def test_invalid_configurations_name_field_value_and_rule(overrides, message):
    with pytest.raises(ConfigError) as info:
        NOMINAL.replace(overrides)
    assert message in str(info.value)


def test_integrated_shape_functions_allow_a_low_fill():
    config = NOMINAL.replace({"model.shape_functions": "integrated", "tank2.fill_height_m": 0.02})
    assert config.tanks[0].fill_height_m == 0.02


@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_round_trip_through_toml(tmp_path, name):
    path = tmp_path / f"{name}.toml"
    path.write_text(PRESETS[name].to_toml())
    assert load_config(str(path)) == PRESETS[name]


def test_toml_keeps_the_base_preset_for_missing_keys(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('preset = "space"\n[friction]\ncstar_a = 1e-3\n[tank3]\nradius_m = 0.08\nfill_height_m = 0.08\n')
    config = load_config(str(path))
    assert config.name == "mine"
    assert config.is_space and config.friction.cstar_a == 1e-3 and config.friction.cstar_s == 5.5e-3
    assert config.tanks[1].radius_m == 0.08 and config.tanks[0].radius_m == 0.0975


@pytest.mark.parametrize("text, message", [
    ("[run]\nspin_rps = 'x'\n", "run.spin_rps = 'x' must be a number"),
    ("[run]\nspinrps = 2.0\n", "unknown key 'run.spinrps'"),
    ("colour = 1\n", "unknown key 'colour'"),
    ("[run\n", "is not valid TOML"),
    ("preset = 'mars'\n", "preset = 'mars' is not one of"),
    ("run = 3\n", "[run] must be a table"),
])
def test_bad_toml_files(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(str(path))
    assert message in str(info.value)


def test_unknown_source():
    with pytest.raises(ConfigError, match="neither a preset"):
        load_config("no_such_preset")


def test_every_parameter_is_reachable_by_a_flat_key():
    flat = NOMINAL.flat()
    for key in ("main_body.mass_kg", "main_body.inertia_kgm2", "main_body.com_m", "tank2.center_m", "tank3.radius_m",
                "tank2.fill_height_m", "liquid.density_kgm3", "liquid.kinematic_viscosity_m2s", "friction.cstar_a",
                "friction.cstar_s", "friction.n_a", "friction.n_s", "run.spin_rps", "run.environment",
                "run.gravity_mps2", "run.initial_nutation_deg", "run.duration_s", "model.inertia_reference",
                "model.friction_torque", "model.shape_functions", "model.tank_reference"):
        assert key in flat
    changed = NOMINAL.replace({key: value for key, value in flat.items()})
    assert changed == NOMINAL


def test_parse_assignment():
    assert parse_assignment("friction.cstar_a=4e-3") == ("friction.cstar_a", 4e-3)
    assert parse_assignment("run.environment=space") == ("run.environment", "space")
    assert parse_assignment("tank2.center_m=[0, -0.1, 0.1]") == ("tank2.center_m", [0, -0.1, 0.1])
    with pytest.raises(ConfigError):
        parse_assignment("novalue")


def test_default_config_is_the_nominal_rig():
    default = RigConfig()
    assert default.replace({}) == default
    assert NOMINAL.main_body == default.main_body and NOMINAL.tanks == default.tanks


def test_tank_count_round_trips_and_can_shrink(tmp_path):
    one = RigConfig.from_dict({"tank_count": 1}, base=NOMINAL)
    assert len(one.tanks) == 1 and one.tanks[0] == NOMINAL.tanks[0]
    path = tmp_path / "one.toml"
    path.write_text(one.to_toml())
    assert load_config(str(path)) == one
    with pytest.raises(ConfigError, match="tank3 is given but tank_count = 1"):
        RigConfig.from_dict({"tank_count": 1, "tank3": {"radius_m": 0.05}}, base=NOMINAL)
    with pytest.raises(ConfigError, match="tank_count = 0 must be an integer >= 1"):
        RigConfig.from_dict({"tank_count": 0}, base=NOMINAL)
