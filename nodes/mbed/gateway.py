"""The mbed LPC1768: the gateway between the NetPC's Ethernet and the PSoC's CAN.

Ethernet goals become DBC frames on the CAN bus; PSoC frames become telemetry
messages for the NetPC. Every 100 ms (the DBC cycle time) it sends its
heartbeat on both sides, which is what keeps the PSoC's CAN watchdog quiet.
What does not decode on either side is counted and dropped.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import can

from nodes.contract import can_frames as codec
from network.can.node_bus import WindowCanBus
from nodes.contract import ethernet as schema
from network.participant import Participant
from network.scenario import check_keys, require_number, section
from network.window import CAN, ETH, NEVER_NS, Envelope, Step

MBED_KEYS = ("gateway_latency_us", "heartbeat_ms")

# CAN frame name -> (Ethernet type, converter of the decoded signals)
_UPLINK = {
    "OdometryPose": ("odometry", lambda s, t: {"x_m": s["x"], "y_m": s["y"], "theta_rad": s["theta"],
                                              "seq": int(s["seq"]), "t_can_ns": t}),
    "WheelSpeeds": ("wheel_speeds", lambda s, t: {"wheel_radps": [s["wheel1"], s["wheel2"], s["wheel3"]],
                                                  "t_can_ns": t}),
    "PsocStatus": ("psoc_status", lambda s, t: {"signals": {k: float(v) for k, v in s.items()},
                                                "t_can_ns": t}),
    "Ranges": ("ranges", lambda s, t: {"raw": [int(s[f"range{i}"]) for i in range(1, 9)], "t_can_ns": t}),
    "CompassAccel": ("compass_accel", lambda s, t: {"bearing_deg": s["bearing"],
                                                    "accel_g": [s["accel_x"], s["accel_y"]],
                                                    "compass_ok": int(s["compass_ok"]), "t_can_ns": t}),
    "TaskStats": ("task_stats", lambda s, t: {"task": int(s["task"]), "releases": int(s["releases"]),
                                              "max_response_us": s["max_response"],
                                              "deadline_misses": int(s["deadline_misses"]),
                                              "lost_releases": int(s["lost_releases"]), "t_can_ns": t}),
}

# Ethernet type -> (CAN frame name, converter of the message fields)
_DOWNLINK = {
    "goal": ("GoalPose", lambda m: {"x": m["x_m"], "y": m["y_m"], "theta": m["theta_rad"]}),
    "stop": ("Stop", lambda m: {"reason": 1}),
    "trajectory": ("TrajectoryCircle", lambda m: {"radius": m["radius_m"], "omega": m["omega_radps"],
                                                  "theta": m["theta_rad"]}),
    "gains": ("SetGains", lambda m: {"kp": m["kp"], "ki": m["ki"], "wheel_kp": m["wheel_kp"],
                                     "wheel_ki": m["wheel_ki"]}),
}


class MbedGateway(Participant):
    """Node type ``axebot-mbed``: the mbed LPC1768, the Ethernet ⇄ CAN gateway."""

    role = "mbed"
    scenario_sections = ("mbed",)

    def __init__(self, scenario: dict[str, Any], run_dir: Path) -> None:
        cfg = section(scenario, "mbed")
        check_keys(cfg, MBED_KEYS, "mbed")
        self.latency_ns = int(require_number(cfg.get("gateway_latency_us", 20), "mbed.gateway_latency_us",
                                             minimum=0) * 1000)
        self.heartbeat_ns = int(require_number(cfg.get("heartbeat_ms", 100), "mbed.heartbeat_ms",
                                               minimum=1) * 1_000_000)
        self.now_ns = 0
        # a frame reaches the CAN controller after the gateway's processing time
        self.bus = WindowCanBus("can0", clock=lambda: self.now_ns + self.latency_ns)
        self._next_heartbeat_ns = 0
        self._eth_out: list[Envelope] = []
        self._inbox: deque[Envelope] = deque()     # delivered, not reached yet
        self.counter = 0
        self.bridged = 0
        self.can_rejected = 0
        self.eth_rejected = 0
        self.accept = codec.acceptance(scenario, "PSOC", "mbed")
        self.can_filtered = 0

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        """Deliveries and heartbeats in time order (the heartbeat first at a tie); the
        window ends after the instant of the first frame or message sent."""
        self._inbox.extend(inbox)
        stop = t_end_ns
        while True:
            t_message = self._inbox[0].t_ns if self._inbox else NEVER_NS
            t_ns = min(self._next_heartbeat_ns, t_message)
            if t_ns >= stop:
                break
            self.now_ns = t_ns
            if self._next_heartbeat_ns <= t_message:
                self._next_heartbeat_ns += self.heartbeat_ns
                self._heartbeat()
            else:
                env = self._inbox.popleft()
                if env.kind == CAN:
                    self.bus.deliver(t_ns, env.payload)
                    self._from_can(self.bus.recv(timeout=0))
                elif env.kind == ETH:
                    self._from_ethernet(env.payload[2])
            if self._eth_out or self.bus.has_outbox():
                stop = min(stop, t_ns + 1)
        out, self._eth_out = self._eth_out, []
        # every send is stamped after the gateway's processing time: the earliest next one
        return Step(out + self.bus.take_outbox(), stop, min(self._next_heartbeat_ns, t_message) + self.latency_ns)

    def _send_eth(self, data: bytes) -> None:
        self._eth_out.append(Envelope(self.now_ns + self.latency_ns, ETH, ["mbed", "netpc", data]))

    def _heartbeat(self) -> None:
        self.counter = (self.counter + 1) % 256
        self.bus.send(codec.encode("MbedHeartbeat", {"counter": self.counter, "ethernet_ok": 1}))
        self._send_eth(schema.encode("mbed_heartbeat", counter=self.counter, can_frames_bridged=self.bridged,
                                     can_frames_rejected=self.can_rejected, eth_rejected=self.eth_rejected))

    def _from_ethernet(self, data: bytes) -> None:
        try:
            msg = schema.decode(data)
        except schema.SchemaError as err:
            self.eth_rejected += 1
            self.malformed.drop("ethernet", self.now_ns, f"Ethernet message: {err}")
            return
        if msg["type"] not in _DOWNLINK:
            self.eth_rejected += 1
            self.malformed.drop("ethernet", self.now_ns, f"{msg['type']} is not a command the gateway bridges")
            return
        name, convert = _DOWNLINK[msg["type"]]
        try:
            frame = codec.encode(name, convert(msg))
        except ValueError as err:      # outside what the frame carries
            self.eth_rejected += 1
            self.malformed.drop("ethernet", self.now_ns, f"{msg['type']} does not fit {name}: {err}")
            return
        self.bus.send(frame)
        self.bridged += 1

    def _from_can(self, frame: can.Message) -> None:
        if self.accept is not None and frame.arbitration_id not in self.accept:
            self.can_filtered += 1            # the LPC17xx acceptance filter (UM10360 §16.8) drops it
            return
        try:
            name, signals = codec.decode(frame)
        except codec.FrameError as err:
            self.can_rejected += 1
            self.malformed.drop("can_frame", self.now_ns, str(err))
            return
        if name in _UPLINK:
            msg_type, convert = _UPLINK[name]
            self._send_eth(schema.encode(msg_type, **convert(signals, self.now_ns)))
            self.bridged += 1

    def close(self) -> None:
        self.bus.shutdown()

    def status(self) -> dict[str, Any]:
        return {"heartbeat": self.counter, "can_frames_bridged": self.bridged,
                "can_frames_rejected": self.can_rejected, "can_frames_filtered": self.can_filtered,
                "eth_rejected": self.eth_rejected}
