"""PSoC peripherals and drivers at the level the firmware sees them."""

import math

import can
import pytest

from nodes.psoc.drivers.can_link import CanLink
from nodes.psoc.drivers.encoders import EncoderDriver
from nodes.psoc.drivers.motors import MotorDriver
from nodes.psoc.peripherals.can_controller import CanController
from nodes.psoc.peripherals.pwm import PwmBlock
from nodes.psoc.peripherals.quaddec import QuadDec
from nodes.psoc.peripherals.wires import PlantInputs, Wires
from nodes.contract import can_frames as codec
from network.can.node_bus import WindowCanBus
from nodes.rtos.syscalls import SampleInputs


def test_quaddec_wraps_like_a_16_bit_register_and_the_driver_unwraps():
    inputs = PlantInputs(encoder_counts=(32_760, -5, 0))
    dec = [QuadDec(i, inputs, 16) for i in range(3)]
    driver = EncoderDriver(dec, 1216)
    inputs.encoder_counts = (32_770, -5, 1216)
    assert dec[0].get_counter() == -32_766
    read = driver.read_increments()
    assert isinstance(next(read), SampleInputs)     # the read waits for the plant's sample first
    with pytest.raises(StopIteration) as done:
        read.send(None)
    dphi = done.value.value
    assert dphi == pytest.approx((10 * 2 * math.pi / 1216, 0.0, 2 * math.pi))


def test_quaddec_refuses_a_width_the_psoc_has_not():
    with pytest.raises(ValueError, match="8, 16 or 32"):
        QuadDec(0, PlantInputs(), 12)


def test_motor_driver_turns_volts_into_duty_and_direction_signals():
    t = [0]
    wires = Wires(lambda: t[0])
    pins = []
    pwms = [PwmBlock(i, wires, lambda name, v: pins.append((name, v)), 1000) for i in range(3)]
    driver = MotorDriver(pwms, v_bat=7.2)
    t[0] = 5
    driver.set_voltage(1, -3.6)
    driver.set_voltage(2, 100.0)
    out = wires.take_changes()
    assert out[-1] == (5, "bridge", [2, 1.0, 1, False])
    assert (5, "bridge", [1, 0.5, -1, False]) in out
    assert ("psoc.pwm2", -500) in pins


def test_can_rx_fifo_overflow_is_counted_and_bad_frames_are_ignored():
    bus = WindowCanBus("can0", clock=lambda: 0)
    ctrl = CanController(bus, rx_fifo_depth=2)
    link = CanLink(ctrl, clock=lambda: 0)
    good = codec.encode("GoalPose", {"x": 1, "y": 2, "theta": 3})
    ctrl.on_frame(good)
    ctrl.on_frame(can.Message(arbitration_id=0x7FF, data=b"\x01"))   # not in the DBC
    ctrl.on_frame(good)                                              # FIFO full: lost
    assert ctrl.rx_overruns == 1
    frames = link.poll()
    assert frames == [("GoalPose", {"x": 1.0, "y": 2.0, "theta": 3.0})]
    assert link.rx_errors == 1
    bus.shutdown()
