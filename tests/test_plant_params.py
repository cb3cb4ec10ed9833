"""The [plant] scenario section: every parameter documented, bad input named."""

import copy
import tomllib

import pytest

from network.errors import ConfigError
from plant.model import Plant
from plant.params import BASE_FILE, TABLES, base_section, read, with_values


def test_every_base_parameter_has_value_unit_and_source():
    raw = tomllib.loads(BASE_FILE.read_text())["plant"]
    entries = [("step_ns", raw["step_ns"])] + [
        (f"{t}.{k}", e) for t in TABLES for k, e in raw[t].items()]
    assert len(entries) > 60
    for name, entry in entries:
        assert set(entry) == {"value", "unit", "source"}, name
        assert entry["source"].startswith(("[S", "[D", "[A")), name


def test_unknown_key_names_the_key():
    section = copy.deepcopy(base_section())
    section["motor"]["torque_konstant"] = section["motor"].pop("torque_constant")
    with pytest.raises(ConfigError, match=r"plant\.motor\.torque_konstant.*did you mean 'torque_constant'"):
        Plant.from_scenario(section)
    section = copy.deepcopy(base_section())
    section["wheels"] = {}
    with pytest.raises(ConfigError, match=r"plant\.wheels"):
        Plant.from_scenario(section)


def test_missing_key_is_named():
    section = copy.deepcopy(base_section())
    del section["battery"]["voltage"]
    with pytest.raises(ConfigError, match=r"plant\.battery\.voltage: missing"):
        read(section)


@pytest.mark.parametrize("key, value, words", [
    ("body__mass", -2.0, "plant.body.mass"),
    ("gearhead__efficiency", 1.2, "plant.gearhead.efficiency"),
    ("encoder__counts_per_turn", 16.5, "plant.encoder.counts_per_turn"),
    ("battery__voltage", float("nan"), "plant.battery.voltage"),
    ("arena__walls", [[[0, 0]]], "plant.arena.walls[0]"),
    ("arena__walls", [[[0, 0], [1, "a"]]], "plant.arena.walls[0][1]"),
    ("gp2d02__mount_angles_deg", [], "plant.gp2d02.mount_angles_deg"),
])
def test_bad_values_are_refused(key, value, words):
    with pytest.raises(ConfigError) as err:
        read(with_values(base_section(), **{key: value}))
    assert words in str(err.value)


def test_unit_table_with_an_unknown_field_is_refused():
    section = copy.deepcopy(base_section())
    section["wheel"]["radius"]["units"] = "m"
    with pytest.raises(ConfigError, match=r"plant\.wheel\.radius\.units"):
        read(section)


def test_bare_numbers_are_accepted():
    section = copy.deepcopy(base_section())
    section["body"]["mass"] = 2.5
    assert read(section).body.mass == 2.5


def test_step_too_long_for_the_regularised_friction_is_refused():
    with pytest.raises(ConfigError, match="plant.step_ns"):
        Plant.from_scenario(with_values(base_section(), step_ns=5_000_000))
    Plant.from_scenario(with_values(base_section(), step_ns=5_000_000, floor__stiction_speed=0.02))


def test_scenario_including_the_base_file(tmp_path):
    scenario = tmp_path / "mine.toml"
    scenario.write_text(f'include = ["{BASE_FILE}"]\n[plant.body]\n'
                        'mass = {value = 2.4, unit = "kg", source = "test"}\n')
    from network.scenario import load
    plant = Plant.from_scenario(load(scenario)["plant"], seed=1)
    assert plant.params.body.mass == 2.4
    assert plant.params.wheel.radius == 0.025
