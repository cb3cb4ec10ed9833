"""The ROS 2 bridge with real rclpy nodes, each in a process of its own, all inside a network
namespace the test makes with only ``lo`` up (and deletes, whatever happens): the run, the
bridge and the test's nodes, so no DDS packet can leave this machine."""

from __future__ import annotations

import csv
import json
import os
import secrets
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from axebot import ros2_dds
from harness.netns import unavailable
from harness.live_run import AXEBOT, pid_alive, wait_for

WHY_NOT = unavailable() or ros2_dds.missing()
if WHY_NOT:
    pytest.skip(f"ROS 2 bridge: {WHY_NOT}", allow_module_level=True)

pytestmark = pytest.mark.slow

WALL_BOUND_S = 300
GOAL_TOLERANCE = 0.05          # the paper's: within 5 cm (docs/results.md), and 0.05 rad


class Namespace:
    """A network namespace with only ``lo`` up; every process it started is ended by pid and
    the namespace deleted on ``close``."""

    def __init__(self, directory: Path) -> None:
        self.name = f"axbros{os.getpid() % 100000}{secrets.token_hex(2)}"
        self.dir = directory
        self.env = ros2_dds.environment(directory)
        self.procs: list[subprocess.Popen] = []
        subprocess.run(["ip", "netns", "add", self.name], check=True, capture_output=True, timeout=30)
        try:
            subprocess.run(["ip", "-n", self.name, "link", "set", "lo", "up"], check=True, capture_output=True,
                           timeout=30)
        except BaseException:            # the caller never gets the namespace to close: delete it here
            subprocess.run(["ip", "netns", "del", self.name], capture_output=True, timeout=30)
            raise

    def popen(self, *cmd: str, log: str) -> subprocess.Popen:
        with open(self.dir / log, "ab") as out:
            proc = subprocess.Popen(["ip", "netns", "exec", self.name, *cmd], stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=self.env)
        self.procs.append(proc)
        return proc

    def run(self, *cmd: str, timeout: float = 60) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.name, *cmd], capture_output=True, text=True,
                              timeout=timeout, env=self.env)

    def probe(self, mode: str, out: str, *args: str) -> subprocess.Popen:
        return self.popen(sys.executable, "-m", "tests.ros2_probe", mode, str(self.dir / out), *args, log=f"{out}.log")

    def up(self, run_dir: Path, *args: str) -> subprocess.Popen:
        return self.popen(AXEBOT, "up", "--run-dir", str(run_dir), *args, log="up.log")

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True, timeout=30)


@pytest.fixture
def ns(tmp_path):
    space = Namespace(tmp_path)
    try:
        yield space
    finally:
        run_json = tmp_path / "run" / "run.json"
        space.close()
        # never a node left behind, even if the launcher was killed
        if run_json.exists():
            for pid in json.loads(run_json.read_text()).get("pids", {}).values():
                if pid_alive(pid):
                    os.kill(pid, signal.SIGKILL)
        assert space.name not in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout


def finished(proc: subprocess.Popen, what: str) -> None:
    try:
        proc.wait(timeout=WALL_BOUND_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} did not end within {WALL_BOUND_S} s of wall time")


def stopped(up: subprocess.Popen, run_dir: Path) -> int:
    """Ctrl-C to a run that has no end of its own (so no probe can find it ended before it
    came up, however slow the machine): its end instant, from the hub's statistics."""
    up.send_signal(signal.SIGINT)
    finished(up, "the run")
    assert up.returncode == 128 + signal.SIGINT, (run_dir.parent / "up.log").read_text()
    return round(json.loads((run_dir / "hub_stats.json").read_text())["t_virtual_s"] * 1e9)


def result(ns: Namespace, name: str) -> dict:
    path = ns.dir / name
    assert path.exists(), (ns.dir / f"{name}.log").read_text()
    return json.loads(path.read_text())


def column(path: Path, name: str) -> list[int]:
    with open(path) as src:
        return [int(float(row[name])) for row in csv.DictReader(src)]


def bridge_log(run_dir: Path) -> str:
    path = run_dir / "logs" / "ros2.log"
    return path.read_text() if path.exists() else ""


def goals_logged(run_dir: Path) -> list[dict]:
    path = run_dir / "inputs.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return [json.loads(line) for line in lines if json.loads(line).get("cmd") == "goal"]


