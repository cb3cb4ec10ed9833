"""The cortex-m3 node type: C firmware built with Debian's arm-none-eabi toolchain, run on the
emulated LPC1768 (Unicorn) in the network's virtual time and on its bit-exact CAN bus.

Interrupt instants are checked against the cycle model by hand (firmware/tests/irq_timing.S);
the battery monitor in C joins a `point` run of the AxeBot, its frames decoded by cantools
with exact bit timing; runs are byte-identical inline, distributed and replayed; a killed
node is a hardware fault of that node as for any other."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import cantools
import pytest

REPO = Path(__file__).resolve().parents[1]
FIRMWARE = REPO / "firmware"
BATTERY_NETWORK = FIRMWARE / "battery_monitor" / "network.toml"
BATTERY_DBC = REPO / "examples" / "battery_monitor" / "battery_monitor" / "battery.dbc"

from tests.cortex_m3_firmware import build, network_with_elf, require_toolchain  # noqa: E402

require_toolchain()
__all__ = ["build"]                 # the module's fixture, by name

from axebot.inline import InlineRun  # noqa: E402
from axebot.networks import resolve  # noqa: E402
from network import scenario as scenarios  # noqa: E402
from network.can.frame import frame_length_bits  # noqa: E402
from network.errors import ConfigError  # noqa: E402
from nodes.cortex_m3.core import ENTRY_CYCLES, RETURN_CYCLES, TAIL_CHAIN_CYCLES  # noqa: E402
from network.window import NEVER_NS  # noqa: E402
from nodes.cortex_m3.node import CortexM3Node  # noqa: E402
from nodes.cortex_m3.nvic import HARDFAULT, IRQ0, NMI, Nvic  # noqa: E402
from harness.live_run import LiveRun, axebot  # noqa: E402

EPOCH_S = 1420070400          # can.log's stamps: the run's epoch plus virtual time


def network_for(build: Path, tmp_path: Path) -> Path:
    """The repository's battery network with the ELF of this test's build."""
    return network_with_elf(BATTERY_NETWORK, "battery", build / "battery_monitor.elf", tmp_path, "battery-c-test")


def test_interrupt_instants_are_the_hand_computed_ones(build):
    """SysTick every 1000 cycles; it pends a higher-priority IRQ (preemption at the end of the
    instruction block), that one a lower-priority IRQ (tail-chained after SysTick returns)."""
    node = CortexM3Node({"node": {"elf": str(build / "irq_timing.elf"), "clock_hz": 100_000_000}}, None)
    node.advance(0, 30_000, [])
    changes = node.gpio.changes
    m = changes[0][0]                                   # marker 1; SYST_CSR enabled at m + 1
    tick = m + 1 + 1000                                 # the counter reaches 0: SysTick pends
    systick = tick + ENTRY_CYCLES                       # first handler instruction
    preempt = systick + 5                               # after movs, str, movs, str, b: the block's end
    timer1 = preempt + ENTRY_CYCLES
    back = timer1 + 5 + RETURN_CYCLES                   # movs, str, movs, str, bx lr; unstacking
    timer2 = back + 3 + TAIL_CHAIN_CYCLES               # movs, str, bx lr; then tail-chained
    expected = [(m, 1), (systick + 1, 2), (timer1 + 1, 3), (back + 1, 5), (timer2 + 1, 4)]
    expected += [(c + 1000, v) for c, v in expected[1:]]
    assert [(c, v) for c, _port, v in changes] == expected
    assert node.core.tail_chains == 2 and node.core.exceptions_taken == 6


def test_a_fault_enters_hardfault_and_a_fault_in_hardfault_locks_the_core_up(build):
    node = CortexM3Node({"node": {"elf": str(build / "fault.elf"), "clock_hz": 100_000_000}}, None)
    step = node.advance(0, 100_000, [])
    assert [v for _c, _port, v in node.gpio.changes] == [1, 2]     # handled, returned past the load
    assert node.core.exceptions_taken == 2 and "UC_ERR_READ_UNMAPPED" in node.core.lockup
    assert step.reached_ns == 100_000 and step.lookahead_ns == NEVER_NS   # silent from now on
    assert node.status()["state"] == "locked up"


def test_priorities_preemption_and_masks_as_armv7m_says():
    nv = Nvic(irq_count=35, priority_bits=5)
    nv.enabled[IRQ0 + 1] = nv.enabled[IRQ0 + 2] = True
    nv.set_priority(IRQ0 + 1, 0x47)               # 5 bits implemented: 0x40
    nv.set_priority(IRQ0 + 2, 0x48)
    assert nv.priority[IRQ0 + 1] == 0x40
    nv.pend(IRQ0 + 1)
    nv.pend(IRQ0 + 2)
    assert nv.next_to_take() == IRQ0 + 1          # the higher priority first
    nv.enter(IRQ0 + 1)
    assert nv.next_to_take() is None              # 0x48 does not preempt 0x40
    nv.leave(IRQ0 + 1)
    assert nv.next_to_take() == IRQ0 + 2          # taken at the return: tail-chained
    nv.prigroup = 6                               # group priority bit 7 only: 0x40 and 0x48 are one group
    nv.enter(IRQ0 + 2)
    nv.pend(IRQ0 + 1)
    assert nv.next_to_take() is None              # a subpriority never preempts
    nv.leave(IRQ0 + 2)
    nv.prigroup = 0
    nv.primask = True
    assert nv.next_to_take() is None and nv.next_to_take(masks=False) == IRQ0 + 1
    nv.primask, nv.basepri = False, 0x40
    assert nv.next_to_take() is None              # BASEPRI 0x40 masks priority 0x40 and below
    nv.basepri = 0x48
    assert nv.next_to_take() == IRQ0 + 1
    nv.basepri = 0
    assert nv.group(HARDFAULT) == -1 and nv.group(NMI) == -2


def battery_run(build: Path, tmp_path: Path, duration_s: float = 3.0) -> InlineRun:
    run = InlineRun(scenarios.load("point"), tmp_path / "run", duration_s,
                    topology=resolve(network_for(build, tmp_path)))
    run.run()
    return run


def test_the_c_battery_monitor_on_the_axebot_bus_with_exact_bit_timing(build, tmp_path):
    run = battery_run(build, tmp_path)
    node = run.participants["battery"]
    text = (run.run_dir / "can.log").read_text()
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(BATTERY_DBC)], input=text,
                             capture_output=True, text=True, timeout=60)
    assert decoded.returncode == 0, decoded.stderr
    assert sum("BatteryStatus(" in line for line in decoded.stdout.splitlines()) == 29
    db = cantools.database.load_file(str(BATTERY_DBC))
    lines = [line for line in text.splitlines() if " 340#" in line]
    first = db.decode_message(0x340, bytes.fromhex(lines[0].split("#")[1].split()[0]))
    # the firmware's integer pack model: 12.524 V, ADC code 3205 of 4095 over 16 V
    assert first == {"voltage": 12.523, "current": 1.5, "charge": 100.0, "alarm": 0}
    # every 100 ms exactly (TIMER0: (MR0 + 1) * 4 cycles at 100 MHz), each frame on the wire
    # from its send instant for its stuffed length at 1 Mbit/s
    sent = node.can.sent_cycles
    assert [c - sent[0] for c in sent] == [k * 10_000_000 for k in range(29)]
    for cycle, line in zip(sent, lines):
        stamp_us = round((float(line.split(")")[0][1:]) - EPOCH_S) * 1e6)
        data = bytes.fromhex(line.split("#")[1].split()[0])
        bits = frame_length_bits(can.Message(arbitration_id=0x340, data=data, is_extended_id=False))
        assert stamp_us == (node.ns_of(cycle) + bits * 1000 + 500) // 1000
    # it hears the AxeBot's frames (filter bypassed); the AxeBot's boards filter its own
    assert node.can.frames_received > 200
    assert run.participants["psoc"].can_controller.rx_filtered == 29
    assert (run.run_dir / "battery_uart.log").read_bytes().startswith(b"battery monitor up\r\nt=1s mV=12523 rx=")
    status = node.status()
    assert status["state"] == "sleeping" and status["can_bitrate"] == 1_000_000
    assert status["instructions"] < status["cycles"] / 100       # asleep nearly all the time
    truth = (run.run_dir / "ground_truth.csv").read_text().splitlines()
    assert float(truth[-1].split(",")[1]) > 1.0                 # the AxeBot still drives its goal


def test_a_bus_of_another_bitrate_keeps_the_controller_off_it(build, tmp_path):
    scenario = scenarios.load("point")
    scenario["can"] = {**scenario.get("can", {}), "bitrate": 500_000}
    run = InlineRun(scenario, tmp_path / "run", 0.5, topology=resolve(network_for(build, tmp_path)))
    run.run()
    node = run.participants["battery"]
    assert node.can.frames_sent == 0 and node.can.off_bus_frames == 4
    assert " 340#" not in (run.run_dir / "can.log").read_text()


def test_bad_settings_are_one_line(build, tmp_path):
    with pytest.raises(ConfigError, match="settings.elf: the cortex-m3 node needs"):
        CortexM3Node({"node": {}}, None)
    with pytest.raises(ConfigError, match="no such file"):
        CortexM3Node({"node": {"elf": str(tmp_path / "none.elf")}}, None)
    (tmp_path / "text.elf").write_text("not an elf")
    with pytest.raises(ConfigError, match="not a readable ELF"):
        CortexM3Node({"node": {"elf": str(tmp_path / "text.elf")}}, None)
    with pytest.raises(ConfigError, match="clock_hz"):
        CortexM3Node({"node": {"elf": str(build / "irq_timing.elf"), "clock_hz": 0}}, None)


def test_two_inline_runs_are_byte_identical(build, tmp_path):
    a = battery_run(build, tmp_path / "a", 1.5).run_dir
    b = battery_run(build, tmp_path / "b", 1.5).run_dir
    for name in ("can.log", "battery_uart.log", "telemetry.csv", "run.mcap"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.mark.slow
def test_distributed_inline_and_replayed_runs_are_byte_identical(build, tmp_path):
    net = network_for(build, tmp_path)
    common = ("--network", str(net), "--scenario", "point", "--speed", "max", "--duration", "2")
    for mode in ("dist", "inline"):
        out = axebot("up", *common, *(["--inline"] if mode == "inline" else []),
                     "--run-dir", str(tmp_path / mode), timeout=300)
        assert out.returncode == 0, out.stderr
    out = axebot("replay", str(tmp_path / "dist"), "--run-dir", str(tmp_path / "replay"), timeout=300)
    assert out.returncode == 0, out.stderr
    for name in ("can.log", "battery_uart.log", "telemetry.csv", "ground_truth.csv"):
        dist = (tmp_path / "dist" / name).read_bytes()
        assert dist == (tmp_path / "inline" / name).read_bytes(), f"{name}: distributed vs inline"
        assert dist == (tmp_path / "replay" / name).read_bytes(), f"{name}: replayed"
    assert (tmp_path / "dist" / "can.log").read_text().count(" 340#") == 19


@pytest.mark.slow
def test_live_its_status_shows_and_its_death_is_a_hardware_fault(build, tmp_path):
    run = LiveRun(tmp_path / "run", "--network", str(network_for(build, tmp_path)), "--scenario", "point",
                  "--speed", "2")
    try:
        run.wait_running()
        run.wait_until_virtual(1.1)
        battery = run.status()["nodes"]["battery"]
        assert battery["alive"] and battery["can_frames_sent"] >= 9 and battery["state"] != "locked up"
        assert "battery_monitor.elf at 100 MHz" in battery["summary"]
        run.kill_and_see_it_lost("battery")
    finally:
        run.close()
    frames = [line for line in (tmp_path / "run" / "can.log").read_text().splitlines() if " 340#" in line]
    assert frames and len(frames) < 100


@pytest.mark.slow
def test_gdb_holds_the_core_and_virtual_time_with_it(build):
    if shutil.which("gdb-multiarch") is None:
        pytest.skip("gdb-multiarch missing (apt-get install gdb-multiarch)")
    elf = build / "battery_monitor.elf"
    node = CortexM3Node({"node": {"elf": str(elf), "clock_hz": 100_000_000, "gdb_port": 0, "gdb_wait": True},
                         "can": {"bitrate": 1_000_000}}, None)
    windows: list[tuple[float, int]] = []        # (wall time, virtual ns) as each window ends

    def drive() -> None:
        t = 0
        while t < 300_000_000:
            t = node.advance(t, t + 1_000_000, []).reached_ns
            windows.append((time.monotonic(), t))
    driver = threading.Thread(target=drive)
    driver.start()
    try:
        commands = ["set pagination off", "set confirm off", f"target remote 127.0.0.1:{node.gdb.port}",
                    "break TIMER0_IRQHandler", "continue", "print reports", "print $pc == TIMER0_IRQHandler",
                    "shell sleep 1.5", "continue", "print reports", "stepi", "print $pc", "delete", "detach"]
        out = subprocess.run(["gdb-multiarch", "-nx", "-batch", str(elf), *[a for c in commands for a in ("-ex", c)]],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        driver.join(timeout=120)
        assert not driver.is_alive()
    finally:
        node.close()
        driver.join(timeout=10)
    assert "Reset_Handler () at common/startup.c" in out.stdout                # held from reset
    assert "Breakpoint 1, TIMER0_IRQHandler ()" in out.stdout
    assert "$1 = 0\n$2 = 1\n" in out.stdout and "$3 = 1\n" in out.stdout      # one report per continue
    assert "<TIMER0_IRQHandler+" in out.stdout                               # stepi moved one instruction
    # while gdb held the core at the first breakpoint (1.5 s of wall time), no window ended:
    # the node's virtual time stood still at the breakpoint's instant
    held = [(b[0] - a[0], a[1], b[1]) for a, b in zip(windows, windows[1:]) if b[0] - a[0] > 1.4]
    assert any(b - a <= 1_000_000 and 101_000_000 <= a < 101_600_000 for _, a, b in held), held
    assert node.can.frames_sent == 2                 # it ran on to the end after the detach


def test_a_network_without_a_world_runs_and_sums_up(build, tmp_path):
    """The C battery monitor and the C gateway alone on a bus: no plant, no ground truth,
    and `axebot up` still ends with its summary and recording, not an internal error."""
    (tmp_path / "net.toml").write_text(f'''name = "boards"
description = "two C boards alone on a bus"
[[node]]
name = "battery"
type = "cortex-m3"
settings = {{elf = "{build / 'battery_monitor.elf'}", clock_hz = 100_000_000}}
[[node]]
name = "gateway"
type = "cortex-m3"
settings = {{elf = "{build / 'gateway.elf'}"}}
[[can]]
name = "can"
members = ["battery", "gateway"]
dbc = ["{BATTERY_DBC}"]
''')
    (tmp_path / "sc.toml").write_text("[run]\nduration_s = 1.5\n[can]\nbitrate = 1_000_000\n")
    out = axebot("up", "--network", str(tmp_path / "net.toml"), "--scenario", str(tmp_path / "sc.toml"),
                 "--inline", "--speed", "max", "--run-dir", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    assert "internal error" not in out.stderr and "run finished at t=1.500 s" in out.stdout
    assert not (tmp_path / "run" / "ground_truth.csv").exists() and (tmp_path / "run" / "run.mcap").exists()
    ids = [line.split()[2].split("#")[0] for line in (tmp_path / "run" / "can.log").read_text().splitlines()]
    assert "340" in ids and "010" in ids        # the battery's report and the gateway's heartbeat (0x010)


def test_a_closed_gdb_stub_frees_its_port_and_thread(build, tmp_path):
    """A node built to check a scenario and closed, then built again on the same fixed
    port (as `axebot up --inline` does): the first stub's port and thread are gone."""
    import socket
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    settings = {"node": {"elf": str(build / "irq_timing.elf"), "clock_hz": 100_000_000, "gdb_port": port}}
    first = CortexM3Node(settings, None)
    stub = first.gdb
    first.close()
    assert not stub._thread.is_alive()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5).close()
    second = CortexM3Node(settings, None)
    try:
        assert second.gdb.port == port
        socket.create_connection(("127.0.0.1", port), timeout=5).close()   # the new stub answers
    finally:
        second.close()
