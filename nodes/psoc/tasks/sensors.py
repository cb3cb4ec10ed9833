"""Compass and accelerometer acquisition (Table 2, priority 1 each).

Compass: every ``period`` a register read of the CMPS03 over I2C; the task blocks on
the I2C interrupt's semaphore while the transfer runs. Accelerometer: every
``period`` two SAR conversions of the DE-ACCM5G. Both are delay_until loops,
released by the tick.
"""

from __future__ import annotations

from nodes.psoc.tasks.shared import periodic_jobs
from nodes.rtos import compute, take


class CompassTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self, i2c_done):
        fw, spec = self.fw, self.fw.cfg.compass

        def body():
            st = fw.state
            yield from fw.compass.start_bearing_read()
            finished = yield take(i2c_done, spec.timeout_ticks)
            yield compute(spec.cost_ns)
            bearing = fw.compass.bearing_deg() if finished else None
            if bearing is None:
                st.compass_nacks += 1
            else:
                st.bearing_deg = bearing
                st.compass_reads += 1
        return periodic_jobs(fw, "compass", spec.period_ticks, body)


class AccelerometerTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self):
        fw, spec = self.fw, self.fw.cfg.accelerometer

        def body():
            axes = yield from fw.accelerometer.read()
            yield compute(spec.cost_ns)
            fw.state.accel_g = axes
            fw.state.accel_reads += 1
        return periodic_jobs(fw, "accelerometer", spec.period_ticks, body)
