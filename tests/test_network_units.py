"""The hub's pieces alone: window encoding, Ethernet timing, schema, scenarios, goals."""

import math

import pytest

from network import scenario
from network.errors import ConfigError, UserError
from nodes.contract import ethernet as schema
from network.ethernet.link import FRAME_OVERHEAD_BYTES, EthernetConfig, EthernetLink
from network.window import CAN, ETH, Done, Envelope, Grant, decode_done, decode_grant, encode_done, encode_grant
from nodes.netpc.goals import validate_goal


def test_window_messages_round_trip_bytes_and_ints():
    grant = Grant(7, 1_000_000, 2_000_000, [Envelope(1_500_000, CAN, [0x100, False, False, 2, b"\x01\x02"])])
    assert decode_grant(encode_grant(grant)) == grant
    done = Done(7, "mbed", [Envelope(1_000_001, ETH, ["mbed", "netpc", b"x"])])
    assert decode_done(encode_done(done)) == done


def test_ethernet_arrival_is_serialisation_plus_latency_and_queues_per_direction():
    link = EthernetLink(EthernetConfig(latency_ns=200_000, bandwidth_bps=100_000_000), seed=1)
    wire_ns = (100 + FRAME_OVERHEAD_BYTES) * 8 * 10   # 10 ns per bit at 100 Mbit/s
    first = link.transmit(0, "netpc", "mbed", 100)
    assert first == wire_ns + 200_000
    assert link.transmit(0, "netpc", "mbed", 100) == 2 * wire_ns + 200_000   # waits for the wire
    assert link.transmit(0, "mbed", "netpc", 100) == wire_ns + 200_000       # other direction is free
    assert link.frame_count(3000) == 3


def test_ethernet_loss_is_seeded():
    a = EthernetLink(EthernetConfig(loss_rate=0.5), seed=3)
    b = EthernetLink(EthernetConfig(loss_rate=0.5), seed=3)
    ra = [a.transmit(i * 10**6, "netpc", "mbed", 10) for i in range(50)]
    assert ra == [b.transmit(i * 10**6, "netpc", "mbed", 10) for i in range(50)]
    assert 0 < a.lost < 50


def test_ethernet_config_refuses_unknown_keys():
    with pytest.raises(ConfigError, match="latency_ms.*did you mean 'latency_us'"):
        EthernetConfig.from_scenario({"latency_ms": 1})


@pytest.mark.parametrize("bad", [
    b"\xc1garbage", b"\x90",
    schema.encode("goal", x_m=1.0, y_m=2.0, theta_rad=3.0, seq=1)[:-1],
])
def test_schema_rejects_malformed_messages(bad):
    with pytest.raises(schema.SchemaError):
        schema.decode(bad)


def test_schema_checks_fields_types_and_finiteness():
    assert schema.decode(schema.encode("stop", seq=3))["seq"] == 3
    with pytest.raises(schema.SchemaError, match="fields"):
        schema.encode("goal", x_m=1.0, y_m=2.0, seq=1)
    with pytest.raises(schema.SchemaError, match="not finite"):
        schema.encode("goal", x_m=math.nan, y_m=2.0, theta_rad=0.0, seq=1)


@pytest.mark.parametrize("goal, message", [
    ((math.nan, 0, 0), "x=nan: coordinates must be finite numbers in m"),
    ((0, math.inf, 0), "y=inf: coordinates must be finite"),
    ((40.0, 0, 0), "x=40 m: outside what the CAN GoalPose frame carries"),
    ((0, 0, -33.0), "theta=-33 rad: outside"),
])
def test_goal_validation_names_the_bad_coordinate(goal, message):
    with pytest.raises(UserError, match=message.replace("(", r"\(")):
        validate_goal(*goal)


def test_goal_at_the_encoding_limit_is_accepted():
    assert validate_goal(32.767, -32.768, 4) == (32.767, -32.768, 4.0)


