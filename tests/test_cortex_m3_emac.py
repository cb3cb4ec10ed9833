"""The LPC17xx Ethernet MAC of the cortex-m3 node, driven by real firmware
(firmware/tests/emac_echo.c, built with Debian's arm-none-eabi toolchain): PHY bring-up
over MII, datagrams in by interrupt and back out through the transmit descriptors, with
their instants from the cycle model; the receive ring's overrun; frames the model cannot
map; the frame layout on the descriptors (the FCS included) and the status counters."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest

from tests.cortex_m3_firmware import build, require_toolchain  # noqa: E402

require_toolchain()
__all__ = ["build"]                 # the module's fixture, by name

from axebot.inline import InlineRun  # noqa: E402
from network.errors import ConfigError  # noqa: E402
from network.ethernet.link import FRAME_OVERHEAD_BYTES  # noqa: E402
from network.topology import parse  # noqa: E402
from network.window import ETH, Envelope  # noqa: E402
from nodes.cortex_m3.core import ENTRY_CYCLES  # noqa: E402
from nodes.cortex_m3.lpc17xx.emac import Station, udp_frame, udp_payload, with_fcs  # noqa: E402
from nodes.cortex_m3.node import CortexM3Node  # noqa: E402
from harness.live_run import axebot  # noqa: E402

CLOCK_HZ = 100_000_000                 # 10 ns a cycle
PIN_LINK, PIN_ENTRY, PIN_TXDONE = 1 << 18, 1 << 20, 1 << 21
RX_N = 8                               # the firmware's receive descriptors (7 usable: full at consume - 1)
RX_BUF = 128
TX_N = 8


def echo_node(build: Path, **ethernet) -> CortexM3Node:
    node = CortexM3Node({"node": {"elf": str(build / "emac_echo.elf"), "clock_hz": CLOCK_HZ,
                                  "ethernet": {"peer": "netpc", **ethernet}}}, None)
    node.role = "mbed"
    node.advance(0, 1_000_000, [])
    assert any(value & PIN_LINK for _, _, value in node.gpio.changes), "the firmware did not bring the link up"
    return node


def run(node: CortexM3Node, t0: int, t1: int, inbox: list[Envelope]) -> list[Envelope]:
    """Advance over [t0, t1) as the conductor would, windows ending after each send."""
    out, t = [], t0
    while t < t1:
        step = node.advance(t, t1, inbox)
        inbox = []
        out += step.outbox
        t = step.reached_ns
    return out


def var(node: CortexM3Node, name: str) -> int:
    return int.from_bytes(node.core.uc.mem_read(node.image.symbols[name], 4), "little")


def rises(node: CortexM3Node, pin: int, after: int = 0) -> list[int]:
    """The cycles at which ``pin`` of P1 went high."""
    out, before = [], 0
    for cycle, port, value in node.gpio.changes:
        if port == 1:
            if value & pin and not before & pin and cycle >= after:
                out.append(cycle)
            before = value
    return out


def datagram(t_ns: int, data: bytes) -> Envelope:
    return Envelope(t_ns, ETH, ["netpc", "mbed", data])


def test_phy_comes_up_as_a_dp83848c_at_100_mbit_full_duplex(build):
    node = echo_node(build)
    assert var(node, "phy_id") == 0x20005C90
    status = var(node, "phy_status")
    assert status & 1 and not status & 2 and status & 4      # link, 100 Mbit/s, full duplex
    assert node.emac.phy[0x00] == 0x1000                     # its write reached the PHY: auto-negotiation on
    assert node.status()["state"] == "sleeping"


def test_each_datagram_comes_back_reversed_at_instants_from_the_cycle_model(build):
    node = echo_node(build)
    t1, t2 = 1_500_000, 2_500_000
    first = run(node, 1_000_000, 2_000_000, [datagram(t1, b"hello world")])
    second = run(node, 2_000_000, 3_000_000, [datagram(t2, b"hello world")])
    assert [e.payload for e in first] == [["mbed", "netpc", b"dlrow olleh"]]
    assert [e.payload for e in second] == [["mbed", "netpc", b"dlrow olleh"]]
    # the same work from the same sleeping state: the answer as far after its datagram
    assert second[0].t_ns - t2 == first[0].t_ns - t1
    # the handler starts ENTRY_CYCLES after the delivery, its first store a few instructions on
    c1 = t1 // 10
    entry = rises(node, PIN_ENTRY, c1)[0]
    assert ENTRY_CYCLES < entry - c1 <= ENTRY_CYCLES + 8
    # the transmit descriptor comes back one frame time at 100 Mbit/s after the send: the
    # 53-byte frame padded to 60, with preamble 8, FCS 4 and gap 12 bytes, 80 ns each:
    # 84 * 8 = 672 cycles; TxDoneInt's handler entry shows it with the same prologue as the
    # receive's (entry - delivery)
    send = first[0].t_ns // 10
    tx_entry = [c for c in rises(node, PIN_ENTRY, send) if c < t2 // 10][0]
    assert tx_entry - (entry - c1) == send + 672
    assert var(node, "tx_done") == 2 and var(node, "echoed") == 2
    status = node.status()
    assert status["emac_rx_frames"] == 2 and status["emac_tx_frames"] == 2 and status["emac_tx_unmapped"] == 0


def test_a_datagram_larger_than_a_buffer_spans_descriptors(build):
    node = echo_node(build)
    data = bytes(range(256)) + bytes(range(144))             # 400 bytes: a 446-byte frame with its FCS
    out = run(node, 1_000_000, 3_000_000, [datagram(1_500_000, data)])
    assert [e.payload[2] for e in out] == [data[::-1]]
    # the fragments the DMA wrote: 128, 128, 128 and the last 62 bytes with LastFrag
    base = 0x2007C000 + 8 * RX_N
    infos = [struct.unpack("<I", node.core.uc.mem_read(base + 8 * i, 4))[0] for i in range(4)]
    assert [(i & 0x7FF) + 1 for i in infos] == [128, 128, 128, 446 - 384]
    assert [bool(i >> 30 & 1) for i in infos] == [False, False, False, True]
    # the buffers hold the frame as sent on the wire, the FCS included
    buffers = b"".join(bytes(node.core.uc.mem_read(0x2007C000 + 0x400 + RX_BUF * i, RX_BUF)) for i in range(4))
    peer = Station(bytes.fromhex("020000000001"), bytes([192, 168, 0, 1]), 5000)
    me = Station(bytes.fromhex("020000000002"), bytes([192, 168, 0, 2]), 5000)
    assert buffers[:446] == with_fcs(udp_frame(peer, me, data, 0))
    assert zlib.crc32(buffers[:442]) == struct.unpack("<I", buffers[442:446])[0]


def test_a_burst_larger_than_the_receive_ring_overruns_counted(build):
    node = echo_node(build)
    burst = [datagram(1_500_000, bytes([k]) * 20) for k in range(10)]
    out = run(node, 1_000_000, 3_000_000, burst)
    status = node.status()
    assert status["emac_rx_frames"] == RX_N - 1 and status["emac_rx_overruns"] == 10 - (RX_N - 1)
    assert var(node, "rx_overruns") >= 1 and var(node, "rx_finished") >= 1   # RxOverrunInt, RxFinishedInt seen
    assert [e.payload[2] for e in out] == [bytes([k]) * 20 for k in range(RX_N - 1)]
    # once the ring is drained, receive goes on
    later = run(node, 3_000_000, 4_000_000, [datagram(3_500_000, b"again")])
    assert [e.payload[2] for e in later] == [b"niaga"]


def test_frames_the_model_cannot_map_are_counted_not_fatal(build):
    node = echo_node(build)
    out = run(node, 1_000_000, 3_000_000, [datagram(1_200_000, b"?to another port"),
                                           datagram(1_500_000, bytes(1500)),        # more than a frame holds
                                           datagram(1_800_000, b"fine")])
    assert [e.payload[2] for e in out] == [b"enif"]
    status = node.status()
    assert status["emac_tx_unmapped"] == 1 and "port 5001" in status["emac_last_unmapped"]
    assert status["emac_rx_unmappable"] == 1 and status["emac_rx_frames"] == 2
    assert node.core.lockup is None


def test_a_chain_without_last_and_a_buffer_out_of_dma_reach_are_transmit_errors(build):
    node = echo_node(build)
    out = run(node, 1_000_000, 3_000_000, [datagram(1_200_000, b"!no last"), datagram(1_500_000, b"#local sram"),
                                           datagram(1_800_000, b"fine")])
    assert [e.payload[2] for e in out] == [b"enif"]
    status = node.status()
    assert status["emac_tx_errors"] == 2 and status["emac_dma_errors"] == 1 and status["emac_tx_frames"] == 1
    assert "outside the AHB SRAM" in status["emac_last_unmapped"]
    assert var(node, "tx_errors") == 2                       # TxErrorInt each time
    # the StatusInfo of the chain without Last: NoDescriptor and Error
    tx_status = 0x2007C000 + 16 * RX_N + 8 * TX_N
    assert struct.unpack("<I", node.core.uc.mem_read(tx_status, 4))[0] == 0xC0000000
    assert struct.unpack("<I", node.core.uc.mem_read(tx_status + 4, 4))[0] == 0x80000000


def test_a_frame_to_another_station_is_filtered(build):
    """The firmware's perfect filter takes unicast to 02:00:00:00:00:02 only."""
    node = echo_node(build, mac="02:00:00:00:00:09")
    out = run(node, 1_000_000, 2_000_000, [datagram(1_500_000, b"not for me")])
    assert out == [] and node.status()["emac_rx_filtered"] == 1