def test_a_subscriber_gets_clock_and_odom_stamped_at_the_instants_of_the_runs_files(ns, tmp_path):
    listener = ns.probe("listen", "listen.json", "--seconds", "3")
    run_dir = tmp_path / "run"
    up = ns.up(run_dir, "--scenario", "point", "--speed", "1", "--duration", "8", "--ros2")
    finished(listener, "the listener")
    finished(up, "the run")
    assert up.returncode == 0, (tmp_path / "up.log").read_text()
    got = result(ns, "listen.json")
    assert got["done"], {k: len(v) for k, v in got["stamps"].items()}
    stamps = got["stamps"]
    clock, odom, truth = stamps["/clock"], stamps["/odom"], stamps["/ground_truth"]
    # /clock: every instant of the plant's rows between the first and the last one seen, in order
    rows = column(run_dir / "ground_truth.csv", "t_ns")
    assert clock == sorted(set(clock)) and clock == [t for t in rows if clock[0] <= t <= clock[-1]]
    assert truth == [t for t in rows if truth[0] <= t <= truth[-1]]
    # odom: the instant each odometry frame was on the CAN bus, none lost, none made up
    on_bus = column(run_dir / "telemetry.csv", "t_can_ns")
    assert len(odom) >= 40 and odom == [t for t in on_bus if odom[0] <= t <= odom[-1]]
    assert got["frames"]["/odom"] == ["odom", "base_link"] and got["frames"]["/ground_truth"] == ["map", "base_link"]
    assert stamps["/imu"] and stamps["/joint_states"] and stamps["/range/gp2d02_1"] and stamps["/diagnostics"]
    assert stamps["/arena"] == [1]                         # the arena's one wall polygon, latched
    assert "has ended; the bridge ends" in bridge_log(run_dir)


def test_a_sim_time_node_sends_goal_pose_and_sees_the_robot_reach_it_and_garbage_is_refused(ns, tmp_path):
    run_dir = tmp_path / "run"
    up = ns.up(run_dir, "--scenario", "idle", "--speed", "1", "--ros2")
    # garbage first: a frame the bridge cannot place, a NaN, a heading that is no heading
    for name, args in (("frame", ("--frame", "camera_link")), ("nan", ("--nan",)), ("none", ("--frame", ""))):
        finished(ns.probe("goal", f"bad_{name}.json", "--x", "1", "--no-wait", *args), f"the {name} goal")
    good = ns.probe("goal", "goal.json", "--x", "0.6", "--y", "0.4", "--theta", "0.5",
                    "--tolerance", str(GOAL_TOLERANCE))
    finished(good, "the goal node")
    end_ns = stopped(up, run_dir)
    got = result(ns, "goal.json")
    assert got["reached"], got
    assert 0 < got["sent_ns"] < got["reached_ns"] <= end_ns + 10**6    # sim time: the run's virtual time
    log = bridge_log(run_dir)
    assert log.count("refused") == 3, log
    assert "'camera_link' is not 'map' or 'odom'" in log and "not finite" in log and "frame ''" in log
    # only the good goal went in, through the hub's admission, logged for replay
    logged = goals_logged(run_dir)
    assert len(logged) == 1 and logged[0]["goal"] == pytest.approx([0.6, 0.4, 0.5])
    assert logged[0]["t_ns"] >= got["sent_ns"]
    # and axebot replay gives it back at the same instant: the robot's path again, byte for byte
    replayed = tmp_path / "replayed"
    again = ns.run(AXEBOT, "replay", str(run_dir), "--inline", "--run-dir", str(replayed), timeout=WALL_BOUND_S)
    assert again.returncode == 0, again.stderr
    assert (replayed / "ground_truth.csv").read_bytes() == (run_dir / "ground_truth.csv").read_bytes()


def test_a_fleet_of_two_takes_a_goal_on_robot2s_goal_pose(ns, tmp_path):
    run_dir = tmp_path / "run"
    up = ns.up(run_dir, "--scenario", "idle", "--robots", "2", "--speed", "1", "--ros2")
    good = ns.probe("goal", "goal.json", "--namespace", "/robot2", "--x", "0.6", "--y", "0.6", "--theta", "0",
                    "--tolerance", str(GOAL_TOLERANCE))
    finished(good, "the goal node")
    stopped(up, run_dir)
    got = result(ns, "goal.json")
    assert got["reached"], got
    logged = goals_logged(run_dir)
    assert [g.get("robot") for g in logged] == [2] and logged[0]["goal"] == pytest.approx([0.6, 0.6, 0.0])


