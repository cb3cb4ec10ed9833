"""Sharp GP2D02 infrared rangers: distance → 8-bit byte (reference §3).

The curve (``Gp2d02`` parameters, axebot/scenarios/base/plant.toml):

* fold_distance ≤ L ≤ max_range (10–80 cm specified): D = a + b/(L_cm + c), the fit
  48.7 + 2582/(L_cm + 4.6) to the HC08 table (rms 2.0, max 4.2 counts).
* L > max_range: straight on from D(80 cm) through the HC08 point 120 cm → 55,
  never below the no-target value (about 50); no wall at all reads the no-target value.
* L < fold_distance (≈8 cm): triangulation folds back, linearly from D(fold) down to
  the contact value at 0 cm, so a very near object looks far.
* Noise: Gaussian, σ = noise_near below noise_near_cm, rising linearly to noise_far at
  max_range; the byte is rounded and clipped to 0..255.

A reading is latched when the firmware pulls Vin low; the 8 clocks shift that byte
out MSB first (the PSoC peripheral does the timing).
"""

from __future__ import annotations

import math

from plant.arena import Arena
from plant.params import Gp2d02


def curve(l_cm: float, p: Gp2d02) -> float:
    """The noise-free output (counts, unclipped) at distance L (cm); inf → no target."""
    if math.isinf(l_cm):
        return float(p.no_target_value)
    if l_cm < p.fold_distance_cm:
        peak = p.curve_offset + p.curve_gain / (p.fold_distance_cm + p.curve_shift_cm)
        return p.contact_value + (peak - p.contact_value) * max(l_cm, 0.0) / p.fold_distance_cm
    if l_cm <= p.max_range_cm:
        return p.curve_offset + p.curve_gain / (l_cm + p.curve_shift_cm)
    edge = p.curve_offset + p.curve_gain / (p.max_range_cm + p.curve_shift_cm)
    slope = (p.far_value - edge) / (p.far_distance_cm - p.max_range_cm)
    return max(float(p.no_target_value), edge + slope * (l_cm - p.max_range_cm))


def noise_sigma(l_cm: float, p: Gp2d02) -> float:
    """σ (counts) of one reading at L (cm)."""
    if l_cm <= p.noise_near_cm:
        return p.noise_near
    if l_cm >= p.max_range_cm:
        return p.noise_far
    frac = (l_cm - p.noise_near_cm) / (p.max_range_cm - p.noise_near_cm)
    return p.noise_near + (p.noise_far - p.noise_near) * frac


def to_byte(value: float) -> int:
    return max(0, min(255, int(round(value))))


class Gp2d02Bank:
    """The eight rangers on the rim: sensor k at body angle mount_angles_deg[k], facing out."""

    def __init__(self, p: Gp2d02, rim_radius: float, rng):
        self.p = p
        self.rim_radius = rim_radius
        self.angles = tuple(math.radians(a) for a in p.mount_angles_deg)
        self.latched = [p.no_target_value] * len(self.angles)
        self.latched_at_ns = [-1] * len(self.angles)
        self.distance_cm = [math.inf] * len(self.angles)
        self._rng = rng

    def __len__(self) -> int:
        return len(self.angles)

    def distance(self, i: int, pose: tuple[float, float, float], arena: Arena) -> float:
        """Distance (cm) from sensor i's face to the wall it points at (inf: none)."""
        x, y, theta = pose
        heading = theta + self.angles[i]
        ox = x + self.rim_radius * math.cos(heading)
        oy = y + self.rim_radius * math.sin(heading)
        return 100.0 * arena.ray(ox, oy, heading)

    def latch(self, i: int, t_ns: int, pose: tuple[float, float, float], arena: Arena) -> int:
        """Start a measurement (Vin low) at t: ray cast, curve, noise → the latched byte."""
        l_cm = self.distance(i, pose, arena)
        value = curve(l_cm, self.p)
        sigma = noise_sigma(l_cm, self.p)
        if sigma > 0.0:
            value += sigma * self._rng.standard_normal()
        self.latched[i] = to_byte(value)
        self.latched_at_ns[i] = t_ns
        self.distance_cm[i] = l_cm
        return self.latched[i]


def distance_cm(byte: int, p: Gp2d02) -> float | None:
    """The distance (cm) a reading stands for, read back through :func:`curve`; None for
    no target (at or below the far tail's end) and for 255, the firmware's invalid reading.

    Only the far side of the fold is read: near objects look far to this sensor as to any
    reader of its bytes (the datasheet's own caveat), so a byte above the curve's peak is
    taken as the fold distance.
    """
    if byte >= 255 or byte <= p.far_value:
        return None
    edge = curve(p.max_range_cm, p)
    if byte < edge:
        return p.max_range_cm + (edge - byte) / (edge - p.far_value) * (p.far_distance_cm - p.max_range_cm)
    length = p.curve_gain / (byte - p.curve_offset) - p.curve_shift_cm
    return max(p.fold_distance_cm, min(p.max_range_cm, length))
