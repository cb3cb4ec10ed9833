"""An Ethernet link between two or more nodes, as a timing model.

Each direction is a store-and-forward channel: a message waits until the
previous one has left, is split into frames no larger than the MTU, and each
frame occupies the wire for (payload + overhead) * 8 / bandwidth. It arrives
after the fixed propagation-plus-stack latency. Loss is seeded, per message.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from network.errors import ConfigError
from network.scenario import check_keys, require_number

# preamble+SFD 8, MAC header 14, FCS 4, inter-frame gap 12, IPv4 20, UDP 8 (bytes)
FRAME_OVERHEAD_BYTES = 8 + 14 + 4 + 12 + 20 + 8
ETH_KEYS = ("latency_us", "bandwidth_mbps", "mtu_bytes", "loss_rate")


@dataclass(frozen=True)
class EthernetConfig:
    latency_ns: int = 200_000
    bandwidth_bps: int = 100_000_000
    mtu_bytes: int = 1500
    loss_rate: float = 0.0

    @classmethod
    def from_scenario(cls, table: dict, name: str = "ethernet") -> "EthernetConfig":
        """The link's settings from its scenario table (``[<name>]``)."""
        check_keys(table, ETH_KEYS, name)
        latency = require_number(table.get("latency_us", 200), f"{name}.latency_us", minimum=0)
        bandwidth = require_number(table.get("bandwidth_mbps", 100), f"{name}.bandwidth_mbps", minimum=0.01)
        mtu = require_number(table.get("mtu_bytes", 1500), f"{name}.mtu_bytes", minimum=576, integer=True)
        loss = require_number(table.get("loss_rate", 0.0), f"{name}.loss_rate", minimum=0.0, maximum=1.0)
        return cls(int(latency * 1000), int(bandwidth * 1e6), mtu, float(loss))


class EthernetLink:
    def __init__(self, config: EthernetConfig, seed: int) -> None:
        self.config = config
        # one loss stream per direction: a message's fate does not depend on the other direction's traffic
        self._seed = seed
        self._rngs: dict[tuple[str, str], random.Random] = {}
        self._wire_free_ns: dict[tuple[str, str], int] = {}
        self.sent = 0
        self.lost = 0
        self.bytes = 0

    def frame_count(self, size: int) -> int:
        per_frame = self.config.mtu_bytes - 28   # IPv4 + UDP headers inside the MTU
        return max(1, -(-size // per_frame))

    def min_delay_ns(self) -> int:
        """No message arrives sooner after it is sent: latency + one empty frame on the wire."""
        return self.config.latency_ns + -(-FRAME_OVERHEAD_BYTES * 8 * 1_000_000_000 // self.config.bandwidth_bps)

    def transmit(self, t_ns: int, src: str, dst: str, size: int) -> int | None:
        """Arrival time of a ``size``-byte message sent at ``t_ns``, or None if lost."""
        if size > 65_507:
            raise ConfigError(f"ethernet message of {size} bytes exceeds a UDP datagram")
        frames = self.frame_count(size)
        wire_bytes = size + frames * FRAME_OVERHEAD_BYTES
        start = max(t_ns, self._wire_free_ns.get((src, dst), 0))
        end = start + -(-wire_bytes * 8 * 1_000_000_000 // self.config.bandwidth_bps)
        self._wire_free_ns[(src, dst)] = end
        self.sent += 1
        self.bytes += size
        rng = self._rngs.get((src, dst))
        if rng is None:
            rng = self._rngs[(src, dst)] = random.Random(f"{self._seed}:{src}>{dst}")
        if self.config.loss_rate and rng.random() < self.config.loss_rate:
            self.lost += 1
            return None
        return end + self.config.latency_ns

    def stats(self) -> dict:
        return {"messages": self.sent, "lost": self.lost, "bytes": self.bytes,
                "latency_us": self.config.latency_ns / 1000,
                "bandwidth_mbps": self.config.bandwidth_bps / 1e6}
