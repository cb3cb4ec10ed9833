"""Node type ``cortex-m3``: a compiled firmware ELF on an emulated NXP LPC1768 (ARM
Cortex-M3), in the network's virtual time and on its CAN bus.

Its settings (the network description's ``settings`` of the node)::

    [[node]]
    name = "battery"
    type = "cortex-m3"
    settings = {elf = "firmware/build/battery_monitor.elf", clock_hz = 100_000_000}

- ``elf``: the firmware, a path relative to the folder the run starts in (or absolute);
- ``clock_hz``: the core clock CCLK (default 96 MHz, the mbed LPC1768's); the cycle model is
  one cycle per instruction (docs/cortex-m3.md);
- ``can_bus``: the scenario table of the bus the CAN1 controller is on (default ``can``),
  whose ``bitrate`` the firmware's BTR must give;
- ``gdb_port``: a GDB remote stub on 127.0.0.1 at this port (default none; 0 picks a free
  port, shown in the status); while the debugger holds the core, virtual time stands still;
- ``gdb_wait``: true holds the core at reset until a debugger attaches and continues;
- ``ethernet``: the EMAC's side of the Ethernet link the network description puts the node
  on, a table of ``peer`` (the link member its frames go to; default: the one other member
  of the first ``[[ethernet]]`` link listing this node), ``mac`` and ``ip`` (the node's,
  default ``02:00:00:00:00:02`` and ``192.168.0.2``), ``peer_mac`` and ``peer_ip`` (default
  ``02:00:00:00:00:01``, ``192.168.0.1``) and ``port`` (the UDP port at both ends, default
  5000). A link message is one UDP datagram in an Ethernet II frame between these
  (:mod:`nodes.cortex_m3.lpc17xx.emac`).

The part: 512 KB flash at 0, 32 KB SRAM at 0x10000000, 32 KB AHB SRAM at 0x2007C000, the
System Control Space (NVIC, SysTick, SCB), and the LPC17xx peripherals of
:mod:`nodes.cortex_m3.lpc17xx` (CAN1 on the network's bus, UART0 into ``<node>_uart.log``,
the four timers, GPIO, the clock dividers, the Ethernet MAC on the network's link); other
peripheral addresses are plain memory.

The node ends its window after the instant of a CAN or Ethernet send and tells the conductor the
firmware's next event (a timer match, SysTick, a transmit completing) as its lookahead
while the core sleeps in ``WFI`` or an idle loop, so quiet firmware costs no rounds. A core
that locks up (a fault in the HardFault handler, or no handler) stays silent; the status
says why.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import can

from network.can.node_bus import from_wire, to_wire
from network.errors import ConfigError
from network.participant import Participant, RecordFile, run_file
from network.scenario import check_keys, require_number, section
from network.window import CAN, ETH, NEVER_NS, Envelope, Step
from nodes.cortex_m3.core import NEVER, Core, MemoryRegion
from nodes.cortex_m3.elf_image import ElfImage
from nodes.cortex_m3.lpc17xx.can import AcceptanceFilter, LpcCan
from nodes.cortex_m3.lpc17xx.emac import Dma, LpcEmac
from nodes.cortex_m3.lpc17xx.ethernet_side import EthernetSide
from nodes.cortex_m3.lpc17xx.gpio import LpcGpio
from nodes.cortex_m3.lpc17xx.syscon import SystemControlBlock
from nodes.cortex_m3.lpc17xx.timer import LpcTimer
from nodes.cortex_m3.lpc17xx.uart import LpcUart

SETTINGS = ("elf", "clock_hz", "can_bus", "gdb_port", "gdb_wait", "ethernet")
LPC1768_MEMORY = [MemoryRegion("flash", 0x00000000, 0x80000), MemoryRegion("sram", 0x10000000, 0x8000),
                  MemoryRegion("boot-rom", 0x1FFF0000, 0x2000), MemoryRegion("ahb-sram", 0x2007C000, 0x8000),
                  MemoryRegion("gpio", 0x2009C000, 0x4000), MemoryRegion("apb", 0x40000000, 0x100000),
                  MemoryRegion("ahb", 0x50000000, 0x200000), MemoryRegion("scs", 0xE000E000, 0x1000)]
LPC17XX_IRQS = 35              # the LPC17xx's interrupt sources (UM10360, NVIC chapter)
LPC17XX_PRIORITY_BITS = 5      # 32 levels (UM10360, NVIC chapter)


class CortexM3Node(Participant):
    """Node type ``cortex-m3`` (see the module doc)."""

    memory: ClassVar[list[MemoryRegion]] = LPC1768_MEMORY

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        settings = section(scenario, "node")
        check_keys(settings, SETTINGS, "settings")
        if "elf" not in settings or not isinstance(settings["elf"], str):
            raise ConfigError("settings.elf: the cortex-m3 node needs the path of its firmware ELF")
        self.clock_hz = int(require_number(settings.get("clock_hz", 96_000_000), "settings.clock_hz",
                                           minimum=1_000_000, maximum=1_000_000_000, integer=True))
        bus_table = section(scenario, str(settings.get("can_bus", "can")))
        bitrate = bus_table.get("bitrate")
        self.run_dir = run_dir
        self.image = ElfImage.load(Path(settings["elf"]).expanduser().resolve())
        self.core = core = Core(self.image, self.clock_hz, self.memory, LPC17XX_IRQS, LPC17XX_PRIORITY_BITS)
        self._outbox: list[Envelope] = []
        self._uart_file: RecordFile | None = None
        self.syscon = SystemControlBlock(core)
        self.acf = AcceptanceFilter(core)
        self.can = LpcCan(core, self._send_frame, lambda: self.syscon.pclk_hz("can1"), self.acf,
                          int(bitrate) if isinstance(bitrate, int) else None)
        self.uart = LpcUart(core, lambda: self.syscon.pclk_hz("uart0"), self._uart_bytes)
        self.timers = [LpcTimer(core, i, lambda i=i: self.syscon.pclk_hz(f"timer{i}")) for i in range(4)]
        self.gpio = LpcGpio(core)
        self.ethernet = EthernetSide(settings.get("ethernet", {}), scenario, run_dir)
        self.emac = LpcEmac(core, Dma(core.uc.mem_read, core.uc.mem_write), self._send_datagram,
                            self.ethernet.station, self.ethernet.peer)
        for device in (self.syscon, self.acf, self.can, self.uart, *self.timers, self.gpio, self.emac):
            core.add_device(device)
        self._rx_seq = 0
        self.in_advance = False
        self.gdb = None
        if settings.get("gdb_port") is not None:
            from nodes.cortex_m3.gdb_stub import GdbStub
            port = require_number(settings["gdb_port"], "settings.gdb_port", minimum=0, maximum=65535, integer=True)
            wait = settings.get("gdb_wait", False)
            if not isinstance(wait, bool):
                raise ConfigError(f"settings.gdb_wait = {wait!r}: true or false")
            self.gdb = GdbStub(self, int(port), wait)

    # ------------------------------------------------------------------ time
    def cycles_at(self, t_ns: int) -> int:
        """The first cycle that starts at or after ``t_ns``."""
        return -(-t_ns * self.clock_hz // 1_000_000_000)

    def ns_of(self, cycle: int) -> int:
        """The instant a cycle starts (rounded down to the nanosecond)."""
        return cycle * 1_000_000_000 // self.clock_hz

    def _ns_ceil(self, cycle: int) -> int:
        return -(-cycle * 1_000_000_000 // self.clock_hz)

    @property
    def now_ns(self) -> int:
        return self.ns_of(self.core.cycle)

    # ------------------------------------------------------------------ media
    def _send_frame(self, msg: can.Message) -> None:
        self._send(CAN, to_wire(msg))

    def _send_datagram(self, data: bytes) -> None:
        peer = self.ethernet.peer_name(self.role)
        if peer is None:
            self.ethernet.unrouted += 1
            return
        self._send(ETH, [self.ethernet.own_name(self.role), peer, data])

    def _send(self, kind: str, payload) -> None:
        t_ns = self.now_ns
        self._outbox.append(Envelope(t_ns, kind, payload))
        self.core.cut_cycle = min(self.core.cut_cycle, self.cycles_at(t_ns + 1))
        self.core.stop_slice()

    def _uart_bytes(self, cycle: int, data: bytes) -> None:
        if self.run_dir is None:
            return
        if self._uart_file is None:          # opened at the first byte: the node knows its role by then
            self._uart_file = RecordFile(run_file(self.run_dir, f"{self.role}_uart.log"), "wb")
        self._uart_file.file.write(data)
        self._uart_file.written(self.ns_of(cycle))

    def _frame_arrives(self, env: Envelope):
        def arrive() -> None:
            self.can.frame_arrives(from_wire(env.payload, env.t_ns))
        return arrive

    def _datagram_arrives(self, data: bytes):
        return lambda: self.emac.message_arrives(data)

    # ------------------------------------------------------------------ the participant
    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        core = self.core
        for env in inbox:              # of a shape the host has checked (network/host.py)
            if env.kind == CAN:
                arrives = self._frame_arrives(env)
            elif env.kind == ETH:
                arrives = self._datagram_arrives(env.payload[2])
            else:
                self.malformed.drop("envelope", env.t_ns, f"a {env.kind} envelope the board has no input for")
                continue
            self._rx_seq += 1
            core.schedule(f"rx{self._rx_seq:012d}", max(core.cycle, self.cycles_at(env.t_ns)), arrives)
        core.cut_cycle = NEVER
        self.in_advance = True
        try:
            (self.gdb.run if self.gdb is not None else core.run)(self.cycles_at(t_end_ns))
        finally:
            self.in_advance = False
        reached = t_end_ns if core.lockup else min(t_end_ns, max(t_start_ns, self._ns_ceil(core.cycle)))
        if self._outbox:
            reached = min(t_end_ns, max(reached, self._outbox[0].t_ns + 1))
        out, self._outbox = self._outbox, []
        return Step(out, reached, self._lookahead(reached))

    def _lookahead(self, reached: int) -> int:
        core = self.core
        if core.lockup:
            return NEVER_NS
        if not (core.sleeping or core.idling) or core.nvic.pending:
            return reached
        nxt = core.next_event()
        return NEVER_NS if nxt >= NEVER else max(reached, self.ns_of(nxt))

    def status(self) -> dict[str, Any]:
        core = self.core
        out: dict[str, Any] = {"t_virtual_s": self.ns_of(core.elapsed_cycles) / 1e9, "clock_hz": self.clock_hz,
                               "cycles": core.elapsed_cycles, "instructions": core.instructions,
                               "exceptions_taken": core.exceptions_taken, "tail_chains": core.tail_chains,
                               "state": "locked up" if core.lockup else "sleeping" if core.sleeping or core.idling
                               else "running"}
        if core.lockup:
            out["lockup"] = core.lockup
        for device in (self.can, self.uart, self.gpio, self.emac, self.ethernet):
            out.update(device.status())
        if self.gdb is not None:
            out["gdb_port"] = self.gdb.port
        line = out["uart_last_line"]               # the UART's status, above
        out["summary"] = (f"{self.image.path.name} at {self.clock_hz / 1e6:g} MHz, {out['state']}, "
                          f"{self.can.frames_sent} frames sent"
                          + (f", {self.emac.counts['tx_frames']} datagrams sent" if self.emac.counts["tx_frames"] else "")
                          + (f", uart: {line}" if line else ""))
        return out

    def close(self) -> None:
        if self.gdb is not None:
            self.gdb.close()
        if self._uart_file is not None:
            self._uart_file.close()
