"""The LPC17xx Ethernet MAC (UM10360 chapter 10) at descriptor level, on the network's
Ethernet link, with the DP83848C PHY behind its MII management interface.

Registers (offsets from 0x50000000; UM10360 10.11 the MAC's, 10.12 the control
registers, 10.13 the receive filter's, 10.14 the module control registers): the MAC's MAC1, MAC2, IPGT,
IPGR, CLRT, MAXF, SUPP, TEST, the MII management MCFG/MCMD/MADR/MWTD/MRDD/MIND, the station
address SA0-SA2; the control block's Command, Status, RxDescriptor, RxStatus,
RxDescriptorNumber, RxProduceIndex, RxConsumeIndex, TxDescriptor, TxStatus,
TxDescriptorNumber, TxProduceIndex, TxConsumeIndex, TSV0/TSV1/RSV; RxFilterCtrl; the
module's IntStatus, IntEnable, IntClear, IntSet and PowerDown. The ENET interrupt (IRQ 28)
is the OR of IntStatus & IntEnable, level-sensitive.

What is modelled, and how it maps onto the medium:

- **Descriptors** (UM10360 10.15, descriptor and status formats): arrays of {Packet, Control} in memory with parallel status
  arrays, {StatusInfo, StatusHashCRC} on receive and {StatusInfo} on transmit, of
  Rx/TxDescriptorNumber + 1 entries. The hardware advances only its own index
  (RxProduceIndex, TxConsumeIndex); the driver writes the other. The EMAC's DMA reaches the
  AHB SRAM only (0x2007C000, two 16 KB banks): a descriptor, status or buffer elsewhere is a
  DMA error (the frame dropped and counted; on transmit Error in its StatusInfo and TxErrorInt).
- **Transmit** (10.16, the transmit process): a write to TxProduceIndex while Command.TxEnable
  is set hands the descriptors from TxConsumeIndex on to the hardware; each chain up to a
  descriptor with Control.Last is one frame, whose bytes are the concatenated fragments
  (Control.Size = bytes - 1). A frame that is an IPv4/UDP datagram to the link peer (the
  wire contract: Ethernet II to the peer's MAC, EtherType 0x0800, a 20-byte header with a
  correct checksum, not fragmented, protocol 17, to the peer's address and port) leaves as
  one link message at the instant of the write, its UDP payload (the UDP length field's
  worth) the message's bytes; the link models the wire and its latency. The hardware
  releases the descriptors one frame time at 100 Mbit/s later (preamble, the frame padded to
  60 bytes, the FCS and the inter-frame gap: (8 + max(60, n) + 4 + 12) * 80 ns, frames back
  to back): StatusInfo written (0: no collisions, no error), TxConsumeIndex advanced,
  TxDoneInt for a descriptor with Control.Interrupt, TxFinishedInt when TxConsumeIndex
  reaches TxProduceIndex. A chain without Last when the descriptors run out is a
  NoDescriptor error (StatusInfo NoDescriptor and Error, TxErrorInt), not sent; a frame the
  mapping does not fit is sent nowhere and counted (``emac_tx_unmapped``), its descriptors
  released as for a sent one, as a frame to an absent station would be.
- **Receive** (10.16, the receive process and its error handling): a link message delivered to the node becomes an
  Ethernet II / IPv4 / UDP frame from the peer to the node's MAC and address (IPv4
  identification counting from 0, DF, TTL 64, UDP checksum 0), padded to 60 bytes, with its
  4-byte FCS, written at its delivery instant into the descriptors from RxProduceIndex on:
  the buffer holds the frame *with* the FCS and StatusInfo.RxSize counts it (as drivers for
  the part take it: the received length minus 4), so a driver takes the UDP length field,
  never the buffer size. A frame larger than a descriptor's buffer continues in the next
  descriptors, LastFrag set in the last one's StatusInfo. RxDoneInt for a descriptor with
  Control.Interrupt; RxFinishedInt when the array becomes full (RxProduceIndex =
  RxConsumeIndex - 1). A frame arriving while the array is full is dropped and counted
  (``emac_rx_overruns``) with RxOverrunInt; one that needs more descriptors than are free
  fills them, the last with NoDescriptor and LastFrag, and RxErrorInt. Receive needs
  Command.RxEnable and MAC1.RECEIVE_ENABLE; a frame before is counted as ignored.
- **Receive filter** (10.13, RxFilterCtrl): AcceptPerfectEn takes unicast to the station address SA0-SA2,
  AcceptUnicastEn any unicast, AcceptBroadcastEn broadcast; Command.PassRxFilter passes
  everything; a rejected frame is counted (``emac_rx_filtered``). The hash filters and
  Wake-on-LAN are not modelled (a frame only they would accept is rejected).
- **PHY** (MII management, 10.11, and the DP83848C data sheet): a read or write over
  MCMD/MADR/MWTD completes at once (MIND reads 0, never busy); the PHY at address 1 answers
  as a DP83848C (PHYIDR1 0x2000, PHYIDR2 0x5C90) with the link up at 100 Mbit/s full duplex
  and auto-negotiation complete; BMCR's reset and restart-auto-negotiation bits clear
  themselves. Other addresses read 0xFFFF (no PHY drives MDIO).
- Not modelled: the MAC's frame timing options (IPGT, IPGR, CLRT, collisions: the link is
  full duplex), flow control and pause frames, MAXF and Huge frames (a frame longer than the
  contract's 1514 bytes cannot be mapped anyway), receive errors (CRC, symbol, length,
  range: the medium delivers whole messages; the silicon sets RangeError on every frame
  whose type field exceeds 1500, which a driver should ignore), StatusHashCRC (written 0),
  TSV0/TSV1/RSV (read 0), the soft-reset timing (RegReset, TxReset, RxReset act at once).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import Callable

from nodes.cortex_m3.device import Device

ENET_IRQ = 28
AHB_SRAM = (0x2007C000, 0x20084000)

# register offsets (UM10360 10.11-10.14)
MAC1, MAC2, IPGT, IPGR, CLRT, MAXF, SUPP, TEST = range(0x000, 0x020, 4)
MCFG, MCMD, MADR, MWTD, MRDD, MIND = range(0x020, 0x038, 4)
SA0, SA1, SA2 = 0x040, 0x044, 0x048
COMMAND, STATUS = 0x100, 0x104
RX_DESCRIPTOR, RX_STATUS, RX_NUMBER, RX_PRODUCE, RX_CONSUME = 0x108, 0x10C, 0x110, 0x114, 0x118
TX_DESCRIPTOR, TX_STATUS, TX_NUMBER, TX_PRODUCE, TX_CONSUME = 0x11C, 0x120, 0x124, 0x128, 0x12C
RX_FILTER_CTRL = 0x200
INT_STATUS, INT_ENABLE, INT_CLEAR, INT_SET, POWER_DOWN = 0xFE0, 0xFE4, 0xFE8, 0xFEC, 0xFF4
PLAIN = (MAC1, MAC2, IPGT, IPGR, CLRT, MAXF, SUPP, TEST, MCFG, MADR, SA0, SA1, SA2)
FIELDS = {MRDD: "mrdd", MIND: "mind", COMMAND: "command", RX_DESCRIPTOR: "rx_descriptor", RX_STATUS: "rx_status",
          RX_NUMBER: "rx_number", RX_PRODUCE: "rx_produce", RX_CONSUME: "rx_consume",
          TX_DESCRIPTOR: "tx_descriptor", TX_STATUS: "tx_status", TX_NUMBER: "tx_number",
          TX_PRODUCE: "tx_produce", TX_CONSUME: "tx_consume", RX_FILTER_CTRL: "rx_filter",
          INT_STATUS: "int_status", INT_ENABLE: "int_enable", POWER_DOWN: "power_down"}
RESET_VALUES = {CLRT: 0x370F, MAXF: 0x0600}

MAC1_RECEIVE_ENABLE = 1 << 0
MCMD_READ = 1 << 0
CMD_RX_ENABLE, CMD_TX_ENABLE, CMD_REG_RESET, CMD_TX_RESET, CMD_RX_RESET = 1, 2, 8, 16, 32
CMD_PASS_RX_FILTER = 1 << 7
CMD_BITS = 0x7C3                            # the stored ones; the resets clear themselves
RFC_UNICAST, RFC_BROADCAST, RFC_PERFECT = 1 << 0, 1 << 1, 1 << 5
RX_OVERRUN, RX_ERROR, RX_FINISHED, RX_DONE = 1 << 0, 1 << 1, 1 << 2, 1 << 3
TX_ERROR, TX_FINISHED, TX_DONE = 1 << 5, 1 << 6, 1 << 7
INT_BITS = 0x30FF                           # the eight data-path ones, SoftInt, WakeupInt
CTRL_SIZE, CTRL_LAST, CTRL_INT = 0x7FF, 1 << 30, 1 << 31
RINFO_NO_DESCRIPTOR, RINFO_LAST_FRAG = 1 << 29, 1 << 30
TINFO_NO_DESCRIPTOR, TINFO_ERROR = 1 << 30, 1 << 31

# the DP83848C's registers after reset with auto-negotiation done against a 100BASE-TX
# full-duplex partner (DP83848C data sheet: BMCR, BMSR, PHYIDR1/2, ANAR, ANLPAR, ANER, PHYSTS)
PHY_ADDRESS = 1
PHY_RESET = {0x00: 0x3100, 0x01: 0x786D, 0x02: 0x2000, 0x03: 0x5C90, 0x04: 0x01E1, 0x05: 0x45E1,
             0x06: 0x0001, 0x10: 0x0015}
BMCR_RESET, BMCR_RESTART_AUTONEG = 1 << 15, 1 << 9     # both clear themselves (auto-negotiation is done at once)

ETHERTYPE_IPV4, UDP = 0x0800, 17
MIN_FRAME = 60                              # without the FCS
MAX_FRAME = 1514
HEADERS = 14 + 20 + 8
WIRE_NS_PER_BYTE = 80                       # 100 Mbit/s


@dataclass(frozen=True)
class Station:
    """One end of the node's link as the frames name it."""

    mac: bytes
    ip: bytes
    port: int


