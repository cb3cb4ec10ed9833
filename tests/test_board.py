"""The firmware API of a board of one's own (nodes/board.py): its peripherals on the
board's clock, run through the real conductor and media in a network of its own."""

from __future__ import annotations

from axebot.inline import InlineRun
from network.topology import parse
from nodes.board import KernelBoard
from nodes.rtos import compute, give_from_isr, take


class Instrument(KernelBoard):
    """Every 10 ms: an ADC conversion of a 1.65 V input, an I2C read of a device's two
    registers (the transfer's end pends an interrupt that gives a semaphore), a UART line."""

    kernel_settings = {"tick_hz": 1000}

    def firmware(self, scenario):
        self.done = self.kernel.create_binary_semaphore("i2c_done")
        self.kernel.create_interrupt("isr_i2c", 5, self.i2c_isr)
        self.port = self.uart(baud=115_200)
        self.converter = self.adc(lambda channel: 1.65, bits=12, vref_v=3.3, conversion_us=2.0)
        self.bus_i2c = self.i2c({0x60: lambda: bytes([0x12, 0x34])}, "isr_i2c")
        self.samples = []
        self.periodic_task("measure", priority=2, period_ms=10, job=self.measure)

    def i2c_isr(self):
        yield give_from_isr(self.done)

    def measure(self):
        self.converter.start_convert()
        yield compute(2_000)                     # the conversion's 2 us
        counts = self.converter.get_result16()
        self.bus_i2c.start_read(0x60, 0, 2)
        yield take(self.done)                    # until the transfer's end interrupt
        self.samples.append((self.now_ns, counts, bytes(self.bus_i2c.data)))
        self.port.put_string(f"{counts},{self.bus_i2c.data.hex()}\n".encode())
        self.send_frame(0x400, counts.to_bytes(2, "little"))


class Listener(KernelBoard):
    kernel_settings = {"tick_hz": 1000}

    def firmware(self, scenario):
        pass


def test_uart_adc_i2c_and_can_of_a_board_on_the_kernel(tmp_path):
    here = __name__
    net = parse({"name": "bench", "node": [{"name": "instrument", "type": f"{here}:Instrument"},
                                            {"name": "listener", "type": f"{here}:Listener"}],
                 "can": [{"name": "can", "members": ["instrument", "listener"], "bitrate": 500_000}]})
    run = InlineRun({"run": {"seed": 1}}, tmp_path / "run", 0.1, topology=net)
    board = run.participants["instrument"]
    run.run()
    assert len(board.samples) == 9                                  # at 10, 20, ..., 90 ms
    assert {counts for _, counts, _ in board.samples} == {2048}     # 1.65 V of 3.3 V on 12 bits
    assert {data for _, _, data in board.samples} == {b"\x12\x34"}
    # released at 10 ms: the conversion's 2 us, then the read's 48 bits at 100 kHz (START, address
    # and register, repeated START, address, two data bytes, STOP), its interrupt, the task again
    assert board.samples[0][0] == 10_000_000 + 2_000 + 48 * 10_000
    assert (tmp_path / "run" / "instrument_uart.log").read_text().splitlines() == ["2048,1234"] * 9
    frames = [line for line in (tmp_path / "run" / "can.log").read_text().splitlines() if " 400#" in line]
    assert len(frames) == 9 and " 400#0008 " in frames[0]
    assert board.status()["tasks"]["measure"]["releases"] == 9


def test_a_kernel_setting_the_kernel_does_not_have_is_one_line(tmp_path):
    import pytest

    from network.errors import ConfigError

    class Misconfigured(Listener):
        kernel_settings = {"tick_hz": 1000, "tick_rate": 5}
    with pytest.raises(ConfigError, match="Misconfigured kernel settings: .*tick_rate"):
        Misconfigured(scenario={}, run_dir=None)
