"""Devantech CMPS03 magnetic compass: bearing and I2C register file (reference §4).

Bearing: clockwise from magnetic north, bearing = (ψ₀ − θ) mod 360° with θ the
math heading (counter-clockwise); plus a fixed offset (accuracy 3–4°) and white
noise, truncated to the 0.1° resolution. A new bearing is measured every
update_period_ns (PWM cycle 66–102 ms → 10–15 Hz); between updates the registers
hold the last one.

Register file (16 bytes, read like a 24C04: register number, repeated start, read):
0 revision · 1 bearing byte 0–255 · 2,3 bearing word 0–3599 high byte first ·
4–7 raw KMZ51 sensor 1/2 differences, 8–11 calibrated, all int16 high first [A] ·
12, 13 read 0 (lm_sensors detection) · 14 unused (0) · 15 calibrate command.
"""

from __future__ import annotations

import math

from plant.params import Cmps03

REGISTER_COUNT = 16
CALIBRATE_REGISTER = 15


def bearing_deg(theta: float, north_bearing_deg: float) -> float:
    """(ψ₀ − θ) mod 360° in degrees, θ in radians counter-clockwise."""
    return (north_bearing_deg - math.degrees(theta)) % 360.0


def _int16(value: int) -> bytes:
    return (value & 0xFFFF).to_bytes(2, "big")


class Compass:
    def __init__(self, p: Cmps03, rng):
        self.p = p
        self._rng = rng
        self.bearing_decideg = 0
        self.measured_at_ns = -1
        self.next_update_ns = 0
        self.calibrate = 0
        self._raw = (0, 0)
        self._registers = self._register_file()

    def measure(self, t_ns: int, theta: float) -> None:
        """A new bearing from the true heading θ at time t."""
        p = self.p
        noise = p.noise_deg * self._rng.standard_normal() if p.noise_deg > 0.0 else 0.0
        bearing = (bearing_deg(theta, p.north_bearing_deg) + p.offset_deg + noise) % 360.0
        steps = math.floor(bearing / p.resolution_deg + 1e-9)
        self.bearing_decideg = int(round(steps * p.resolution_deg * 10.0)) % 3600
        psi = math.radians(self.bearing_decideg / 10.0)
        self._raw = (int(round(p.raw_amplitude * math.cos(psi))), int(round(p.raw_amplitude * math.sin(psi))))
        self.measured_at_ns = t_ns
        self.next_update_ns = t_ns + p.update_period_ns
        self._registers = self._register_file()

    def bearing_byte(self) -> int:
        """Register 1: 0–255 for a full circle."""
        return self.bearing_decideg * 256 // 3600

    def registers(self) -> bytes:
        """The 16-byte register file as the I2C master reads it now."""
        return self._registers

    def _register_file(self) -> bytes:
        raw = _int16(self._raw[0]) + _int16(self._raw[1])
        out = bytes([self.p.revision, self.bearing_byte()]) + self.bearing_decideg.to_bytes(2, "big")
        out += raw + raw + bytes([0, 0, 0, self.calibrate & 0xFF])
        assert len(out) == REGISTER_COUNT
        return out

    def write(self, register: int, value: int) -> None:
        """An I2C write: only the calibrate register (15) is writable; others are ignored."""
        if register == CALIBRATE_REGISTER:
            self.calibrate = value & 0xFF
            self._registers = self._register_file()