def parse_mac(text: str) -> bytes | None:
    parts = text.split(":") if isinstance(text, str) else []
    if len(parts) != 6 or not all(len(p) == 2 for p in parts):
        return None
    try:
        return bytes(int(p, 16) for p in parts)
    except ValueError:
        return None


def parse_ipv4(text: str) -> bytes | None:
    parts = text.split(".") if isinstance(text, str) else []
    if len(parts) != 4 or not all(p.isdigit() and int(p) < 256 for p in parts):
        return None
    return bytes(int(p) for p in parts)


def ipv4_checksum(header: bytes) -> int:
    total = sum(struct.unpack(f"!{len(header) // 2}H", header))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def udp_frame(src: Station, dst: Station, payload: bytes, ident: int) -> bytes:
    """The Ethernet II / IPv4 / UDP frame carrying ``payload``, padded, without the FCS."""
    udp = struct.pack("!HHHH", src.port, dst.port, 8 + len(payload), 0) + payload
    header = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), ident & 0xFFFF, 0x4000, 64, UDP, 0, src.ip, dst.ip)
    header = header[:10] + struct.pack("!H", ipv4_checksum(header)) + header[12:]
    frame = dst.mac + src.mac + struct.pack("!H", ETHERTYPE_IPV4) + header + udp
    return frame + bytes(max(0, MIN_FRAME - len(frame)))


