"""The hub's media: every message between participants passes through here.

- CAN (mbed ⇄ psoc): the bit-timed medium of ``network.can.medium``; a frame
  reaches its receivers at its end-of-frame time.
- Ethernet (netpc ⇄ mbed): ``network.ethernet.link``; send time + serialisation
  + latency.
- Wiring (psoc ⇄ plant): pin changes and sensor samples; they arrive at their
  send time.
- Inputs from outside (a CLI goal for the NetPC) at the instant the hub admits them.

A fleet (``network/fleet.py``) has one CAN bus and one Ethernet link per robot; robot
K's nodes reach only their own. The one plant holds every robot: a pin change reaches it
tagged with its robot (``[name, value, K]``), a read asks it with ``["sample", None, K]``
(queued after that instant's pin changes), and its answer ``["sensors", frame, K]`` goes
to robot K's PSoC alone.

Deliveries wait in one queue per receiver, ordered by (time, kind, sequence), so
every receiver sees one total order that does not depend on how the hub cut its
windows. ``min_delay_ns`` and ``next_delivery_ns`` are what the conductor's
lookahead rules are built on (docs/design.md §3). A delivery is *late* if its
receiver had already passed its instant when it was handed over; ``lateness``
measures that for every kind (0 by construction of the protocol, and tested).
"""

from __future__ import annotations

import heapq
from typing import Any, Callable

import can

from network.can.medium import CanMedium
from network.can.node_bus import from_wire, to_wire
from network import fleet
from network.ethernet.link import EthernetConfig, EthernetLink
from network.scenario import check_keys, require_number, section
from network.window import CAN, ETH, INPUT, SIGNAL, Envelope

CAN_NODES = ("mbed", "psoc")           # a robot's nodes on its CAN bus
ETHERNET_NODES = ("netpc", "mbed")      # and on its Ethernet link
PLANT = fleet.PLANT
WIRED = "psoc"                          # the robot's node whose pins the plant drives and reads
ROBOT_SEED_STRIDE = 1000                # robot K's bus and link draw from seed + 1000 (K - 1)
CAN_KEYS = ("bitrate", "tx_order", "tx_buffers", "faults")
_KIND_ORDER = {INPUT: 0, SIGNAL: 1, CAN: 2, ETH: 3}   # ties at one instant, whatever the windows
LATENESS_KINDS = ("can", "ethernet", "actuation", "sensor_sample")