def test_the_mapping_of_frames_to_messages():
    a = Station(bytes.fromhex("020000000001"), bytes([10, 0, 0, 1]), 5000)
    b = Station(bytes.fromhex("020000000002"), bytes([10, 0, 0, 2]), 5000)
    frame = udp_frame(a, b, b"xyz", 7)
    assert len(frame) == 60 and udp_payload(frame, a, b) == b"xyz"
    broken = bytearray(frame)
    broken[24] ^= 1                                          # the IPv4 header checksum
    assert "checksum" in udp_payload(bytes(broken), a, b)
    assert "EtherType" in udp_payload(frame[:12] + b"\x86\xdd" + frame[14:], a, b)
    assert "not the link peer's" in udp_payload(frame, a, Station(a.mac, b.ip, 5000))


@pytest.mark.parametrize("settings, word", [({"mac": "02:00"}, "mac"), ({"peer_ip": "300.1.1.1"}, "peer_ip"),
                                            ({"port": 0}, "port"), ({"speed": 10}, "speed"), ("x", "ethernet")])
def test_bad_ethernet_settings_are_one_line_errors(build, settings, word):
    with pytest.raises(ConfigError) as err:
        CortexM3Node({"node": {"elf": str(build / "emac_echo.elf"), "ethernet": settings}}, None)
    assert word in str(err.value) and "\n" not in str(err.value)


