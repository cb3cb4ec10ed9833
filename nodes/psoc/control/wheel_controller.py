"""The low-level loop of §4.3: a discrete PI per wheel (Ribeiro 2010/2011).

Units (the paper gives only the numbers kp = 0.239, ki = 0.051): the error is the
wheel shaft speed in rad/s, measured from the quadrature decoder over one T_M;
the output is the mean motor voltage in volts, turned into PWM duty by the motor
driver (duty = |u| / V_bat). ``ki`` multiplies the sum of errors (per sample, so
its continuous-time equivalent is ki / T_M = 5.1 V/rad). The integral stops
growing while the output is saturated, so a long saturation does not wind it up.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class WheelPI:
    kp: float
    ki: float
    limit: float
    integral: float = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, setpoint: float, measured: float, low: float | None = None, high: float | None = None) -> float:
        """One T_M sample; the output is clamped to ``[low, high]`` (default ±limit), and the
        integral does not grow while it is clamped, whoever set the bound."""
        low = -self.limit if low is None else low
        high = self.limit if high is None else high
        error = setpoint - measured
        candidate = self.integral + error
        output = self.kp * error + self.ki * candidate
        if low <= output <= high:
            self.integral = candidate          # conditional integration: no wind-up
        else:
            output = max(low, min(high, output))
        return output
