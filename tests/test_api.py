"""The Python API: a run driven step by step gives the bytes of a run in one go, its
commands and faults replay exactly, and the distributed Network matches the inline one."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor

import pytest

import axebot
from axebot import Network, Simulation, UserError, load_scenario
from axebot.inline import InlineRun
from harness.live_run import axebot as axebot_cli, pid_alive, port_free

RUN_FILES = ("telemetry.csv", "ground_truth.csv", "can.log", "psoc_trace.msgpack")


def same_files(a, b):
    return {name: (a / name).read_bytes() == (b / name).read_bytes() for name in RUN_FILES}


def short_point(duration_s=3.0):
    return load_scenario("point", run={"duration_s": duration_s})


def test_the_package_exports_a_curated_api_and_imports_it_only_when_used():
    assert set(axebot.__all__) == {"Simulation", "Network", "load_scenario", "builtin_scenarios",
                                   "ConfigError", "UserError"}
    assert "point" in axebot.builtin_scenarios() and "table2" not in axebot.builtin_scenarios()
    with pytest.raises(AttributeError):
        axebot.no_such_name


def test_a_run_in_pieces_writes_the_bytes_of_a_run_in_one_go(tmp_path):
    InlineRun(short_point(), tmp_path / "whole", 3.0).run()
    with Simulation(short_point(), tmp_path / "pieces") as sim:
        assert sim.run(until_s=0.7) == 0.7
        assert sim.run(until_s=0.70001) == pytest.approx(0.70001)
        for _ in range(25):
            assert sim.step()
        assert sim.run(until_s=1.9) == 1.9
        assert sim.run() == 3.0
        assert not sim.step()              # at the end: nothing more runs
    assert same_files(tmp_path / "whole", tmp_path / "pieces") == dict.fromkeys(RUN_FILES, True)


def test_between_runs_every_model_holds_at_the_instant_asked(tmp_path):
    with Simulation(short_point(), tmp_path / "run") as sim:
        sim.run(until_s=1.25)
        firmware = sim.participants["psoc"].firmware
        assert firmware.state.mode == "point"        # the mission's goal (at 0.1 s) arrived
        status = sim.status()
        assert status["t_virtual_s"] == 1.25
        assert set(status["nodes"]) == {"hub", "plant", "psoc", "mbed", "netpc"}
        assert status["goal"] == {"x_m": 2.0, "y_m": 3.0, "theta_rad": 4.0}
        # the plant, passive, holds where the PSoC last read it (the encoders every 10 ms)
        assert 1.25 - 0.0101 <= status["nodes"]["plant"]["t_virtual_s"] <= 1.25
        assert status["ground_truth"]["x_m"] > 0.05


@pytest.mark.slow
def test_commands_and_faults_enter_at_the_held_instant_and_replay_exactly(tmp_path):
    sc = load_scenario("idle", run={"duration_s": 4.0})
    with Simulation(sc, tmp_path / "orig") as sim:
        sim.run(until_s=0.5)
        sim.goal(1.0, -0.5, 0.3)
        sim.run(until_s=1.5)
        sim.trajectory(0.5, 0.2, 1.5708)
        sim.run(until_s=2.5)
        sim.fault("unplug", node="mbed")
        sim.run()
    assert [(r["ok"], r["t_virtual_ns"], r["cmd"]) for r in sim.replies] == [
        (True, 500_000_000, "goal"), (True, 1_500_000_000, "trajectory")]
    logged = [json.loads(line) for line in (tmp_path / "orig" / "inputs.jsonl").read_text().splitlines()]
    assert logged == [
        {"t_ns": 500_000_000, "cmd": "goal", "goal": [1.0, -0.5, 0.3]},
        {"t_ns": 1_500_000_000, "cmd": "trajectory",
         "trajectory": {"radius_m": 0.5, "omega_radps": 0.2, "theta_rad": 1.5708}},
        {"t_ns": 2_500_000_000, "cmd": "fault", "fault": {"kind": "unplug", "node": "mbed"}}]
    out = axebot_cli("replay", str(tmp_path / "orig"), "--inline", "--run-dir", str(tmp_path / "again"))
    assert out.returncode == 0, out.stderr
    assert same_files(tmp_path / "orig", tmp_path / "again") == dict.fromkeys(RUN_FILES, True)
    status = json.loads((tmp_path / "again" / "hub_stats.json").read_text())
    assert status["can"]["nodes"]["mbed"]["plugged"] is False


def test_the_summary_is_in_memory_and_draws_nothing(tmp_path):
    sim = Simulation(short_point(2.0), tmp_path / "run")
    sim.run()
    summary = sim.summary()
    assert summary["goal"] == {"x_m": 2.0, "y_m": 3.0, "theta_rad": 4.0}
    assert summary["t_virtual_s"] == 2.0 and "plots" not in summary
    assert not list((tmp_path / "run").glob("*.png"))
    assert summary["tasks"]["kinematic"]["deadline_misses"] == 0


@pytest.mark.parametrize("call, message", [
    (lambda sim: sim.goal(math.nan, 0, 0), "finite"),
    (lambda sim: sim.goal(1, 2), "missing"),
    (lambda sim: sim.trajectory(100.0, 0.2), "radius_m"),
    (lambda sim: sim.run(until_s=-1), "finite number of virtual seconds"),
    (lambda sim: sim.run(until_s=math.inf), "finite number of virtual seconds"),
    (lambda sim: sim.fault("melt", node="psoc"), "unknown kind"),
    (lambda sim: sim.fault("unplug"), "missing node"),
])
def test_bad_calls_are_refused_at_once_and_the_run_goes_on(tmp_path, call, message):
    with Simulation(short_point(1.0), tmp_path / "run") as sim:
        sim.run(until_s=0.2)
        with pytest.raises((UserError, TypeError), match=message):
            call(sim)
        assert sim.run() == 1.0
        assert sim.replies == []


def test_time_only_moves_forward_and_a_closed_run_says_so(tmp_path):
    sim = Simulation(short_point(1.0), tmp_path / "run")
    sim.run(until_s=0.5)
    with pytest.raises(UserError, match="already reached"):
        sim.run(until_s=0.2)
    sim.close()
    with pytest.raises(UserError, match="closed"):
        sim.run()
    assert json.loads((tmp_path / "run" / "hub_stats.json").read_text())["ended_by"] == "stopped"


@pytest.mark.slow
def test_the_distributed_network_takes_the_same_calls_and_writes_the_same_bytes(tmp_path):
    def drive(sim):
        sim.run(until_s=0.5)
        sim.goal(1.0, -0.5, 0.3)
        sim.run(until_s=1.5)
        sim.fault("unplug", node="mbed")
        sim.run()

    sc = load_scenario("idle", run={"duration_s": 2.5})
    with Simulation(sc, tmp_path / "inline") as sim:
        drive(sim)
    net = Network(sc, tmp_path / "distributed")
    try:
        pids = [proc.pid for proc in net._procs.procs.values()]
        drive(net)
        status_at_end = net.now_s
    finally:
        net.close()
    assert status_at_end == 2.5
    assert same_files(tmp_path / "inline", tmp_path / "distributed") == dict.fromkeys(RUN_FILES, True)
    assert (tmp_path / "inline" / "inputs.jsonl").read_bytes() == (tmp_path / "distributed" / "inputs.jsonl").read_bytes()
    assert not any(pid_alive(pid) for pid in pids)
    router_port = int(json.loads((tmp_path / "distributed" / "run.json").read_text())["router"].rsplit(":", 1)[1])
    assert port_free(router_port)


@pytest.mark.slow
def test_a_held_network_answers_status_at_the_held_instant(tmp_path):
    with Network(load_scenario("point", run={"duration_s": 5.0}), tmp_path / "run") as net:
        assert net.run(until_s=1.0) == 1.0
        status = net.status()
        assert status["t_virtual_s"] == 1.0
        assert status["nodes"]["hub"]["held_at_s"] == 1.0
        assert all(node["alive"] for node in status["nodes"].values())
        assert net.participants["psoc"]["alive"]
        with pytest.raises(UserError, match="a distributed Network"):
            net.step()


@pytest.mark.slow
def test_a_flood_of_status_queries_is_answered_from_one_snapshot_a_round(tmp_path):
    """300 status queries at once, held and running: every one answered, and the hub builds
    at most one snapshot per round for all of them (a flood does not slow virtual time)."""
    from network import keys

    def flood(session, key, n=300):
        handlers = [session.get(key, timeout=60) for _ in range(n)]    # all asked before any is read
        return [json.loads(r.ok.payload.to_bytes()) for h in handlers for r in h if r.ok is not None]

    with Network(load_scenario("point", run={"duration_s": 5.0}), tmp_path / "run") as net:
        net.run(until_s=1.0)
        key = keys.status(net._info.key_prefix, "hub")
        held = net._hub_status()
        answers = flood(net._session, key)
        assert len(answers) == 300 and all(a == answers[0] for a in answers)
        assert answers[0]["status_snapshots"] == held["status_snapshots"]   # no round while held

        with ThreadPoolExecutor(1) as pool:
            running = pool.submit(flood, net._session, key)
            assert net.run(until_s=3.0) == 3.0
            answers = running.result(timeout=120)
        after = net._hub_status()
    assert len(answers) == 300 and all(1.0 <= a["t_virtual_s"] <= 3.0 for a in answers)
    assert after["status_snapshots"] - held["status_snapshots"] <= after["rounds"] - held["rounds"] + 1