def test_the_firmware_answers_a_python_node_across_the_link(build, tmp_path):
    """The conductor and the Ethernet link between the echo firmware and a Python node; the
    firmware finds its peer from the network description (the link's other member)."""
    net = parse({"name": "echo-bench",
                 "node": [{"name": "echoer", "type": "cortex-m3",
                           "settings": {"elf": str(build / "emac_echo.elf"), "clock_hz": CLOCK_HZ}},
                          {"name": "pinger", "type": "tests.emac_peer:Pinger", "settings": {"last_ms": 9}}],
                 "ethernet": [{"name": "ethernet", "members": ["pinger", "echoer"], "latency_us": 200}]})
    run = InlineRun({"run": {"seed": 1}}, tmp_path / "run", 0.012, topology=net)
    pinger, mbed = run.participants["pinger"], run.participants["echoer"]
    run.run()
    assert [data for _, data in pinger.answers] == [f"ping {k}".encode()[::-1] for k in range(2, 10)]
    # each way: the link's latency and the frame's time on the wire at 100 Mbit/s
    one_way = 200_000 + -(-(6 + FRAME_OVERHEAD_BYTES) * 8 * 1_000_000_000 // 100_000_000)
    turns = {t - k * 1_000_000 - 2 * one_way for k, (t, _) in zip(range(2, 10), pinger.answers)}
    assert len(turns) == 1 and 0 < turns.pop() < 50_000      # the same firmware time for each, tens of us
    status = mbed.status()
    assert status["emac_peer"] == "pinger" and status["emac_rx_frames"] == status["emac_tx_frames"] == 8


@pytest.mark.slow
def test_distributed_and_inline_runs_of_the_echo_are_byte_identical(build, tmp_path):
    """The echo firmware and the Python node in processes of their own, beside the AxeBot's."""
    net = tmp_path / "echo.toml"
    net.write_text(f'include = "axebot"\nname = "axebot-echo"\n'
                   f'[[node]]\nname = "echoer"\ntype = "cortex-m3"\n'
                   f'settings = {{elf = "{build / "emac_echo.elf"}", clock_hz = {CLOCK_HZ}}}\n'
                   f'[[node]]\nname = "pinger"\ntype = "tests.emac_peer:Pinger"\n'
                   f'[[ethernet]]\nname = "bench"\nmembers = ["pinger", "echoer"]\n')
    common = ("--network", str(net), "--scenario", "point", "--speed", "max", "--duration", "0.3")
    for mode in ("dist", "inline"):
        out = axebot("up", *common, *(["--inline"] if mode == "inline" else []),
                     "--run-dir", str(tmp_path / mode), timeout=300)
        assert out.returncode == 0, out.stderr
    answers = (tmp_path / "dist" / "pinger_answers.log").read_text()
    assert answers == (tmp_path / "inline" / "pinger_answers.log").read_text()
    lines = answers.splitlines()
    assert len(lines) >= 290 and bytes.fromhex(lines[0].split()[1]) == b"ping 2"[::-1]
