"""Motor (wheel) control (Table 2, priority 2): the low-level loop, once per T_M.

Encoder increments over the period give the wheel speeds and, through Eq. 2,
the odometry; three discrete PI loops turn set-point errors into motor volts and
PWM duty, each through the wheel-speed governor (``control/safety.py``), so no gain
drives a wheel past ``wheel_limit_radps``. With no motion command (idle, after Stop)
and after a watchdog stop the bridges brake and the loops reset: the wheels come to rest.
"""

from __future__ import annotations

from nodes.psoc.control.safety import voltage_window
from nodes.rtos import PORT_MAX_DELAY, compute, take

BRAKED_MODES = ("idle", "watchdog_stop")


class MotorTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self, sem):
        fw, st, cfg = self.fw, self.fw.state, self.fw.cfg
        job = st.jobs["motor"]
        period_s = cfg.t_m_ns / 1e9
        while True:
            yield take(sem, PORT_MAX_DELAY)
            dphi = yield from fw.encoders.read_increments()
            fw.odometry.update(dphi)
            speeds = tuple(d / period_s for d in dphi)
            stopped = st.mode in BRAKED_MODES
            if stopped:
                for pi in fw.wheel_pi:
                    pi.reset()
            else:
                volts = [pi.update(sp, w, *voltage_window(w, w_prev, cfg.wheel_limit_radps, cfg.limits, cfg.battery_v))
                         for pi, sp, w, w_prev in zip(fw.wheel_pi, st.wheel_setpoints_radps, speeds,
                                                      st.wheel_speeds_radps)]
            yield compute(cfg.tasks["motor"].cost_ns)
            if stopped:
                fw.motors.brake()
            else:
                for wheel, v in enumerate(volts):
                    fw.motors.set_voltage(wheel, v)
            st.wheel_speeds_radps = speeds
            st.motor_iterations_since_kinematic += 1
            job.completed(fw.now())
