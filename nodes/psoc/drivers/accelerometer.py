"""Driver of the DE-ACCM5G two-axis accelerometer on the SAR ADC (channels 0 = X, 1 = Y).

``read`` is a kernel-call generator (``ax, ay = yield from driver.read()``): for each
axis select the channel, start a conversion (the ADC samples the plant's voltage of
that instant: ``sample_inputs``) and busy-wait for its end, then remove the zero-g
offset and the sensitivity the firmware is calibrated with.
"""

from __future__ import annotations

from nodes.psoc.peripherals.adc import SarAdc
from nodes.rtos import compute, sample_inputs


class AccelerometerDriver:
    def __init__(self, adc: SarAdc, zero_g_v: float, sensitivity_v_per_g: float) -> None:
        self.adc = adc
        self.zero_g_v = zero_g_v
        self.sensitivity_v_per_g = sensitivity_v_per_g

    def read(self):
        axes = []
        for channel in (0, 1):
            self.adc.select(channel)
            yield sample_inputs()
            self.adc.start_convert()
            yield compute(self.adc.conversion_ns)      # ADC_IsEndConversion(ADC_WAIT_FOR_RESULT)
            volts = self.adc.counts_to_volts(self.adc.get_result16())
            axes.append((volts - self.zero_g_v) / self.sensitivity_v_per_g)
        return axes[0], axes[1]
