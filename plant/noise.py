"""Seeded Gaussian noise for the sensors: one independent PCG64 stream per sensor.

``numpy.random.SeedSequence(seed).spawn(n)`` gives the streams; each draws its
standard normals in blocks (a scalar numpy draw costs about 1 µs, a block element a
tenth of that). The sequence of values depends only on the seed and on how many
values the sensor has taken, so the same seed and call sequence give the same run.
"""

from __future__ import annotations

import numpy as np

BLOCK = 1024


class NormalStream:
    def __init__(self, seed_sequence: np.random.SeedSequence):
        self._gen = np.random.Generator(np.random.PCG64(seed_sequence))
        self._block: list[float] = []
        self._next = 0

    def standard_normal(self) -> float:
        """The next N(0, 1) value of this stream."""
        if self._next == len(self._block):
            self._block = self._gen.standard_normal(BLOCK).tolist()
            self._next = 0
        value = self._block[self._next]
        self._next += 1
        return value


def streams(seed: int, count: int) -> list[NormalStream]:
    """``count`` independent streams from one seed."""
    return [NormalStream(s) for s in np.random.SeedSequence(seed).spawn(count)]


def robot_seed(seed: int, robot: int) -> int:
    """Robot ``robot``'s (1-based) plant seed in a world of several: robot 1 keeps the run's
    seed, so a one-robot world draws what a lone plant draws; robot k > 1 gets a 64-bit seed
    hashed from (seed, k) by SeedSequence, so no two robots of a run share a stream."""
    if robot == 1:
        return seed
    return int(np.random.SeedSequence([seed, robot]).generate_state(1, np.uint64)[0])
