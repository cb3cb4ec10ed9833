"""A microcontroller board for a node of one's own: firmware on the RTOS kernel, a CAN
controller on the network's bus. The firmware API a node author writes against.

Subclass :class:`KernelBoard`, write :meth:`~KernelBoard.firmware` as a C ``main()``
would be written (create the tasks, queues, semaphores and interrupts on
``self.kernel``), register the class under the ``axebot.nodes`` entry point group, and
name it as a node's ``type`` in a network description (``docs/extending.md``)::

    class Blinker(KernelBoard):
        def firmware(self, scenario):
            self.periodic_task("blink", priority=1, period_ms=100, job=self.blink)

        def blink(self):
            yield compute(20_000)                  # 20 µs of CPU per job
            self.send_frame(0x123, b"\\x01")        # on the board's CAN bus

What the board gives the firmware:

- ``self.kernel``: the kernel (``nodes.rtos``: tasks, queues, semaphores, mutexes, event
  groups, stream and message buffers, software timers, ISRs; FreeRTOS semantics, docs/rtos.md);
- ``self.can``: its CAN controller (``send``, ``receive`` from the RX FIFO, overrun count);
  a received frame completes into the FIFO at its end-of-frame instant and pends the
  interrupt named :attr:`CAN_RX_IRQ` if the firmware created one;
- ``self.now_ns``: the free-running timer;
- :meth:`drive_pin`: a GPIO or PWM output wired to the world (the network description's
  ``[[wire]]`` names the pins), seen there at this instant; a type's
  ``outputs_when_lost`` says what its pins become when the board dies;
- reads of the world (for a type with ``reads_passive = True``): a task yields
  ``sample_inputs()`` (``nodes.rtos``), the board stops there, and the world's sample of
  that instant comes to :meth:`on_reading` before the task goes on, so every read sees the
  world at its own instant;
- peripherals on the board's clock, each the model the AxeBot's PSoC uses:
  :meth:`uart` (bytes on the wire at the baud rate, into ``<node>_uart.log``), :meth:`adc`
  (a SAR converter of the voltages a function gives, typically from :meth:`on_reading`),
  :meth:`i2c` (a master whose transfers take their bit times and end in an interrupt);
  the kernel's hardware timers (``nodes.rtos.PeriodicTimer``) and ISRs
  (``self.kernel.create_interrupt``) for the rest;
- :meth:`periodic_task`: ``for (;;) { vTaskDelayUntil(&last, period); job(); }`` with
  each job's release, response and deadline (its period) kept for the status;
- :meth:`send_frame` and, with :attr:`dbc` set, :meth:`send_signals`/``self.codec`` to
  encode and decode by the board's own DBC.

The board ends its window after the instant of a CAN send (a reply could come back within
it) and tells the conductor when its code next runs (``Kernel.next_code_ns``), so a quiet
board costs no rounds. Its status (``axebot status``) lists each task's releases, worst
response and deadline misses, as the PSoC's does, plus what :meth:`report` adds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, ClassVar, Generator

import can

from network.can.dbc import DbcCodec
from network.can.node_bus import WindowCanBus
from network.errors import ConfigError
from network.participant import Participant, RecordFile, run_file
from network.scenario import section
from network.window import CAN, READING, SIGNAL, Envelope, Step
from nodes.psoc.peripherals.adc import SarAdc
from nodes.psoc.peripherals.can_controller import CanController
from nodes.psoc.peripherals.i2c import I2cMaster
from nodes.psoc.peripherals.uart import Uart
from nodes.rtos import DelayUntilRef, Kernel, KernelConfig, delay_until
from nodes.rtos.jobs import JobClock


class KernelBoard(Participant):
    """A board with firmware on the RTOS kernel and one CAN controller (see the module doc)."""

    #: KernelConfig's fields for this board (tick_hz, costs, SRAM, ...); with a class
    #: ``role``, the scenario's ``[<role>.kernel]`` table overrides them
    kernel_settings: ClassVar[dict[str, Any]] = {}
    #: frames the RX FIFO holds before it overruns
    rx_fifo_depth: ClassVar[int] = 16
    #: the board's own DBC file (a path; relative paths are to the module defining the class)
    dbc: ClassVar[str | Path | None] = None
    CAN_RX_IRQ: ClassVar[str] = "isr_can_rx"
    #: the output pins and their values at reset (a drive to the same value sends nothing)
    pins: ClassVar[dict[str, Any]] = {}

    def __init__(self, scenario: dict[str, Any], run_dir: Path | None) -> None:
        own = section(scenario, self.role) if self.role else {}
        settings = {**self.kernel_settings, **own.get("kernel", {})}
        try:
            config = KernelConfig(**settings)
        except TypeError as err:            # a key KernelConfig does not have
            raise ConfigError(f"{type(self).__name__} kernel settings: {err}") from None
        self.kernel = Kernel(config)
        self.bus = WindowCanBus("can0", clock=lambda: self.kernel.now_ns, on_send=self.kernel.stop_after_instant)
        self.can = CanController(self.bus, self.rx_fifo_depth, lambda: self.kernel.now_ns)
        self.run_dir = run_dir
        self.codec = DbcCodec(self._dbc_path()) if self.dbc is not None else None
        self.jobs: dict[str, JobClock] = {}
        self._pins: dict[str, Any] = dict(self.pins)
        self._uart_file: RecordFile | None = None
        self._pin_changes: list[tuple[int, str, Any]] = []
        self.firmware(scenario)
        try:
            self._rx_irq = self.kernel.interrupt(self.CAN_RX_IRQ).name
        except KeyError:
            self._rx_irq = None
        self.kernel.start()

    def firmware(self, scenario: dict[str, Any]) -> None:
        """``main()``: create the firmware's tasks and interrupts on ``self.kernel``.
        ``scenario`` is the scenario as this node sees it (its table: ``scenario[name]``)."""
        raise NotImplementedError(f"{type(self).__name__}.firmware: create the board's tasks here")

    def report(self) -> dict[str, Any]:
        """What this board adds to its status (a ``summary`` string is shown by ``axebot status``)."""
        return {}

    # -------------------------------------------------------------- for the firmware
    @property
    def now_ns(self) -> int:
        return self.kernel.now_ns

    def periodic_task(self, name: str, priority: int, period_ms: int,
                      job: Callable[[], Generator], stack_bytes: int = 512) -> None:
        """A task released every ``period_ms`` (``vTaskDelayUntil``; a whole number of ticks)
        that runs the generator ``job()`` each time; its deadline is its period."""
        tick_ns = self.kernel.tick_period_ns
        period_ns = period_ms * 1_000_000
        if period_ns % tick_ns or period_ns <= 0:
            raise ValueError(f"task {name!r}: period_ms={period_ms} is not a whole number of "
                             f"{tick_ns / 1e6:g} ms ticks")
        clock = self.jobs[name] = JobClock(period_ns)

        def body() -> Generator:
            wake = DelayUntilRef(0)
            while True:
                yield delay_until(wake, period_ns // tick_ns)
                clock.released(self.kernel.now_ns)
                yield from job()
                clock.completed(self.kernel.now_ns)
        self.kernel.create_task(name, priority, body, stack_bytes=stack_bytes, release="delay")

    def drive_pin(self, name: str, value: Any) -> None:
        """Set output pin ``name`` (a GPIO level, a PWM duty) now; a change reaches the world
        at this instant, an unchanged value sends nothing."""
        if self._pins.get(name, object()) != value:
            self._pins[name] = value
            self._pin_changes.append((self.kernel.now_ns, name, value))

    def on_reading(self, frame: Any) -> None:
        """The world's sample for the read the firmware is waiting in (``sample_inputs``):
        latch what the board's input peripherals show. Override it; here it is kept as
        ``self.reading``."""
        self.reading = frame

    def uart(self, baud: int = 115_200, tx_buffer_bytes: int = 256) -> Uart:
        """A UART (``UART_PutString``): each byte on the wire 10 bit times after the last, the
        text in ``<node>_uart.log`` of the board's folder as it leaves the wire."""
        def sink(t_ns: int, data: bytes) -> None:
            if self.run_dir is None:
                return
            if self._uart_file is None:     # opened at the first byte: the node knows its role by then
                self._uart_file = RecordFile(run_file(self.run_dir, f"{self.role}_uart.log"), "wb")
            self._uart_file.file.write(data)
            self._uart_file.written(t_ns)
        return Uart(lambda: self.kernel.now_ns, sink, baud=baud, tx_buffer_bytes=tx_buffer_bytes)

    def adc(self, volts: Callable[[int], float], bits: int = 12, vref_v: float = 3.3,
            conversion_us: float = 1.0) -> SarAdc:
        """A SAR ADC (``ADC_StartConvert``, ``ADC_GetResult16``): ``volts(channel)`` is what
        each input carries at the conversion's start."""
        return SarAdc(volts, lambda: self.kernel.now_ns, bits=bits, vref_v=vref_v,
                      conversion_ns=int(round(conversion_us * 1000)))

    def i2c(self, devices: dict[int, Callable[[], bytes]], irq: str, speed_hz: int = 100_000) -> I2cMaster:
        """An I2C master: ``devices`` maps each 7-bit address to its register file's reader; a
        transfer takes its bits' time and then pends interrupt ``irq`` (create it first)."""
        self.kernel.interrupt(irq)                 # a KeyError names an interrupt not created
        return I2cMaster(devices, self.kernel.schedule_hardware, lambda: self.kernel.now_ns,
                         lambda: self.kernel.pend_interrupt(irq), speed_hz)

    def send_frame(self, can_id: int, data: bytes, extended: bool = False) -> None:
        """Queue a data frame in the controller's transmit buffers (``CAN_Send``)."""
        self.can.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=extended,
                                  timestamp=self.kernel.now_ns / 1e9))

    def send_signals(self, message: str, signals: dict[str, Any]) -> None:
        """Encode ``message`` by the board's DBC and queue it."""
        if self.codec is None:
            raise ValueError(f"{type(self).__name__} has no dbc: set the class attribute dbc")
        self.can.send(self.codec.encode(message, signals, timestamp=self.kernel.now_ns / 1e9))

    # -------------------------------------------------------------- the participant
    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        k = self.kernel
        for env in inbox:
            if env.kind == CAN:
                k.schedule_hardware(env.t_ns, self._frame_arrives(env))
            elif env.kind == SIGNAL and self._reading_now(env):
                self.on_reading(env.payload[1])    # the sample a waiting read asked for
                k.input_sampled(env.t_ns)
            else:
                self.malformed.drop("envelope", env.t_ns, f"a {env.kind} envelope the board has no input for")
        reached = k.run_until(t_end_ns)
        k.trace.clear()               # a board of one's own keeps no kernel trace file
        pins = [Envelope(t, SIGNAL, [name, value]) for t, name, value in self._pin_changes]
        self._pin_changes = []
        return Step(pins + self.bus.take_outbox(), reached, k.next_code_ns(), k.sample_wanted_ns)

    def _reading_now(self, env: Envelope) -> bool:
        payload = env.payload
        return (self.reads_passive and isinstance(payload, (list, tuple)) and len(payload) == 2
                and payload[0] == READING and env.t_ns == self.kernel.now_ns)

    def _frame_arrives(self, env: Envelope):
        def arrive() -> None:
            self.bus.deliver(env.t_ns, env.payload)
            self.can.on_frame(self.bus.recv(timeout=0))
            if self._rx_irq is not None:
                self.kernel.pend_interrupt(self._rx_irq)
        return arrive

    def status(self) -> dict[str, Any]:
        return {"t_virtual_s": self.kernel.now_ns / 1e9, "can_rx_overruns": self.can.rx_overruns,
                "tasks": {name: clock.status() for name, clock in self.jobs.items()}, **self.report()}

    def close(self) -> None:
        self.bus.shutdown()
        if self._uart_file is not None:
            self._uart_file.close()

    def _dbc_path(self) -> Path:
        import sys
        path = Path(self.dbc)
        if not path.is_absolute():
            path = Path(sys.modules[type(self).__module__].__file__).parent / path
        return path
