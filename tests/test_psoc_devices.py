"""The PSoC's devices and peripherals: GP2D02 protocol, I2C, ADC, UART line format."""

import copy
import tempfile
from pathlib import Path

import pytest

from network import scenario as scenarios
from axebot.inline import InlineRun
from nodes.psoc import TRACE_FILE
from nodes.psoc.devices.gp2d02_interface import Gp2d02Interface
from nodes.psoc.drivers.gp2d02 import INVALID
from nodes.psoc.peripherals.adc import SarAdc
from nodes.psoc.peripherals.i2c import ACK, NACK, I2cMaster
from nodes.psoc.peripherals.uart import Uart
from nodes.psoc.tasks.uart_supervision import telemetry_line
from tests.conftest import MS


class Clock:
    def __init__(self):
        self.t = 0

    def __call__(self):
        return self.t


def _read_cycle(clock, dev, start_ns, wait_ns, half_ns):
    """Drive Vin like the firmware does and assemble the eight bytes."""
    clock.t = start_ns
    dev.on_vin(0)
    clock.t += wait_ns
    values = [0] * 8
    for _ in range(8):
        dev.on_vin(1)
        clock.t += half_ns
        dev.on_vin(0)
        clock.t += half_ns
        values = [(v << 1) | dev.vout(i) for i, v in enumerate(values)]
    dev.on_vin(1)
    return values


def test_gp2d02_shifts_the_latched_bytes_out_msb_first():
    clock, starts = Clock(), []
    latched = [10, 20, 30, 40, 50, 60, 70, 229]
    dev = Gp2d02Interface(clock, lambda: latched, lambda: starts.append(clock.t))
    assert _read_cycle(clock, dev, 5 * MS, 70 * MS, 150_000) == latched
    assert starts == [5 * MS] and dev.violations == {}


@pytest.mark.parametrize("wait_ns, half_ns, violation", [
    (69 * MS, 150_000, "clocked_before_ready"),
    (71 * MS, 50_000, "clock_high_too_short"),
])
def test_gp2d02_protocol_violations_reset_the_sensor_and_read_ff(wait_ns, half_ns, violation):
    clock = Clock()
    dev = Gp2d02Interface(clock, lambda: [100] * 8, lambda: None)
    assert _read_cycle(clock, dev, 0, wait_ns, half_ns) == [INVALID] * 8
    assert violation in dev.violations


def test_gp2d02_needs_vin_high_for_1_6_ms_between_readings():
    clock = Clock()
    dev = Gp2d02Interface(clock, lambda: [100] * 8, lambda: None)
    _read_cycle(clock, dev, 0, 70 * MS, 150_000)
    clock.t += 1_000_000            # only 1 ms high
    dev.on_vin(0)
    assert dev.violations == {"vin_high_too_short": 1}
    assert dev.cycles == 1


@pytest.mark.parametrize("delay_ticks, breaks", [(70, True), (71, False)])
def test_vtaskdelay_70_at_1_khz_can_clock_the_gp2d02_too_early(delay_ticks, breaks):
    """The n-1..n rule (reference rtos §1.3): vTaskDelay(70) ends 69.x ms after a Vin low
    that came late in its tick. At priority 1 the other tasks delay the start so it does;
    71 ticks is safe wherever the start falls."""
    sc = copy.deepcopy(scenarios.load("point"))
    sc["psoc"]["tasks"]["distance"].update(delay_ticks=delay_ticks, priority=1)
    node = _run_network(sc, 3.0)
    assert (node.gp2d02.violations.get("clocked_before_ready", 0) > 0) is breaks
    assert (node.firmware.state.range_invalid > 0) is breaks


def _run_network(scenario, seconds, run_dir=None):
    """The PSoC in the whole network, inline: its reads answered by the real plant."""
    with tempfile.TemporaryDirectory() as tmp:
        run = InlineRun(scenario, Path(run_dir or tmp), seconds)
        run.run()
    return run.participants["psoc"]


def test_default_firmware_meets_the_gp2d02_protocol():
    node = _run_network(scenarios.load("point"), 2.0)
    assert node.gp2d02.violations == {}
    assert node.firmware.state.range_cycles >= 25          # ~76 ms per cycle
    assert node.firmware.state.range_invalid == 0


def test_i2c_read_takes_its_bit_times_and_nacks_an_absent_device():
    clock, pending, irqs = Clock(), [], []
    regs = bytes(range(16))
    i2c = I2cMaster({0x60: lambda: regs}, lambda t, fn: pending.append((t, fn)), clock,
                    lambda: irqs.append(clock.t), speed_hz=100_000)
    i2c.start_read(0x60, 2, 2)
    t, fn = pending.pop()
    assert t == 48 * 10_000                  # 48 bit times at 100 kHz
    clock.t = t
    fn()
    assert (i2c.status, i2c.data, irqs) == (ACK, bytes([2, 3]), [t])
    i2c.start_read(0x21, 0, 1)
    t, fn = pending.pop()
    clock.t = t
    fn()
    assert i2c.status == NACK and t - irqs[0] == 11 * 10_000


def test_sar_adc_quantises_at_the_start_and_is_ready_after_the_conversion():
    clock = Clock()
    adc = SarAdc(lambda ch: [1.65, 3.5][ch], clock, bits=12, vref_v=3.3, conversion_ns=1_000)
    adc.start_convert()
    assert not adc.is_end_conversion()
    clock.t = 1_000
    assert adc.get_result16() == 2048
    adc.select(1)
    adc.start_convert()
    clock.t += 1_000
    assert adc.get_result16() == 4095          # clipped at full scale


def test_uart_bytes_leave_at_the_baud_rate_and_a_full_buffer_makes_the_writer_wait():
    clock, out = Clock(), []
    uart = Uart(clock, lambda t, data: out.append((t, data)), baud=115_200, tx_buffer_bytes=8)
    assert uart.put_string(b"abcd") == 0
    assert out[0][0] == 4 * uart.byte_ns()
    assert uart.put_string(b"efghijkl") == 4 * uart.byte_ns()   # 12 bytes, room for 8


def test_telemetry_line_has_a_valid_checksum():
    line = telemetry_line(1234, "point", (1.0, -2.0, 0.5), [48] * 8, 123.4, (0.01, -0.02))
    assert line.startswith(b"$AXB,1234,point,1000,-2000,500,48,48,48,48,48,48,48,48,1234,10,-20*")
    body, checksum = line[1:].split(b"*")
    value = 0
    for byte in body:
        value ^= byte
    assert checksum == f"{value:02X}\r\n".encode()


def test_a_long_run_keeps_no_trace_in_memory_and_its_file_reads_back(tmp_path):
    from nodes.rtos.trace import read_trace

    node = _run_network(scenarios.load("point"), 2.0, tmp_path)
    assert not node.kernel.trace                     # streamed out at every window end
    header, events = read_trace(tmp_path / TRACE_FILE)
    assert set(header["tasks"]) == {"kinematic", "motor", "distance", "compass", "accelerometer", "uart"}
    assert events[-1].t_ns < 2000 * MS and sum(e.kind == "tick" for e in events) == 1999