def test_the_bridge_killed_and_started_again_goes_on_from_the_runs_present(ns, tmp_path):
    run_dir = tmp_path / "run"
    up = ns.up(run_dir, "--scenario", "point", "--speed", "1")
    assert wait_for(lambda: (run_dir / "run.json").exists()
                    and json.loads((run_dir / "run.json").read_text()).get("state") == "running", WALL_BOUND_S, 0.2)
    first = ns.popen(AXEBOT, "ros2", "--run-dir", str(run_dir), log="bridge1.log")
    finished(ns.probe("listen", "before.json", "--seconds", "1"), "the first listener")
    first.send_signal(signal.SIGKILL)                     # no goodbye: as a crash would
    first.wait()
    second = ns.popen(AXEBOT, "ros2", "--run-dir", str(run_dir), log="bridge2.log")
    finished(ns.probe("listen", "after.json", "--seconds", "1"), "the second listener")
    end_ns = stopped(up, run_dir)
    finished(second, "the second bridge")
    assert second.returncode == 0, (tmp_path / "bridge2.log").read_text()
    before, after = result(ns, "before.json"), result(ns, "after.json")
    assert before["done"] and after["done"]
    # the second bridge starts at the run's present: its clock goes on, never back
    assert after["stamps"]["/clock"][0] > before["stamps"]["/clock"][-1]
    assert after["stamps"]["/odom"] and min(after["stamps"]["/odom"]) > before["stamps"]["/clock"][-1] - 10**8
    # and the run went on whole: no node lost, every file to its end
    assert not (run_dir / "failure.json").exists()
    assert end_ns - 20 * 10**6 <= column(run_dir / "ground_truth.csv", "t_ns")[-1] <= end_ns + 10**6


def test_export_rosbag_writes_a_rosbag2_with_mcap_storage_that_rosbags_own_reader_decodes(ns, tmp_path):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    run_dir = tmp_path / "run"
    made = ns.run(AXEBOT, "up", "--inline", "--scenario", "point", "--duration", "2", "--run-dir", str(run_dir),
                  timeout=WALL_BOUND_S)
    assert made.returncode == 0, made.stderr
    out = ns.run(AXEBOT, "export", "rosbag", str(run_dir), timeout=WALL_BOUND_S)
    assert out.returncode == 0, out.stderr
    bag = run_dir / "rosbag2"
    store = get_typestore(Stores.ROS2_KILTED)
    by_topic: dict[str, list] = {}
    assert yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
        "storage_identifier"] == "mcap"
    with Reader(bag) as reader:
        for connection, t_ns, raw in reader.messages():
            assert connection.ext.serialization_format == "cdr"
            by_topic.setdefault(connection.topic, []).append((t_ns, store.deserialize_cdr(raw, connection.msgtype)))
    odom = by_topic["/odom"]
    assert [t for t, _ in odom] == column(run_dir / "telemetry.csv", "t_can_ns")
    assert all(t == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for t, m in odom)   # bag time = stamp
    assert [t for t, _ in by_topic["/clock"]] == column(run_dir / "ground_truth.csv", "t_ns")
    assert len(by_topic["/tf"]) == len(odom) and by_topic["/tf"][0][1].transforms[0].child_frame_id == "base_link"
    statics = {(tf.header.frame_id, tf.child_frame_id) for tf in by_topic["/tf_static"][0][1].transforms}
    assert statics == {("map", "odom"), *(("base_link", f"gp2d02_{k}") for k in range(1, 9))}
    assert len(by_topic["/range/gp2d02_8"]) > 0 and by_topic["/range/gp2d02_8"][0][1].radiation_type == 1
    # and the MCAP file alone, by the mcap library: every channel CDR with its ros2msg schema
    with open(next(bag.glob("*.mcap")), "rb") as src:
        summary = make_reader(src).get_summary()
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    # bad input: one line each
    again = ns.run(AXEBOT, "export", "rosbag", str(run_dir))
    assert again.returncode == 2 and again.stderr.strip().endswith("give --force to replace it, or another --out")
    nothing = ns.run(AXEBOT, "export", "rosbag", str(tmp_path))
    assert nothing.returncode == 2 and len(nothing.stderr.strip().splitlines()) == 1