class Media:
    def __init__(self, scenario: dict[str, Any], seed: int,
                 on_can_frame: Callable[[can.Message, str, int], None] | None = None) -> None:
        can_cfg = section(scenario, "can")
        check_keys(can_cfg, CAN_KEYS, "can")
        bitrate = require_number(can_cfg.get("bitrate", 1_000_000), "can.bitrate", integer=True)
        tx_order = can_cfg.get("tx_order", {})
        tx_buffers = can_cfg.get("tx_buffers", {})
        eth_cfg = EthernetConfig.from_scenario(section(scenario, "ethernet"))
        self.robots = fleet.robot_count(scenario)
        self.buses: list[CanMedium] = []
        self.links: list[EthernetLink] = []
        for k in range(self.robots):
            bus = CanMedium(bitrate=bitrate, seed=seed + ROBOT_SEED_STRIDE * k,
                            faults=_faults_of(can_cfg.get("faults"), k + 1))
            for node in CAN_NODES + ("tools",):
                bus.attach(node, tx_order=tx_order.get(node, "priority"), tx_buffers=tx_buffers.get(node, 3),
                           listen_only=(node == "tools"))
            self.buses.append(bus)
            self.links.append(EthernetLink(eth_cfg, seed + ROBOT_SEED_STRIDE * k + 1))
        self.can, self.eth = self.buses[0], self.links[0]      # robot 1's: the one robot's
        # role -> (its name in the robot, robot index): looked up on every routed message
        self._where = {role: fleet.split(role) for role in fleet.nodes(self.robots)}
        self._on_can_frame = on_can_frame
        self._queues: dict[str, list[tuple[int, int, int, Envelope]]] = {}
        self._seq = 0
        self.undeliverable = 0
        self.lost: set[str] = set()
        # how late a delivery reached its receiver, against its physical time
        self.lateness = {name: {"count": 0, "total_ns": 0, "max_ns": 0} for name in LATENESS_KINDS}

    def bus_index(self, role: str) -> int | None:
        """The index of the CAN bus ``role`` is on (robot K's is K - 1), or None."""
        name, robot = self._where.get(role, (role, 0))
        return robot - 1 if name in CAN_NODES and robot else None

    def reads_plant(self, role: str) -> bool:
        """Whether ``role`` is a PSoC, which stops before a read and waits for the plant's sample."""
        return self._where.get(role, (role, 0))[0] == WIRED

    # ------------------------------------------------------------ what comes in
    def route(self, src: str, outbox: list[Envelope]) -> None:
        name, robot = self._where.get(src, (src, 0))
        for env in outbox:
            if env.kind == CAN and name in CAN_NODES and robot:
                self.buses[robot - 1].submit(name, env.t_ns, from_wire(env.payload, env.t_ns))
            elif env.kind == ETH and name in ETHERNET_NODES and robot:
                self._route_ethernet(name, robot, env)
            elif env.kind == SIGNAL and name == WIRED and _pin_change(env.payload):
                self._push(env.t_ns, PLANT, Envelope(env.t_ns, SIGNAL, [env.payload[0], env.payload[1], robot]))
            elif env.kind == SIGNAL and src == PLANT and self._sample_answer(env.payload):
                self._push(env.t_ns, fleet.role(WIRED, env.payload[2]),
                           Envelope(env.t_ns, SIGNAL, ["sensors", env.payload[1]]))
            else:
                self.undeliverable += 1

    def _sample_answer(self, payload: Any) -> bool:
        return (isinstance(payload, (list, tuple)) and len(payload) == 3 and payload[0] == "sensors"
                and isinstance(payload[2], int) and 1 <= payload[2] <= self.robots)

    def request_samples(self, t_ns: int, robots: list[int]) -> None:
        """Reads of these robots' PSoCs at ``t_ns``: after the pin changes of that instant."""
        for robot in robots:
            self._push(t_ns, PLANT, Envelope(t_ns, SIGNAL, ["sample", None, robot]))

    def submit_tool_frames(self, t_ns: int, frames: list[can.Message], robot: int = 1) -> None:
        """Frames sent by attached tools (socketcand clients) enter robot ``robot``'s bus at ``t_ns``."""
        for msg in frames:
            self.buses[robot - 1].submit("tools", t_ns, msg)

    def submit_input(self, t_ns: int, dst: str, request_id: int, request: Any) -> None:
        """An outside request for ``dst``, admitted by the hub at ``t_ns``."""
        self._push(t_ns, dst, Envelope(t_ns, INPUT, [request_id, request]))

    def advance_can(self, t_end_ns: int, bus_index: int = 0) -> None:
        """Run one CAN bus to ``t_end_ns`` and queue the frames it completed."""
        bus = self.buses[bus_index]
        if t_end_ns <= bus.now_ns:
            return
        robot = bus_index + 1
        for event in bus.advance(t_end_ns):
            msg = getattr(event, "msg", None)
            if msg is None or not hasattr(event, "receivers"):
                continue
            payload = to_wire(msg)
            for node in event.receivers:
                if node in CAN_NODES:
                    self._push(event.t_ns, fleet.role(node, robot), Envelope(event.t_ns, CAN, payload))
            if self._on_can_frame is not None:
                self._on_can_frame(msg, event.sender, robot)

    # ---------------------------------------------------- what the conductor asks
    def min_delay_ns(self, src: str, dst: str) -> int | None:
        """The shortest time from a send by ``src`` to its delivery at ``dst``, or None
        if no medium joins them (the plant answers only when asked, see the conductor)."""
        (a, robot), (b, other) = self._where.get(src, (src, 0)), self._where.get(dst, (dst, 0))
        if not robot or robot != other or a == b:
            return None
        if a in CAN_NODES and b in CAN_NODES:
            return self.buses[robot - 1].min_frame_ns
        if a in ETHERNET_NODES and b in ETHERNET_NODES:
            return self.links[robot - 1].min_delay_ns()
        return None

    def next_delivery_ns(self, dst: str) -> int | None:
        """The earliest delivery queued for ``dst`` (a CAN frame still on its way is
        ``can.next_delivery_bound_ns``)."""
        queue = self._queues.get(dst)
        return queue[0][0] if queue else None

    def inbox(self, dst: str, t_start_ns: int, t_end_ns: int) -> list[Envelope]:
        """Everything due for ``dst`` before ``t_end_ns``; ``dst`` is at ``t_start_ns``."""
        queue = self._queues.get(dst)
        box: list[Envelope] = []
        while queue and queue[0][0] < t_end_ns:
            t_ns, _, _, env = heapq.heappop(queue)
            late_ns = max(0, t_start_ns - t_ns)
            kind = self._lateness_kind(env, dst)
            if kind is not None:
                late = self.lateness[kind]
                late["count"] += 1
                late["total_ns"] += late_ns
                late["max_ns"] = max(late["max_ns"], late_ns)
            box.append(Envelope(t_ns + late_ns, env.kind, env.payload))
        return box

    def stats(self) -> dict[str, Any]:
        """Robot 1's bus and link as ``can`` and ``ethernet``; in a fleet, every robot's
        under ``robots`` too."""
        lateness = {kind: {"deliveries": v["count"], "max_ns": v["max_ns"],
                           "mean_ns": round(v["total_ns"] / v["count"]) if v["count"] else 0}
                    for kind, v in self.lateness.items()}
        out = {"can": self.can.stats(), "ethernet": self.eth.stats(), "undeliverable": self.undeliverable,
               "delivery_lateness": lateness}
        if self.robots > 1:
            out["robots"] = {str(k + 1): {"can": bus.stats(), "ethernet": link.stats()}
                             for k, (bus, link) in enumerate(zip(self.buses, self.links))}
        return out

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _lateness_kind(env: Envelope, dst: str) -> str | None:
        kind = env.kind
        if kind == SIGNAL and env.payload[0] == "sample":
            return None                   # a read's request is no physical delivery
        if kind == SIGNAL:
            return "actuation" if dst == PLANT else "sensor_sample"
        return {CAN: "can", ETH: "ethernet"}.get(kind)

    def _route_ethernet(self, src: str, robot: int, env: Envelope) -> None:
        """``[src, dst, bytes]`` names the nodes within the robot; its own link carries it."""
        _, dst, data = env.payload
        if dst not in ETHERNET_NODES or dst == src:
            self.undeliverable += 1
            return
        arrival = self.links[robot - 1].transmit(env.t_ns, src, dst, len(data))
        if arrival is not None:
            self._push(arrival, fleet.role(dst, robot), env)

    def lose(self, role: str, t_ns: int) -> None:
        """A dead node: its controller off the bus, what was on its way to it dropped, and
        (the PSoC) its H-bridge inputs released at that instant, so the motors coast."""
        self.lost.add(role)
        self.undeliverable += len(self._queues.pop(role, ()))
        name, robot = self._where.get(role, (role, 0))
        if name in CAN_NODES and robot:
            self.buses[robot - 1].inject("unplug", node=name)
        if name == WIRED:
            self.route(role, [Envelope(t_ns, SIGNAL, ["bridge", [wheel, 0.0, 1, False]]) for wheel in range(3)])

    def _push(self, t_ns: int, dst: str, env: Envelope) -> None:
        if dst in self.lost:
            self.undeliverable += 1
            return
        heapq.heappush(self._queues.setdefault(dst, []), (t_ns, _KIND_ORDER[env.kind], self._seq, env))
        self._seq += 1


def _faults_of(faults: Any, robot: int) -> Any:
    """``[can.faults]`` for robot ``robot``'s bus: the rates for every bus, the injected
    faults only where their ``robot`` (default 1) says."""
    if not isinstance(faults, dict) or not isinstance(faults.get("injected"), list):
        return faults
    mine = [{k: v for k, v in entry.items() if k != "robot"} for entry in faults["injected"]
            if not isinstance(entry, dict) or entry.get("robot", 1) == robot]
    return {**faults, "injected": mine}


def _pin_change(payload: Any) -> bool:
    return isinstance(payload, (list, tuple)) and len(payload) == 2 and isinstance(payload[0], str)