def test_scenario_includes_merge_and_unknown_keys_are_named(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[can]\nbitrate = 500000\n[plant.body]\nmass = {value = 2.0, unit = "kg"}\n')
    top = tmp_path / "top.toml"
    top.write_text('include = ["base.toml"]\n[plant.body]\nmass = {value = 3.0, unit = "kg"}\n')
    data = scenario.load(top)
    assert data["can"]["bitrate"] == 500000
    assert scenario.value_of(data["plant"]["body"]["mass"]) == 3.0
    with pytest.raises(ConfigError, match=r"can\.bitrat: unknown key \(did you mean 'bitrate'\?\)"):
        scenario.check_keys({"bitrat": 1}, ["bitrate"], "can")


def test_missing_scenario_lists_the_built_in_ones():
    with pytest.raises(ConfigError, match="point"):
        scenario.load("no-such-scenario")


def test_a_users_scenario_can_include_a_built_in_one_by_name(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('include = ["point.toml"]\n[run]\nseed = 7\n')
    data = scenario.load(mine)
    assert data["run"]["seed"] == 7 and data["mission"][0]["goal"] == [2.0, 3.0, 4.0]
    assert "psoc" in data and "plant" in data


def test_included_mission_steps_are_extended_in_include_order(tmp_path):
    (tmp_path / "a.toml").write_text('[[mission]]\nat_s = 0.5\nstop = true\n')
    mine = tmp_path / "mine.toml"
    mine.write_text('include = ["point.toml", "a.toml"]\n[[mission]]\nat_s = 0.2\ngoal = [1.0, 1.0, 0.0]\n')
    steps = scenario.load(mine)["mission"]
    assert steps == [{"at_s": 0.1, "goal": [2.0, 3.0, 4.0]}, {"at_s": 0.5, "stop": True},
                     {"at_s": 0.2, "goal": [1.0, 1.0, 0.0]}]
    from nodes.netpc.agent import parse_mission
    assert [kind for _, kind, _ in parse_mission({"mission": steps})] == ["goal", "goal", "stop"]   # by at_s


def test_replace_mission_drops_the_included_steps_and_is_not_left_in_the_scenario(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('include = ["point.toml"]\nreplace_mission = true\n[[mission]]\nat_s = 0.2\n'
                    'goal = [1.0, 1.0, 0.0]\n')
    data = scenario.load(mine)
    assert data["mission"] == [{"at_s": 0.2, "goal": [1.0, 1.0, 0.0]}] and "replace_mission" not in data
    (tmp_path / "none.toml").write_text('include = ["point.toml"]\nreplace_mission = true\n')
    assert "mission" not in scenario.load(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text('include = ["point.toml"]\nreplace_mission = "yes"\n')
    with pytest.raises(ConfigError, match="replace_mission = 'yes': give true"):
        scenario.load(tmp_path / "bad.toml")


def test_a_description_belongs_to_its_own_file(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('include = ["point.toml"]\n')
    assert "description" not in scenario.load(mine)
    assert "point stabilisation" in scenario.load("point")["description"]



def test_a_flood_of_malformed_messages_costs_a_few_log_lines_and_keeps_its_exact_count(caplog):
    from network.malformed import LOG_FIRST, MalformedCount
    counter = MalformedCount("gateway")
    with caplog.at_level("WARNING", logger="network.malformed"):
        for t in range(1000):
            counter.drop("can_frame", t, "0x340: unknown identifier")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == LOG_FIRST + 2                        # the first ten, then at 100 and 1000
    assert lines[-1].startswith("gateway t=999 ns: 1000 malformed can_frame dropped so far")
    assert counter.status()["by_kind"] == {"can_frame": 1000}


def test_a_rate_gate_lets_a_burst_through_then_its_rate_in_virtual_time():
    from network.rate import RateGate
    gate = RateGate(rate_per_s=20, burst=16)
    assert sum(gate.admit("netpc", 0) for _ in range(100)) == 16
    assert sum(gate.admit("netpc", 500_000_000) for _ in range(100)) == 10        # 0.5 s at 20/s
    assert sum(gate.admit("netpc2", 500_000_000) for _ in range(100)) == 16       # each key its own
    assert gate.available("netpc", 10_000_000_000) == 16                          # never above the burst
