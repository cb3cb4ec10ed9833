"""Compass and accelerometer acquisition (Table 2, priority 1 each).

Compass: every ``period`` a register read of the CMPS03 over I2C (bearing word,
registers 2–3, high byte first; 0–3599 for 0–359.9°); the task blocks on the I2C
interrupt's semaphore while the transfer runs. Accelerometer: every ``period``
two SAR conversions (X, Y channels of the DE-ACCM5G), zero-g offset and
sensitivity removed. Both are delay_until loops: released by the tick.
"""

from __future__ import annotations

from nodes.psoc.peripherals.i2c import ACK
from nodes.rtos import DelayUntilRef, compute, delay_until, take

CMPS03_ADDRESS = 0x60          # 0xC0 write / 0xC1 read
BEARING_REGISTER = 2


class CompassTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self, i2c_done):
        fw, st, spec = self.fw, self.fw.state, self.fw.cfg.compass
        job = st.jobs["compass"]
        wake = DelayUntilRef(0)
        while True:
            yield delay_until(wake, spec.period_ticks)
            job.released(fw.now())
            fw.i2c.start_read(CMPS03_ADDRESS, BEARING_REGISTER, 2)
            finished = yield take(i2c_done, spec.timeout_ticks)
            yield compute(spec.cost_ns)
            if finished and fw.i2c.status == ACK:
                word = (fw.i2c.data[0] << 8) | fw.i2c.data[1]
                st.bearing_deg = word / 10.0
                st.compass_reads += 1
            else:
                st.compass_nacks += 1
            job.completed(fw.now())


class AccelerometerTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self):
        fw, st, spec = self.fw, self.fw.state, self.fw.cfg.accelerometer
        job = st.jobs["accelerometer"]
        adc = fw.adc
        wake = DelayUntilRef(0)
        while True:
            yield delay_until(wake, spec.period_ticks)
            job.released(fw.now())
            axes = []
            for channel in (0, 1):
                adc.select(channel)
                adc.start_convert()
                yield compute(adc.conversion_ns)           # ADC_IsEndConversion(ADC_WAIT_FOR_RESULT)
                volts = adc.counts_to_volts(adc.get_result16())
                axes.append((volts - spec.zero_g_v) / spec.sensitivity_v_per_g)
            yield compute(spec.cost_ns)
            st.accel_g = (axes[0], axes[1])
            st.accel_reads += 1
            job.completed(fw.now())
