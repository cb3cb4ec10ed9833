"""Distance sensor acquisition (Table 2, priority 3): the eight GP2D02 (§5).

Vin low starts the measurement on all eight sensors at once; the task then
blocks for the conversion and must run the moment it wakes, which is why it has
the kinematic task's priority. It then bit-bangs eight clocks on Vin (about
3 ms of CPU) reading the eight Vout pins after each falling edge, MSB first.

The block is ``delay_ticks`` ticks: vTaskDelay(n) blocks (n−1, n] tick periods,
so 70 ticks at 1 kHz can end after 69.x ms, before the sensor's 70 ms; the
default is 71 (docs/design.md). A byte of 0xFF means the protocol was broken and
the sensor reset (see nodes/psoc/devices/gp2d02_interface.py).
"""

from __future__ import annotations

from nodes.psoc.devices.gp2d02_interface import INVALID, SENSORS
from nodes.rtos import compute, delay


class DistanceTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self):
        fw, st, cfg = self.fw, self.fw.state, self.fw.cfg
        spec = cfg.distance
        job = st.jobs["distance"]
        vin = fw.gp2d02_vin
        while True:
            vin.write(0)                                   # start: all eight sensors measure
            yield compute(spec.start_ns)
            yield delay(spec.delay_ticks)
            job.released(fw.now())                         # the read-out must start at once (§5)
            ready = all(fw.gp2d02_vout(i) for i in range(SENSORS))
            values = [0] * SENSORS
            for _ in range(8):
                vin.write(1)
                yield compute(spec.clock_half_ns)
                vin.write(0)
                yield compute(spec.clock_half_ns)
                for i in range(SENSORS):
                    values[i] = (values[i] << 1) | fw.gp2d02_vout(i)
            vin.write(1)                                   # end of the cycle: Vin idles high
            yield compute(spec.finish_ns)
            if not ready:
                values = [INVALID] * SENSORS
            st.ranges_raw = values
            st.range_cycles += 1
            st.range_invalid += sum(v == INVALID for v in values)
            fw.can.send("Ranges", {f"range{i + 1}": v for i, v in enumerate(values)})
            job.completed(fw.now())
            yield delay(spec.idle_ticks)                   # Vin high >= 1.6 ms before the next start
