"""The hub's media: every message between participants passes through here.

- CAN (mbed ⇄ psoc): the bit-timed medium of ``network.can.medium``; a frame
  reaches its receivers at its end-of-frame time.
- Ethernet (netpc ⇄ mbed): ``network.ethernet.link``; send time + serialisation
  + latency.
- Wiring (psoc ⇄ plant): pin and sensor signals; they arrive at their send time.

A message is never delivered before the start of the window after the one it was
sent in (the hub only learns of it when that window ends), so delivery can be
late by at most one quantum; docs/design.md quantifies this. Deliveries are kept
in one heap ordered by (time, sequence), so every receiver sees one total order.
"""

from __future__ import annotations

import heapq
from typing import Any, Callable

import can

from network.can.medium import CanMedium
from network.can.node_bus import from_wire, to_wire
from network.ethernet.link import EthernetConfig, EthernetLink
from network.errors import ConfigError
from network.scenario import check_keys, require_number, section
from network.window import CAN, ETH, SIGNAL, Envelope

CAN_NODES = ("mbed", "psoc")
ETHERNET_NODES = ("netpc", "mbed")
WIRING = {"psoc": "plant", "plant": "psoc"}
CAN_KEYS = ("bitrate", "tx_order", "tx_buffers", "faults")
SUPPORTED_BITRATES = (125_000, 250_000, 500_000, 1_000_000)


class Media:
    def __init__(self, scenario: dict[str, Any], seed: int,
                 on_can_frame: Callable[[can.Message, str], None] | None = None) -> None:
        can_cfg = section(scenario, "can")
        check_keys(can_cfg, CAN_KEYS, "can")
        bitrate = require_number(can_cfg.get("bitrate", 1_000_000), "can.bitrate", integer=True)
        if bitrate not in SUPPORTED_BITRATES:
            raise ConfigError(f"can.bitrate: {bitrate} is not one of {SUPPORTED_BITRATES}")
        self.can = CanMedium(bitrate=bitrate, seed=seed, faults=can_cfg.get("faults"))
        tx_order = can_cfg.get("tx_order", {})
        tx_buffers = can_cfg.get("tx_buffers", {})
        for node in CAN_NODES + ("tools",):
            self.can.attach(node, tx_order=tx_order.get(node, "priority"), tx_buffers=tx_buffers.get(node, 3),
                            listen_only=(node == "tools"))
        self.eth = EthernetLink(EthernetConfig.from_scenario(section(scenario, "ethernet")), seed + 1)
        self._on_can_frame = on_can_frame
        self._pending: list[tuple[int, int, str, Envelope]] = []
        self._seq = 0
        self.undeliverable = 0
        # how late the window boundary made deliveries, against their physical time
        self.lateness = {kind: {"count": 0, "total_ns": 0, "max_ns": 0} for kind in (CAN, ETH, SIGNAL)}

    def route(self, src: str, outbox: list[Envelope]) -> None:
        for env in outbox:
            if env.kind == CAN and src in CAN_NODES:
                self.can.submit(src, env.t_ns, from_wire(env.payload, env.t_ns))
            elif env.kind == ETH and src in ETHERNET_NODES:
                self._route_ethernet(src, env)
            elif env.kind == SIGNAL and src in WIRING:
                self._push(env.t_ns, WIRING[src], env)
            else:
                self.undeliverable += 1

    def submit_tool_frames(self, t_ns: int, frames: list[can.Message]) -> None:
        """Frames sent by attached tools (socketcand clients) enter the bus at ``t_ns``."""
        for msg in frames:
            self.can.submit("tools", t_ns, msg)

    def advance(self, t_end_ns: int) -> None:
        """Run the CAN bus to ``t_end_ns`` and queue the frames it completed."""
        for event in self.can.advance(t_end_ns):
            msg = getattr(event, "msg", None)
            if msg is None or not hasattr(event, "receivers"):
                continue
            payload = to_wire(msg)
            for node in event.receivers:
                if node in CAN_NODES:
                    self._push(event.t_ns, node, Envelope(event.t_ns, CAN, payload))
            if self._on_can_frame is not None:
                self._on_can_frame(msg, event.sender)

    def inboxes(self, t_start_ns: int, t_end_ns: int) -> dict[str, list[Envelope]]:
        """Everything due before ``t_end_ns``, stamped no earlier than ``t_start_ns``."""
        boxes: dict[str, list[Envelope]] = {}
        while self._pending and self._pending[0][0] < t_end_ns:
            t_ns, _, dst, env = heapq.heappop(self._pending)
            delivered = max(t_ns, t_start_ns)
            late = self.lateness[env.kind]
            late["count"] += 1
            late["total_ns"] += delivered - t_ns
            late["max_ns"] = max(late["max_ns"], delivered - t_ns)
            boxes.setdefault(dst, []).append(Envelope(delivered, env.kind, env.payload))
        return boxes

    def stats(self) -> dict[str, Any]:
        lateness = {kind: {"deliveries": v["count"], "max_us": v["max_ns"] / 1000,
                           "mean_us": v["total_ns"] / v["count"] / 1000 if v["count"] else 0.0}
                    for kind, v in self.lateness.items()}
        return {"can": self.can.stats(), "ethernet": self.eth.stats(), "undeliverable": self.undeliverable,
                "delivery_lateness": lateness}

    def _route_ethernet(self, src: str, env: Envelope) -> None:
        _, dst, data = env.payload
        if dst not in ETHERNET_NODES or dst == src:
            self.undeliverable += 1
            return
        arrival = self.eth.transmit(env.t_ns, src, dst, len(data))
        if arrival is not None:
            self._push(arrival, dst, env)

    def _push(self, t_ns: int, dst: str, env: Envelope) -> None:
        heapq.heappush(self._pending, (t_ns, self._seq, dst, env))
        self._seq += 1
