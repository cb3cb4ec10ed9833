"""Motor (wheel) control (Table 2, priority 2): the low-level loop, once per T_M.

Encoder increments over the period give the wheel speeds and, through Eq. 2,
the odometry; three discrete PI loops turn set-point errors into motor volts and
PWM duty. After a watchdog stop the bridges brake and the loops reset.
"""

from __future__ import annotations

from nodes.rtos import PORT_MAX_DELAY, compute, take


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
            stopped = st.mode == "watchdog_stop"
            if stopped:
                for pi in fw.wheel_pi:
                    pi.reset()
            else:
                volts = [pi.update(sp, w) for pi, sp, w in zip(fw.wheel_pi, st.wheel_setpoints_radps, speeds)]
            yield compute(cfg.tasks["motor"].cost_ns)
            if stopped:
                fw.motors.brake()
            else:
                for wheel, v in enumerate(volts):
                    fw.motors.set_voltage(wheel, v)
            st.wheel_speeds_radps = speeds
            st.motor_iterations_since_kinematic += 1
            job.completed(fw.now())
