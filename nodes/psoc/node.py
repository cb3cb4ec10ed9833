"""The PSoC 5LP as a participant: board peripherals around the firmware's kernel.

Each window, what the media deliver becomes hardware events at their instant (a
CAN frame completing into the RX FIFO, the plant's sensor frame latching onto
the input pins), then the kernel runs to the window end. What the pins drove and
what the CAN block sent leave as the window's outbox.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from network.can.node_bus import WindowCanBus
from network.participant import Participant, run_file
from network.window import CAN, SIGNAL, Envelope
from nodes.psoc.config import load_psoc_config
from nodes.psoc.drivers.can_link import CanLink
from nodes.psoc.drivers.encoders import EncoderDriver
from nodes.psoc.drivers.motors import MotorDriver
from nodes.psoc.firmware import Firmware
from nodes.psoc.peripherals.can_controller import CanController
from nodes.psoc.peripherals.pwm import PwmBlock
from nodes.psoc.peripherals.quaddec import QuadDec
from nodes.psoc.peripherals.wires import PlantInputs, Wires
from nodes.rtos import Kernel
from nodes.rtos.trace import write_trace

TRACE_FILE = "psoc_trace.msgpack"


class PsocNode(Participant):
    role = "psoc"

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        self.cfg = load_psoc_config(scenario)
        self.run_dir = run_dir
        self.kernel = Kernel(self.cfg.kernel)
        clock = lambda: self.kernel.now_ns  # noqa: E731 - the board's one notion of time
        self.wires = Wires(clock)
        self.inputs = PlantInputs()
        self.bus = WindowCanBus("can0", clock=clock)
        self.can_controller = CanController(self.bus, self.cfg.can_rx_fifo)
        pwms = [PwmBlock(i, self.wires, self.kernel.trace_pin, self.cfg.pwm_period_counts) for i in range(3)]
        decoders = [QuadDec(i, self.inputs, self.cfg.quaddec_bits) for i in range(3)]
        self.firmware = Firmware(self.kernel, self.cfg, MotorDriver(pwms, self.cfg.battery_v),
                                 EncoderDriver(decoders, self.cfg.encoder_counts_per_rev),
                                 CanLink(self.can_controller, clock))
        self.firmware.main()

    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> list[Envelope]:
        for env in inbox:
            if env.kind == CAN:
                self.kernel.schedule_hardware(env.t_ns, self._frame_arrives(env))
            elif env.kind == SIGNAL and env.payload[0] == "sensors":
                self.kernel.schedule_hardware(env.t_ns, self._sensors_latch(env))
        self.kernel.run_until(t_end_ns)
        return self.wires.take_outbox() + self.bus.take_outbox()

    def _frame_arrives(self, env: Envelope):
        return lambda: self.can_controller.on_frame(self.bus.deliver(env.t_ns, env.payload))

    def _sensors_latch(self, env: Envelope):
        return lambda: self.inputs.update(env.t_ns, env.payload[1])

    def status(self) -> dict[str, Any]:
        return {"t_virtual_s": self.kernel.now_ns / 1e9, **self.firmware.status(),
                "can_rx_overruns": self.can_controller.rx_overruns}

    def trace_header(self) -> dict[str, Any]:
        tasks = {}
        for name, spec in self.cfg.tasks.items():
            period = self.cfg.t_c_ns if name == "kinematic" else self.cfg.t_m_ns
            tasks[name] = {"priority": spec.priority, "period_ns": period, "deadline_ns": period,
                           "wcet_ns": spec.cost_ns}
        return {"kernel": self.cfg.kernel.as_dict(), "tasks": tasks}

    def close(self) -> None:
        self.bus.shutdown()
        if self.run_dir is not None:
            write_trace(run_file(self.run_dir, TRACE_FILE), self.trace_header(), self.kernel.trace)