def udp_payload(frame: bytes, src: Station, dst: Station) -> bytes | str:
    """The UDP payload of a frame from ``src`` to ``dst``, or why the frame is not one."""
    if len(frame) < HEADERS:
        return f"a frame of {len(frame)} bytes is shorter than its headers"
    if frame[0:6] != dst.mac:
        return f"to MAC {frame[0:6].hex(':')}, not the link peer's"
    (ethertype,) = struct.unpack_from("!H", frame, 12)
    if ethertype != ETHERTYPE_IPV4:
        return f"EtherType 0x{ethertype:04x}, not IPv4"
    ip = frame[14:34]
    version_ihl, _, total, _, flags, _, protocol, _, _, to = struct.unpack("!BBHHHBBH4s4s", ip)
    if version_ihl != 0x45:
        return f"IPv4 version/IHL 0x{version_ihl:02x}, not 0x45 (20 bytes, no options)"
    if ipv4_checksum(ip) != 0:
        return "a wrong IPv4 header checksum"
    if flags & 0x3FFF:
        return "a fragment of an IPv4 datagram"
    if protocol != UDP:
        return f"IP protocol {protocol}, not UDP"
    if to != dst.ip:
        return f"to {'.'.join(map(str, to))}, not the link peer's address"
    _, port, length, _ = struct.unpack_from("!HHHH", frame, 34)
    if port != dst.port:
        return f"to UDP port {port}, not the link peer's {dst.port}"
    if not 8 <= length <= total - 20 or 14 + total > len(frame):
        return f"a UDP length of {length} in an IPv4 datagram of {total} bytes in a frame of {len(frame)}"
    return bytes(frame[42:34 + length])


