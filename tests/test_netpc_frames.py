"""The NetPC's world frame (nodes/netpc/frames.py): goals go to the PSoC in its odometry
frame, odometry comes back in the world frame; trajectories are refused off the origin."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from network.errors import ConfigError
from nodes.contract import ethernet as schema
from network.window import ETH, Envelope
from nodes.netpc.agent import NetpcAgent, parse_mission
from nodes.netpc.frames import OdometryFrame

START = (1.0, 2.0, math.pi / 2)


def agent(tmp_path: Path, mission: list, start=START) -> NetpcAgent:
    scenario = {"mission": mission, "robot": {"index": 2, "count": 2, "start": list(start)},
                "fleet": {"robots": 2, "avoidance": {"enabled": False}}}
    return NetpcAgent(scenario, tmp_path)


def sent(step) -> list[dict]:
    return [schema.decode(env.payload[2]) for env in step.outbox if env.kind == ETH]


def odometry(t_ns: int, x: float, y: float, theta: float) -> Envelope:
    data = schema.encode("odometry", x_m=x, y_m=y, theta_rad=theta, seq=1, t_can_ns=t_ns)
    return Envelope(t_ns, ETH, ["mbed", "netpc", data])


def test_frame_round_trip():
    frame = OdometryFrame(START)
    world = (0.3, -1.2, 0.7)
    assert frame.to_world(frame.to_odometry(world)) == pytest.approx(world)
    assert OdometryFrame().identity and OdometryFrame().to_odometry(world) is world


def test_goals_go_in_the_odometry_frame_and_odometry_comes_back_in_the_world(tmp_path):
    netpc = agent(tmp_path, [{"at_s": 0.0, "goal": [1.0, 3.0, 2.0]}])
    (goal,) = sent(netpc.advance(0, 10, []))
    # 1 m along world +y from the start, which faces world +y: 1 m along odometry +x
    assert (goal["x_m"], goal["y_m"], goal["theta_rad"]) == pytest.approx((1.0, 0.0, 2.0 - math.pi / 2))
    netpc.advance(10, 20_000_000, [odometry(10_000_000, 0.5, 0.0, 0.1)])
    status = netpc.status()
    assert status["goal"] == {"x_m": 1.0, "y_m": 3.0, "theta_rad": 2.0}
    assert status["odometry"] == pytest.approx({"x_m": 1.0, "y_m": 2.5, "theta_rad": 0.1 + math.pi / 2})
    netpc.close()
    row = (tmp_path / "telemetry.csv").read_text().splitlines()[1].split(",")
    assert row[1:4] == ["1.000", "2.500", f"{0.1 + math.pi / 2:.3f}"]


def test_a_live_goal_is_answered_in_the_world_frame(tmp_path):
    netpc = agent(tmp_path, [])
    answer = netpc.external_input(5, {"cmd": "goal", "x_m": 2.0, "y_m": 2.0, "theta_rad": 0.0})
    assert answer == {"cmd": "goal", "goal": [2.0, 2.0, 0.0]}
    assert netpc.last_command["x_m"] == pytest.approx(0.0) and netpc.last_command["y_m"] == pytest.approx(-1.0)


def test_at_the_origin_the_goal_is_sent_as_given(tmp_path):
    netpc = agent(tmp_path, [{"at_s": 0.0, "goal": [0.1, 0.2, 0.3]}], start=(0.0, 0.0, 0.0))
    (goal,) = sent(netpc.advance(0, 10, []))
    assert (goal["x_m"], goal["y_m"], goal["theta_rad"]) == (0.1, 0.2, 0.3)


def test_a_trajectory_is_refused_for_a_robot_off_the_origin(tmp_path):
    circle = {"radius_m": 1.0, "omega_radps": 0.2}
    with pytest.raises(ConfigError, match="trajectory circle .* not started at the world origin"):
        agent(tmp_path, [{"at_s": 0.0, "trajectory": circle}])
    netpc = agent(tmp_path, [])
    with pytest.raises(ValueError, match="trajectory circle"):
        netpc.external_input(0, {"cmd": "trajectory", "trajectory": circle})
    assert netpc.advance(0, 10, []).outbox == []
    at_origin = agent(tmp_path, [{"at_s": 0.0, "trajectory": circle}], start=(0.0, 0.0, 0.0))
    assert sent(at_origin.advance(0, 10, []))[0]["type"] == "trajectory"


def test_mission_steps_may_name_their_robot():
    assert parse_mission({"mission": [{"at_s": 1.0, "robot": 2, "stop": True}]}) == [(1_000_000_000, "stop", {})]
    with pytest.raises(ConfigError, match=r"mission\[0\].robot"):
        parse_mission({"mission": [{"robot": "two", "stop": True}]})
