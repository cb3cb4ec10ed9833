"""The network description: validated with one-line errors, AxeBot as one description of
many, and a backplane (network/) that names no node of any robot."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from axebot import networks
from network.errors import ConfigError
from network.topology import check_types, parse
from harness.live_run import AXEBOT

REPO = Path(__file__).resolve().parents[1]


def description(**changes):
    base = {"name": "t",
            "node": [{"name": "world", "type": "axebot-plant", "shared": True}, {"name": "board", "type": "axebot-psoc"},
                     {"name": "gateway", "type": "axebot-mbed"}],
            "can": [{"name": "can", "members": ["board", "gateway"]}],
            "wire": [{"node": "board", "to": "world", "pins": ["bridge"]}]}
    return {**base, **changes}


@pytest.mark.parametrize("changes, message", [
    ({"node": [{"name": "a", "type": "no-such-type"}, {"name": "b", "type": "axebot-mbed"}],
      "can": [], "wire": []}, "unknown node type 'no-such-type': installed node types are "),
    ({"can": [{"name": "can", "members": ["board", "ghost"]}]}, "can bus 'can' member 'ghost' is not a per-robot node"),
    ({"node": [{"name": "board", "type": "axebot-psoc"}, {"name": "board", "type": "axebot-mbed"}], "can": [],
      "wire": []}, "two nodes named 'board'"),
    ({"wire": [{"node": "board", "to": "world", "pins": ["bridge"]},
               {"node": "gateway", "to": "world", "pins": ["bridge"]}]}, "pin 'bridge' is wired to 'world' twice"),
    ({"node": [{"name": "psoc2", "type": "axebot-psoc"}], "can": [], "wire": []}, "not ending in a digit"),
    ({"node": [{"name": "hub", "type": "axebot-psoc"}], "can": [], "wire": []}, "none of hub, tools"),
    ({"colour": "red"}, "network.colour: unknown key"),
    ({"wire": [{"node": "board", "to": "gateway", "pins": ["bridge"]}]}, "'gateway': not a shared node"),
    ({"goal_node": "world"}, "goal_node = 'world': not a per-robot node"),
    ({"unread_sections": "mbed"}, "unread_sections = 'mbed': a list of scenario table names"),
])
def test_an_error_in_a_description_is_one_line_naming_it(changes, message):
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        check_types(parse(description(**changes)))
    assert "\n" not in str(err.value)


def test_a_cli_run_of_a_bad_description_says_one_line_and_starts_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('include = "axebot"\nname = "bad"\n[[node]]\nname = "battery"\ntype = "no-such-board"\n')
    out = subprocess.run([AXEBOT, "up", "--network", str(bad), "--inline", "--duration", "1", "--run-dir",
                          str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "unknown node type 'no-such-board'" in out.stderr
    assert not (tmp_path / "run" / "can.log").exists()
    missing = subprocess.run([AXEBOT, "up", "--network", "nowhere", "--inline", "--duration", "1"],
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "network 'nowhere' not found: give a description file" in missing.stderr


def test_the_axebot_is_one_description_and_its_roles_come_from_it():
    net = networks.resolve("axebot")
    assert net.roles(2) == ("plant", "psoc", "mbed", "netpc", "psoc2", "mbed2", "netpc2")
    assert net.passive == "plant" and net.readers() == ("psoc",) and net.input_nodes() == ("netpc",)
    assert net.split("mbed2") == ("mbed", 2) and net.split("plant") == ("plant", 0)
    assert [b.name for b in net.can] == ["can"] and net.can[0].settings == {"bitrate": 1_000_000}


def test_a_scenario_table_no_node_reads_is_refused_unless_the_description_names_it():
    no_mbed = {"node": [*description()["node"][:2], {"name": "gateway", "type": "axebot-netpc"}]}
    tables = parse(description(**no_mbed)).scenario_sections()
    assert "mbed" not in tables and {"can", "plant", "psoc"} <= set(tables)
    assert parse(description(**no_mbed, unread_sections=["mbed"])).scenario_sections() == (*tables, "mbed")


def test_an_include_adds_a_board_to_a_bus_and_settings_to_a_node(tmp_path):
    (tmp_path / "more.toml").write_text('include = "axebot"\nname = "more"\n[[node]]\nname = "imu"\n'
                                        'type = "axebot-mbed"\n[[can]]\nname = "can"\nmembers = ["imu"]\n'
                                        '[[node]]\nname = "psoc"\nsettings = {can_acceptance = "dbc"}\n')
    net = networks.resolve(tmp_path / "more.toml")
    assert net.can[0].members == ("mbed", "psoc", "imu")
    assert net.node("psoc").settings == {"can_acceptance": "dbc"} and net.node("psoc").type_name == "axebot-psoc"
    (tmp_path / "retype.toml").write_text('include = "axebot"\nname = "x"\n[[node]]\nname = "psoc"\ntype = "axebot-mbed"\n')
    with pytest.raises(ConfigError, match="a second entry may give only its settings"):
        networks.resolve(tmp_path / "retype.toml")


AXEBOT_WORDS = re.compile(r"\b(psoc|mbed|netpc|plant|sensors|gp2d02|cmps03|wheels?|NetPC|GP2D02|PsocNode|MbedGateway)\b")


def test_the_backplane_names_no_node_message_kind_or_wheel_of_any_robot():
    """network/ knows nodes only from the description (what a CAN controller's chip does, as
    in network/can/controller.py's datasheet citation, is not a node of the robot)."""
    found = []
    for path in sorted((REPO / "network").rglob("*")):
        if path.suffix not in (".py", ".toml", ".dbc", ".json"):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if AXEBOT_WORDS.search(line):
                found.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert found == []


IMPORTS_TESTS = re.compile(r"^\s*(from tests[.\s]|import tests\b)")


def test_the_benchmarks_and_the_harness_do_not_import_the_test_suite():
    """What benchmarks and tests share lives in harness/: a benchmark runs without the suite."""
    found = [f"{path.relative_to(REPO)}:{number}: {line.strip()}"
             for folder in ("benchmarks", "harness") for path in sorted((REPO / folder).glob("*.py"))
             for number, line in enumerate(path.read_text().splitlines(), 1) if IMPORTS_TESTS.match(line)]
    assert found == []
