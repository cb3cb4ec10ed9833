"""The PSoC 5LP's embedded software (§5 of the paper) on the emulated FreeRTOS.

``main()`` does what the C ``main`` of a PSoC Creator project does: start the
peripherals, create the semaphores and the tasks of Table 2, hook the timer
interrupts, and start the scheduler. The tasks read top to bottom like their C
loops; ``yield compute(...)`` is where their execution cost (from the scenario's
task table) is spent.

Released by timer ISRs through binary semaphores (§5):
- kinematic control, priority 3, every T_C: read commands from CAN, Eq. 3–4 and
  Eq. 7 on the odometry pose, publish odometry and wheel speeds;
- motor control, priority 2, every T_M: encoders → odometry (Eq. 2), wheel PI
  loops → PWM duty.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from nodes.psoc.config import PsocConfig
from nodes.psoc.control.kinematic_controller import KinematicPI
from nodes.psoc.control.kinematics import wheel_setpoints
from nodes.psoc.control.odometry import Odometry
from nodes.psoc.control.wheel_controller import WheelPI
from nodes.psoc.drivers.can_link import CanLink
from nodes.psoc.drivers.encoders import EncoderDriver
from nodes.psoc.drivers.motors import MotorDriver
from nodes.rtos import PORT_MAX_DELAY, Kernel, PeriodicTimer, compute, give_from_isr, take

MODES = {"idle": 0, "point": 1, "trajectory": 2, "watchdog_stop": 3}


@dataclass
class SharedState:
    """Variables the tasks share (single writer each, as in the C firmware)."""

    mode: str = "idle"
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wheel_setpoints_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wheel_speeds_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_iterations_since_kinematic: int = 0
    max_motor_iterations_per_kinematic: int = 0
    kinematic_iterations: int = 0
    heartbeat: int = 0
    saturation_scale: float = 1.0
    counters: dict[str, int] = field(default_factory=dict)


class Firmware:
    def __init__(self, kernel: Kernel, config: PsocConfig, motors: MotorDriver,
                 encoders: EncoderDriver, can: CanLink) -> None:
        self.k = kernel
        self.cfg = config
        self.motors = motors
        self.encoders = encoders
        self.can = can
        self.state = SharedState()
        self.odometry = Odometry(config.wheel_radius_m, config.wheel_base_m)
        self.kinematic_pi = KinematicPI(config.kp, config.ki, config.t_c_ns / 1e9)
        self.wheel_pi = [WheelPI(config.wheel_kp, config.wheel_ki, config.battery_v) for _ in range(3)]

    # --- main() ------------------------------------------------------------------
    def main(self) -> None:
        k, cfg = self.k, self.cfg
        kin_sem = k.create_binary_semaphore("sem_kinematic")
        motor_sem = k.create_binary_semaphore("sem_motor")
        for name, sem in (("isr_timer_tc", kin_sem), ("isr_timer_tm", motor_sem)):
            k.create_interrupt(name, nvic_priority=cfg.isr_nvic_priority, handler=self._timer_isr(sem))
        specs = cfg.tasks
        k.create_task("kinematic", specs["kinematic"].priority, body=lambda: self.kinematic_task(kin_sem),
                      stack_bytes=specs["kinematic"].stack_bytes, release=kin_sem)
        k.create_task("motor", specs["motor"].priority, body=lambda: self.motor_task(motor_sem),
                      stack_bytes=specs["motor"].stack_bytes, release=motor_sem)
        PeriodicTimer(k, "timer_tc", period_ns=cfg.t_c_ns, offset_ns=cfg.t_c_ns, isr="isr_timer_tc")
        PeriodicTimer(k, "timer_tm", period_ns=cfg.t_m_ns, offset_ns=cfg.t_m_ns, isr="isr_timer_tm")
        k.start()

    def _timer_isr(self, sem):
        cost = self.cfg.isr_cost_ns

        def isr():
            if cost:
                yield compute(cost)
            yield give_from_isr(sem, yield_from_isr=True)   # portYIELD_FROM_ISR, as §5 describes
        return isr

    # --- tasks -------------------------------------------------------------------
    def kinematic_task(self, sem):
        """Kinematic control (Table 2, priority 3), one iteration per T_C."""
        st = self.state
        while True:
            yield take(sem, PORT_MAX_DELAY)
            self._handle_commands()
            pose = self.odometry.pose
            if st.mode == "point":
                u = self.kinematic_pi.update(st.goal, pose)
                setpoints, st.saturation_scale = wheel_setpoints(
                    pose[2], self.cfg.wheel_base_m, self.cfg.wheel_radius_m, u, self.cfg.wheel_limit_radps)
            else:
                setpoints = (0.0, 0.0, 0.0)
            yield compute(self.cfg.tasks["kinematic"].cost_ns)
            st.wheel_setpoints_radps = setpoints
            st.max_motor_iterations_per_kinematic = max(st.max_motor_iterations_per_kinematic,
                                                        st.motor_iterations_since_kinematic)
            st.motor_iterations_since_kinematic = 0
            st.kinematic_iterations += 1
            self._publish(pose)

    def motor_task(self, sem):
        """Motor (wheel) control (Table 2, priority 2), one iteration per T_M."""
        st = self.state
        period_s = self.cfg.t_m_ns / 1e9
        while True:
            yield take(sem, PORT_MAX_DELAY)
            dphi = self.encoders.read_increments()
            self.odometry.update(dphi)
            speeds = tuple(d / period_s for d in dphi)
            volts = [pi.update(sp, w) for pi, sp, w in zip(self.wheel_pi, st.wheel_setpoints_radps, speeds)]
            yield compute(self.cfg.tasks["motor"].cost_ns)
            for wheel, v in enumerate(volts):
                self.motors.set_voltage(wheel, v)
            st.wheel_speeds_radps = speeds
            st.motor_iterations_since_kinematic += 1

    # --- helpers -----------------------------------------------------------------
    def _handle_commands(self) -> None:
        st = self.state
        for name, signals in self.can.poll():
            if name == "GoalPose":
                st.goal = (signals["x"], signals["y"], signals["theta"])
                if st.mode != "point":
                    self.kinematic_pi.reset()
                st.mode = "point"
            elif name == "Stop":
                st.mode = "idle"
                self.kinematic_pi.reset()

    def _publish(self, pose: tuple[float, float, float]) -> None:
        st = self.state
        x, y, theta = pose
        self.can.send("OdometryPose", {"x": _clamp16(x), "y": _clamp16(y), "theta": _clamp16(theta),
                                       "seq": st.kinematic_iterations % 65536})
        w = st.wheel_speeds_radps
        self.can.send("WheelSpeeds", {"wheel1": w[0], "wheel2": w[1], "wheel3": w[2]})
        if st.kinematic_iterations % 2 == 0:        # 100 ms, the DBC cycle time
            st.heartbeat = (st.heartbeat + 1) % 256
            self.can.send("PsocStatus", {"mode": MODES[st.mode], "watchdog_tripped": 0,
                                         "heartbeat": st.heartbeat, "deadline_misses": 0,
                                         "cpu_load": 0, "can_rx_errors": min(self.can.rx_errors, 65535)})

    def status(self) -> dict[str, Any]:
        st = self.state
        x, y, theta = self.odometry.pose
        return {"mode": st.mode, "goal": st.goal, "odometry": {"x_m": x, "y_m": y, "theta_rad": theta},
                "wheel_setpoints_radps": st.wheel_setpoints_radps, "wheel_speeds_radps": st.wheel_speeds_radps,
                "kinematic_iterations": st.kinematic_iterations,
                "max_motor_iterations_per_kinematic": st.max_motor_iterations_per_kinematic,
                "saturation_scale": st.saturation_scale, "can_rx_errors": self.can.rx_errors}


def _clamp16(value: float) -> float:
    """Odometry outside the frame's ±32.767 range is reported at the limit, not as an error."""
    return max(-32.768, min(32.767, value))
