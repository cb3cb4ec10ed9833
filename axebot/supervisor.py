"""The processes of a distributed run: the hub and every node, each its own ``python -m``
process in its own session (so a Ctrl-C in the terminal reaches only the launcher, which
then stops the others in order), with stdout and stderr in ``<run-dir>/logs/<role>.log``.

Readiness is the liveliness token each process declares once it can take part; a node
that exits mid-run is a hardware fault the hub handles, and every process is ended by pid.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from axebot import networks
from axebot.run_setup import announced_name
from network import access, fleet, keys, runs, zenoh_config
from network.topology import Topology
from network.liveliness import AliveRoles
from network.conductor import run_settings
from network import run_files

HUB_MODULE = "network.hub"
NODE_MODULE = "network.node_process"
READY_TIMEOUT_S = 60.0
STOP_GRACE_S = 2.5
ORDERLY_STOP_S = 2.0
LOG_TAIL_LINES = 15


def end_by_pid(procs: Any, grace_s: float) -> None:
    """SIGTERM to each process still running, SIGKILL to any still there ``grace_s`` later."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Processes:
    """The processes of a distributed run (the hub and every node), started, supervised
    and stopped by pid."""

    def __init__(self, run_dir: Path, run_id: str, scenario: dict[str, Any],
                 speed: float | None, duration: float | None, vcan: str | None = None,
                 hold: bool = False, listen: list[str] | None = None, topology: Topology | None = None) -> None:
        self.topology = topology or networks.of_scenario(scenario)
        self.run_dir = run_dir
        self.listen = list(listen or [])
        self.vcan = vcan
        self.hold = hold
        self.run_id = run_id
        self.scenario = scenario
        self.speed = speed
        self.duration = duration
        self.prefix = keys.prefix(run_id)
        self.router = f"tcp/127.0.0.1:{free_loopback_port()}"
        self.socketcand = {"host": "127.0.0.1", "port": free_loopback_port(), "channel": "can0"}
        self.procs: dict[str, subprocess.Popen] = {}
        self.nodes = self.topology.roles(fleet.robot_count(scenario))   # the hub's participants
        self.lost: set[str] = set()           # nodes that died while the run went on
        self._signal: int | None = None
        self._wake = threading.Event()
        self.view: str | None = None          # --view: the web view's [HOST:]PORT ("" for a free port)
        self._summary_due: tuple[Any, bool] | None = None   # a run that ended whole: summarised at the very end
        self.can_write = False                # --can-write: tools with the run's token may send frames
        self.ros2 = False                     # --ros2: the ROS 2 bridge attached while the run is live

    # --- processes -------------------------------------------------------------
    def _command(self, role: str) -> list[str]:
        name, robot = self.topology.split(role)
        cmd = [sys.executable, "-m", HUB_MODULE if role == "hub" else NODE_MODULE, "--role", name,
               "--run-dir", str(self.run_dir), "--router", self.router, "--key-prefix", self.prefix]
        if robot > 1:
            cmd += ["--robot", str(robot)]
        if role == "hub":
            cmd += ["--attach-timeout", repr(self.ready_timeout_s()),
                    "--speed", "max" if self.speed is None else repr(self.speed),
                    "--socketcand-port", str(self.socketcand["port"])]
            if self.duration is not None:
                cmd += ["--duration", repr(float(self.duration))]
            if self.vcan is not None:
                cmd += ["--vcan", self.vcan]
            if self.hold:
                cmd += ["--hold"]
            if self.can_write:
                cmd += ["--can-write"]
            for endpoint in self.listen:
                cmd += ["--listen", endpoint]
        return cmd

    def ready_timeout_s(self) -> float:
        """How long the nodes may take to start: a fleet's 3N + 1 processes start at once and
        share the machine's cores, so the time grows with them (one robot: READY_TIMEOUT_S)."""
        return READY_TIMEOUT_S * max(1.0, len(self.nodes) / len(self.topology.roles(1)))

    def _spawn(self, role: str) -> None:
        log = open(self.run_dir / "logs" / f"{role}.log", "ab")
        self.procs[role] = subprocess.Popen(self._command(role), stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()

    def _dead(self) -> list[str]:
        return [role for role, proc in self.procs.items() if proc.poll() is not None]

    def stop_all(self) -> None:
        """Stop every process we started, by pid, within STOP_GRACE_S + ORDERLY_STOP_S.

        First the hub alone: it ends the run at a window boundary and tells each node to
        close its files, so every file of the run ends at the same virtual instant. Then
        SIGTERM to whatever is left, then SIGKILL.
        """
        hub = self.procs.get("hub")
        if hub is not None and hub.poll() is None:
            hub.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + ORDERLY_STOP_S
            while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
                time.sleep(0.02)
        end_by_pid(self.procs.values(), STOP_GRACE_S)

    def log_tail(self, role: str) -> str:
        path = self.run_dir / "logs" / f"{role}.log"
        try:
            lines = path.read_text(errors="replace").splitlines()
        except FileNotFoundError:
            return "(no log)"
        return "\n".join("    " + line for line in lines[-LOG_TAIL_LINES:])

    # --- lifecycle -------------------------------------------------------------
    def run(self, json_summary: bool = False) -> int:
        previous = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            code = self._run(json_summary)
        finally:
            self.stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        # the recording, the summary and its plots once every process has ended and the live
        # views have closed their ports: a long plot holds nothing open
        if self._summary_due is not None:
            self._summary(*self._summary_due)
        return code

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._signal = signum
        self._wake.set()

    def start(self, say: Any) -> "_Watcher | int":
        """Every process started and ready: the liveliness watcher, or the exit code of why not."""
        runs.write_run(self.run_dir, {"run_id": self.run_id, "state": "starting", "launcher_pid": os.getpid(),
                                      "router": self.router, "listen": self.listen, "key_prefix": self.prefix,
                                      "scenario": self.scenario.get("name"), "speed": self.speed or "max",
                                      "duration_s": self.duration, "socketcand": self.socketcand, "uart_pty": None,
                                      "robots": fleet.robot_count(self.scenario), "network": self.topology.name})
        self._spawn("hub")
        if not self._wait_listening():
            if self._signal is not None:
                return self._stopped(say)
            return self._fail("hub", "did not open its Zenoh router", say)
        try:
            watcher = _Watcher(self.router, self.prefix, access.credential(self.run_dir, access.TOOLS))
        except zenoh.ZError as err:
            return self._fail("hub", f"cannot be reached at {self.router} ({err})", say)
        for role in self.nodes:
            self._spawn(role)
        failed = self._wait_ready(watcher)
        if self._signal is not None or failed:
            watcher.__exit__()
            return self._stopped(say) if self._signal is not None else self._fail(failed, "did not become ready", say)
        pty_file = self.run_dir / "uart_pty"
        runs.update_run(self.run_dir, state="running", pids={role: proc.pid for role, proc in self.procs.items()},
                        uart_pty=pty_file.read_text().strip() if pty_file.exists() else None)
        return watcher

    def _run(self, json_summary: bool) -> int:
        say = (lambda *a: print(*a, file=sys.stderr)) if json_summary else print
        watcher = self.start(say)
        if isinstance(watcher, int):
            return watcher
        with watcher:
            info = runs.read_run(self.run_dir).data
            say(f"axebot: run {self.run_id} up ({announced_name(self.scenario, self.topology)}, "
                f"speed {'max' if self.speed is None else self.speed}"
                f"{'' if self.duration is None else f', {self.duration:.3f} s virtual'})")
            say(f"  run directory  {self.run_dir}")
            robots = fleet.robot_count(self.scenario)
            if robots > 1:
                names = self.topology.robot_nodes
                say(f"  fleet          {robots} robots: robot K's nodes are {', '.join(n + 'K' for n in names)} "
                    f"(robot 1: {', '.join(names)}), its files in robotK/; axebot goal/status --robot K")
            say(f"  logs           {self.run_dir / 'logs'}/<role>.log")
            if info.get("socketcand"):
                sc = info["socketcand"]
                say(f"  CAN tools      python -m can.viewer -i axebot   (socketcand {sc['host']}:{sc['port']}, "
                    f"{'writable with credentials/can_token' if self.can_write else 'read-only'})")
            for endpoint in self.listen:
                say(f"  other hosts    --router {endpoint}   (with a copy of the run directory: docs/deploy.md)")
            if info.get("uart_pty"):
                say(f"  PSoC UART      python -m serial.tools.miniterm {info['uart_pty']} 115200")
            if self.duration is None:
                say("  stop with Ctrl-C")
            watcher.on_gone = lambda role: self._wake.set()     # a token gone wakes the supervisor at once
            from axebot.watch import watching
            from axebot.ros2_bridge import started
            with watching(self.run_dir, self.scenario, self.duration, self.view, say, json_summary), \
                    (started(self.run_dir, say) if self.ros2 else contextlib.nullcontext()):
                return self._supervise(watcher, say, json_summary)

    def _wait_listening(self) -> bool:
        """Until the hub's router accepts TCP on its loopback port (or the hub died)."""
        port = int(self.router.rsplit(":", 1)[1])
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and self.procs["hub"].poll() is None and self._signal is None:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    return True
            except OSError:
                time.sleep(0.05)
        return False

    def _wait_ready(self, watcher: "_Watcher") -> str | None:
        missing = watcher.wait_for(("hub", *self.nodes), self.ready_timeout_s(),
                                   lambda: bool(self._dead()) or self._signal is not None)
        dead = self._dead()
        if dead:
            return dead[0]
        if self._signal is not None:
            return None
        return missing[0] if missing else None

    def _supervise(self, watcher: "_Watcher", say: Any, json_summary: bool) -> int:
        """A node that exits is a hardware fault the hub handles (the run goes on without
        it), unless the scenario says ``[run] on_node_loss = "stop"``; the run has ended
        normally when the hub has recorded its end (hub_stats.json) and exits 0."""
        stop_on_loss = run_settings(self.scenario)["on_node_loss"] == "stop"
        while True:
            if self._signal is not None:
                return self._stopped(say, json_summary)
            hub = self.procs["hub"]
            if hub.poll() is not None:
                if hub.returncode == 0:
                    return self._finish(say, json_summary)
                return self._fail("hub", f"exited with code {hub.returncode}", say)
            ended = (self.run_dir / run_files.HUB_STATS).exists()
            for role in self._dead():
                if role == "hub" or role in self.lost or ended:
                    continue
                code = self.procs[role].returncode
                if stop_on_loss or role == self.topology.passive:
                    return self._fail(role, f"exited with code {code}" if code else "left the run before it ended",
                                      say)
                self.lost.add(role)
                say(f"axebot: {role} died (exit code {code}); the run goes on without it, as a hardware "
                    "fault of that node (the hub names it in failure.json)")
            self._wake.wait(0.1)
            self._wake.clear()          # a signal is kept in self._signal, seen at the top

    def _stopped(self, say: Any, json_summary: bool = False) -> int:
        self.stop_all()
        runs.update_run(self.run_dir, state="stopped")
        say(f"axebot: stopped by {signal.Signals(self._signal).name}; all processes ended")
        # the hub recorded the end only if it ended the run at one instant and told every
        # node to close its files: then what ran is a whole run, worth its summary and plots
        if (self.run_dir / run_files.HUB_STATS).exists():
            self._summary_due = (say, json_summary)
        return 128 + self._signal

    def _finish(self, say: Any, json_summary: bool) -> int:
        deadline = time.monotonic() + STOP_GRACE_S + 2
        while time.monotonic() < deadline and len(self._dead()) < len(self.procs):
            time.sleep(0.05)
        failed = [r for r in self._dead() if self.procs[r].returncode != 0 and r not in self.lost]
        if failed:
            return self._fail(failed[0], f"exited with code {self.procs[failed[0]].returncode}", say)
        runs.update_run(self.run_dir, state="finished")
        if self.lost:
            lost = (run_files.read_json(self.run_dir, run_files.FAILURE) or {}).get("lost", [])
            said = ", ".join(f"{n['role']} at t={n['t_virtual_s']:.3f} s" for n in lost) or ", ".join(sorted(self.lost))
            say(f"axebot: the run went on without {said} (lost nodes, see failure.json)")
        self._summary_due = (say, json_summary)
        return 0

    def _summary(self, say: Any, json_summary: bool) -> None:
        from axebot.plot_cli import summary_then_plots
        from axebot.recording_job import RecordingJob
        summary_then_plots(self.run_dir, say, json_summary, recording=RecordingJob(self.run_dir))

    def _fail(self, role: str, why: str, say: Any) -> int:
        failure = self.run_dir / run_files.FAILURE
        if failure.exists() and role == "hub":
            try:
                detail = json.loads(failure.read_text())
                role, why = detail["role"], detail["reason"]
            except (ValueError, KeyError, TypeError):
                pass                                # the hub's own exit code and log say enough
        elif role == "hub":
            # a hub that died without a word (kill -9): said where a user and the tools look
            from network.hub import write_failure
            write_failure(self.run_dir, role, why, None, run_goes_on=False)
        self.stop_all()
        runs.update_run(self.run_dir, state="failed")
        print(f"axebot: {role} {why}; stopped the others. Last lines of {role}.log:", file=sys.stderr)
        if role in self.procs:
            print(self.log_tail(role), file=sys.stderr)
        return 1


class _Watcher(AliveRoles):
    """The launcher's own Zenoh client, watching the run's liveliness tokens."""

    def __init__(self, router: str, prefix: str, credential: tuple[str, str]) -> None:
        # a client session retries for connect/timeout_ms if the hub is not listening yet
        self.session = zenoh.open(zenoh_config.client_config(router, credential))
        super().__init__(self.session, prefix)

    def __enter__(self) -> "_Watcher":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.session.close()