def with_fcs(frame: bytes) -> bytes:
    """The frame and its frame check sequence (IEEE 802.3 CRC-32, sent least significant byte first)."""
    return frame + struct.pack("<I", zlib.crc32(frame))


class Dma:
    """The EMAC's view of memory: the AHB SRAM, as the core's memory."""

    def __init__(self, read: Callable[[int, int], bytes], write: Callable[[int, bytes], None]) -> None:
        self._read, self._write = read, write

    @staticmethod
    def reaches(address: int, size: int) -> bool:
        return AHB_SRAM[0] <= address and address + size <= AHB_SRAM[1]

    def word(self, address: int) -> int:
        return int.from_bytes(self.read(address, 4), "little")

    def read(self, address: int, size: int) -> bytes:
        if not self.reaches(address, size):
            raise DmaError(address)
        return bytes(self._read(address, size))

    def write(self, address: int, data: bytes) -> None:
        if not self.reaches(address, len(data)):
            raise DmaError(address)
        self._write(address, data)

    def write_word(self, address: int, value: int) -> None:
        self.write(address, value.to_bytes(4, "little"))


class DmaError(Exception):
    """The DMA was pointed outside the memory it reaches."""


class LpcEmac(Device):
    name = "emac"
    base = 0x50000000
    size = 0x4000

    def __init__(self, board, dma: Dma, send: Callable[[bytes], None], station: Station, peer: Station) -> None:
        super().__init__(board)
        self.dma = dma
        self._send = send              # a UDP payload to the link peer, now
        self._station = station        # the node's own MAC, address and port
        self._peer = peer
        self.words = dict(RESET_VALUES)
        self.mrdd = 0
        self.mind = 0                  # MII operations complete at once: never busy
        self.phy = dict(PHY_RESET)
        self._tx_pending: list[tuple[int, list[tuple[int, int]], int]] = []   # (release cycle, chain, last StatusInfo)
        self._reset_control()
        self.power_down = 0
        self._ip_ident = 0
        self.counts = {key: 0 for key in ("tx_frames", "tx_unmapped", "tx_errors", "rx_frames", "rx_overruns",
                                          "rx_truncated", "rx_filtered", "rx_ignored", "rx_unmappable",
                                          "dma_errors")}
        self.last_unmapped = ""

    def _reset_control(self) -> None:
        self.command = 0
        self.rx_descriptor = self.rx_status = self.rx_number = self.rx_produce = self.rx_consume = 0
        self.tx_descriptor = self.tx_status = self.tx_number = self.tx_produce = self.tx_consume = 0
        self.rx_filter = 0
        self.int_enable = self.int_status = 0
        self._reset_tx()

    def _reset_tx(self) -> None:
        self.tx_consume = self.tx_produce = 0
        self._tx_busy_to = 0          # the index up to which descriptors are handed to the hardware
        self.tx_free_cycle = 0
        self._tx_pending.clear()
        self.board.schedule("emac-tx", None, lambda: None)

    # ------------------------------------------------------------------ registers
    def read_word(self, offset: int) -> int:
        if offset in PLAIN:
            return self.words.get(offset, 0)
        field = FIELDS.get(offset)
        if field is not None:
            return getattr(self, field)
        if offset in (MCMD, MWTD):
            return self.words.get(offset, 0)
        return self._status() if offset == STATUS else 0

    def write_word(self, offset: int, value: int) -> None:
        if offset in PLAIN:
            self.words[offset] = value & 0xFFFF
        elif offset == MCMD:
            if value & MCMD_READ:
                self.mrdd = self._phy_read()
            self.words[MCMD] = value & 3
        elif offset == MWTD:
            self.words[MWTD] = value & 0xFFFF
            self._phy_write(value & 0xFFFF)
        elif offset == COMMAND:
            self._command(value)
        elif offset in (RX_DESCRIPTOR, RX_STATUS, TX_DESCRIPTOR, TX_STATUS):
            setattr(self, FIELDS[offset], value & ~(7 if offset == RX_STATUS else 3) & 0xFFFFFFFF)
        elif offset == RX_NUMBER:
            self.rx_number = value & 0xFFFF
        elif offset == TX_NUMBER:
            self.tx_number = value & 0xFFFF
        elif offset == RX_CONSUME:
            self.rx_consume = value & 0xFFFF
        elif offset == TX_PRODUCE:
            self.tx_produce = value & 0xFFFF
            self._transmit()
        elif offset == RX_FILTER_CTRL:
            self.rx_filter = value & 0x303F
        elif offset == INT_ENABLE:
            self.int_enable = value & INT_BITS
            self._update_irq()
        elif offset == INT_CLEAR:
            self.int_status &= ~value & INT_BITS
            self._update_irq()
        elif offset == INT_SET:
            self._interrupt(value & INT_BITS)
        elif offset == POWER_DOWN:
            self.power_down = value & (1 << 31)

    def _command(self, value: int) -> None:
        if value & CMD_REG_RESET:
            self._reset_control()
        if value & CMD_TX_RESET:
            self._reset_tx()
        if value & CMD_RX_RESET:
            self.rx_produce = 0
        self.command = value & CMD_BITS
        self._transmit()
        self._update_irq()

    def _status(self) -> int:
        rx = bool(self.command & CMD_RX_ENABLE and self.words.get(MAC1, 0) & MAC1_RECEIVE_ENABLE)
        return rx | (self.tx_consume != self.tx_produce and bool(self.command & CMD_TX_ENABLE)) << 1

    def _interrupt(self, bits: int) -> None:
        self.int_status |= bits
        self._update_irq()

    def _update_irq(self) -> None:
        self.board.set_irq(ENET_IRQ, bool(self.int_status & self.int_enable))

    # ------------------------------------------------------------------ the PHY
    def _phy_target(self) -> tuple[int, int]:
        madr = self.words.get(MADR, 0)
        return madr >> 8 & 0x1F, madr & 0x1F

    def _phy_read(self) -> int:
        phy, register = self._phy_target()
        return self.phy.get(register, 0) if phy == PHY_ADDRESS else 0xFFFF

    def _phy_write(self, value: int) -> None:
        phy, register = self._phy_target()
        if phy != PHY_ADDRESS or register in (0x01, 0x02, 0x03, 0x05, 0x06, 0x10):   # read-only ones
            return
        self.phy[register] = value & ~BMCR_RESTART_AUTONEG if register == 0x00 else value
        if register == 0x00 and value & BMCR_RESET:
            self.phy = dict(PHY_RESET)

    # ------------------------------------------------------------------ transmit
    def _transmit(self) -> None:
        """Hand the descriptors the driver produced to the hardware: each frame leaves now,
        its descriptors come back one frame time later."""
        if not self.command & CMD_TX_ENABLE:
            return
        n = self.tx_number + 1
        end = self.tx_produce % n
        index = self._tx_busy_to
        while index != end:
            chain, fragments, info = [], [], TINFO_NO_DESCRIPTOR | TINFO_ERROR     # until a Last is seen
            try:
                while index != end:
                    chain.append((index, 0))     # taken, whatever its reads give: an error releases it
                    at = self.tx_descriptor + 8 * index
                    index = (index + 1) % n
                    packet, control = self.dma.word(at), self.dma.word(at + 4)
                    chain[-1] = (chain[-1][0], control)
                    fragments.append(self.dma.read(packet, (control & CTRL_SIZE) + 1))
                    if control & CTRL_LAST:
                        info = 0
                        break
            except DmaError as err:
                self._dma_error("transmit", err)
                info = TINFO_ERROR
            if info:
                self.counts["tx_errors"] += 1
                self._release(chain, 0, info)
            else:
                frame = b"".join(fragments)
                self._frame_out(frame)
                self._release(chain, self._wire_cycles(len(frame)), 0)
        self._tx_busy_to = index

    def _frame_out(self, frame: bytes) -> None:
        payload = udp_payload(frame, self._station, self._peer)
        if isinstance(payload, str):
            self.counts["tx_unmapped"] += 1
            self.last_unmapped = payload
            return
        self.counts["tx_frames"] += 1
        self._send(payload)

    def _wire_cycles(self, size: int) -> int:
        ns = (8 + max(MIN_FRAME, size) + 4 + 12) * WIRE_NS_PER_BYTE
        return -(-ns * self.board.clock_hz // 1_000_000_000)

    def _dma_error(self, path: str, err: DmaError) -> None:
        self.counts["dma_errors"] += 1
        self.last_unmapped = f"{path} DMA at 0x{err.args[0]:08x}, outside the AHB SRAM"

    def _release(self, chain: list[tuple[int, int]], cycles: int, info: int) -> None:
        """The chain's descriptors back to the driver ``cycles`` after the wire is free, the
        last one's StatusInfo ``info``."""
        board = self.board
        self.tx_free_cycle = max(board.cycle, self.tx_free_cycle) + cycles
        self._tx_pending.append((self.tx_free_cycle, chain, info))
        board.schedule("emac-tx", self._tx_pending[0][0], self._tx_done)

    def _tx_done(self) -> None:
        now = self.board.cycle
        pending = self._tx_pending
        n = self.tx_number + 1
        while pending and pending[0][0] <= now:
            _, chain, info = pending.pop(0)
            for k, (index, control) in enumerate(chain):
                try:
                    self.dma.write_word(self.tx_status + 4 * index, info if k == len(chain) - 1 else 0)
                except DmaError as err:
                    self._dma_error("transmit status", err)
                self.tx_consume = (index + 1) % n
                if control & CTRL_INT:
                    self.int_status |= TX_DONE
            if info:
                self.int_status |= TX_ERROR
            if self.tx_consume == self.tx_produce % n:
                self.int_status |= TX_FINISHED
        if pending:
            self.board.schedule("emac-tx", pending[0][0], self._tx_done)
        self._update_irq()

    # ------------------------------------------------------------------ receive
    def message_arrives(self, payload: bytes) -> None:
        """A link message from the peer, delivered now: its frame into the receive descriptors."""
        station, peer = self._station, self._peer
        if len(payload) + HEADERS > MAX_FRAME:
            self.counts["rx_unmappable"] += 1
            return
        if not (self.command & CMD_RX_ENABLE and self.words.get(MAC1, 0) & MAC1_RECEIVE_ENABLE):
            self.counts["rx_ignored"] += 1
            return
        frame = with_fcs(udp_frame(peer, station, payload, self._ip_ident))
        self._ip_ident += 1
        if not self._accepts(frame[0:6]):
            self.counts["rx_filtered"] += 1
            return
        n = self.rx_number + 1
        free = (self.rx_consume - self.rx_produce - 1) % n
        if free == 0:
            self.counts["rx_overruns"] += 1
            self._interrupt(RX_OVERRUN)
            return
        try:
            self._write_frame(frame, free, n)
        except DmaError as err:
            self._dma_error("receive", err)
        self._update_irq()

    def _write_frame(self, frame: bytes, free: int, n: int) -> None:
        at, used = 0, 0
        while True:
            index = self.rx_produce
            packet = self.dma.word(self.rx_descriptor + 8 * index)
            control = self.dma.word(self.rx_descriptor + 8 * index + 4)
            chunk = frame[at:at + (control & CTRL_SIZE) + 1]
            self.dma.write(packet, chunk)
            at += len(chunk)
            used += 1
            last = at >= len(frame)
            truncated = not last and used == free
            info = (len(chunk) - 1) | (RINFO_LAST_FRAG if last or truncated else 0) \
                | (RINFO_NO_DESCRIPTOR if truncated else 0)
            self.dma.write(self.rx_status + 8 * index, struct.pack("<II", info, 0))
            self.rx_produce = (index + 1) % n
            if control & CTRL_INT:
                self.int_status |= RX_DONE
            if (self.rx_consume - self.rx_produce - 1) % n == 0:
                self.int_status |= RX_FINISHED
            if truncated:
                self.counts["rx_truncated"] += 1
                self.int_status |= RX_ERROR
                return
            if last:
                self.counts["rx_frames"] += 1
                return

    def _accepts(self, destination: bytes) -> bool:
        if self.command & CMD_PASS_RX_FILTER:
            return True
        if destination == b"\xff" * 6:
            return bool(self.rx_filter & RFC_BROADCAST)
        if destination[0] & 1:
            return False                                   # multicast: only the hash filter would
        return bool(self.rx_filter & RFC_UNICAST or (self.rx_filter & RFC_PERFECT and destination == self.station_address()))

    def station_address(self) -> bytes:
        """SA0-SA2 as the address they hold: SA2 has its first two octets, low byte first, as
        drivers proven on the part write them (UM10360's station address registers)."""
        return b"".join(self.words.get(r, 0).to_bytes(2, "little") for r in (SA2, SA1, SA0))

    def status(self) -> dict:
        return {f"emac_{key}": value for key, value in self.counts.items()} | (
            {"emac_last_unmapped": self.last_unmapped} if self.last_unmapped else {})
