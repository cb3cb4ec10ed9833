"""Maxon 16 CPT quadrature encoder on the motor shaft, decoded ×4 (reference §2, §5).

The plant keeps the wheel angle φ (rad) exactly; the counts the PSoC QuadDec would
accumulate are floor(φ · N · CPT · 4 / 2π) = floor(φ · 1216 / 2π). The helpers here
give the A/B channel levels for a count and the wrap of the QuadDec counter width.
"""

from __future__ import annotations

import math

# x4 decoding: the (A, B) levels at counts 0, 1, 2, 3 (mod 4); A leads B for +counts
_AB_SEQUENCE = ((0, 0), (1, 0), (1, 1), (0, 1))


def counts_per_wheel_turn(counts_per_turn: int, decoding: int, ratio: float) -> int:
    """CPT · decoding · N: 16 · 4 · 19 = 1216 for the AxeBot."""
    return int(round(counts_per_turn * decoding * ratio))


def count_of(angle_rad: float, per_turn: int) -> int:
    """Cumulative signed count for the wheel angle (edge-aligned at φ = 0)."""
    return math.floor(angle_rad * per_turn / (2.0 * math.pi))


def ab_levels(count: int) -> tuple[int, int]:
    """Levels of channels A and B at a count (quadrature, ×4 decoded)."""
    return _AB_SEQUENCE[count % 4]


def wrap_unsigned(count: int, bits: int) -> int:
    """The count as an unsigned counter of the given width."""
    return count % (1 << bits)


def wrap_signed(count: int, bits: int) -> int:
    """The count as a two's-complement counter of the given width (QuadDec_GetCounter)."""
    half = 1 << (bits - 1)
    return (count + half) % (1 << bits) - half


def decode_step(prev_ab: tuple[int, int], ab: tuple[int, int]) -> int:
    """±1 for one valid quadrature transition, 0 for none; ValueError for a skipped state."""
    i, j = _AB_SEQUENCE.index(prev_ab), _AB_SEQUENCE.index(ab)
    delta = (j - i) % 4
    if delta == 2:
        raise ValueError(f"quadrature state skipped: {prev_ab} -> {ab}")
    return {0: 0, 1: 1, 3: -1}[delta]
