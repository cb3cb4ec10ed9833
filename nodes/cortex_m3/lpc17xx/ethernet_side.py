"""Where the cortex-m3 node's Ethernet MAC sits on the network: its own and its link
peer's MAC, IPv4 address and UDP port (the frames' names for the two ends), and the link
member its messages go to (the network's name for the peer)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from network import fleet, topology
from network.errors import ConfigError
from network.scenario import check_keys, require_number
from nodes.cortex_m3.lpc17xx.emac import Station, parse_ipv4, parse_mac

KEYS = ("peer", "mac", "ip", "peer_mac", "peer_ip", "port")
DEFAULTS = {"mac": "02:00:00:00:00:02", "ip": "192.168.0.2", "peer_mac": "02:00:00:00:00:01",
            "peer_ip": "192.168.0.1", "port": 5000}


class EthernetSide:
    def __init__(self, settings: Any, scenario: dict[str, Any], run_dir: Path | None) -> None:
        if not isinstance(settings, dict):
            raise ConfigError("settings.ethernet: a table of peer, mac, ip, peer_mac, peer_ip, port")
        check_keys(settings, KEYS, "settings.ethernet")
        values = {**DEFAULTS, **settings}
        port = int(require_number(values["port"], "settings.ethernet.port", minimum=1, maximum=65535, integer=True))
        macs = {key: parse_mac(values[key]) for key in ("mac", "peer_mac")}
        ips = {key: parse_ipv4(values[key]) for key in ("ip", "peer_ip")}
        for key, value in {**macs, **ips}.items():
            if value is None:
                kind = "a MAC address like 02:00:00:00:00:02" if "mac" in key else "an IPv4 address like 192.168.0.2"
                raise ConfigError(f"settings.ethernet.{key} = {values[key]!r}: {kind}")
        peer = values.get("peer")
        if peer is not None and not isinstance(peer, str):
            raise ConfigError(f"settings.ethernet.peer = {peer!r}: the name of a node on the node's link")
        self.station = Station(macs["mac"], ips["ip"], port)
        self.peer = Station(macs["peer_mac"], ips["peer_ip"], port)
        self._peer_name = peer
        self._network_dir = fleet.run_root(run_dir, scenario) if run_dir is not None else None
        self._resolved = peer is not None
        self.unrouted = 0                     # datagrams sent with no link peer to take them

    @staticmethod
    def own_name(role: str) -> str:
        """The node's name within its robot (robot K's roles end in K; names never in a digit)."""
        return role.rstrip("0123456789")

    def peer_name(self, role: str) -> str | None:
        """The link member the node's datagrams go to: the setting, else the one other member
        of the first link of the run's network description that lists the node."""
        if not self._resolved:
            self._resolved = True
            self._peer_name = self._from_description(self.own_name(role))
        return self._peer_name

    def _from_description(self, name: str) -> str | None:
        if self._network_dir is None or not (self._network_dir / topology.NETWORK_FILE).is_file():
            return None
        links = [link for link in topology.read(self._network_dir).ethernet if name in link.members]
        others = [m for m in links[0].members if m != name] if links else []
        return others[0] if len(others) == 1 else None

    def status(self) -> dict:
        return {"emac_peer": self._peer_name, "emac_unrouted": self.unrouted} if self._resolved or self.unrouted \
            else {}
