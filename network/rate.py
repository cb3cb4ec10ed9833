"""A token bucket per key in virtual time, for what outsiders may send into a run (tool
frames, CLI inputs): a burst at once, then a rate per virtual second. Virtual, so the
same inputs at the same instants are admitted alike in a replay, whatever the wall clock."""

from __future__ import annotations

from typing import Hashable


class RateGate:
    def __init__(self, rate_per_s: float, burst: int) -> None:
        self.rate_per_s, self.burst = rate_per_s, burst
        self._left: dict[Hashable, tuple[float, int]] = {}      # key -> (tokens, as of t_ns)

    def available(self, key: Hashable, t_ns: int) -> int:
        """How many ``key`` may send at ``t_ns``."""
        return int(self._tokens(key, t_ns))

    def spend(self, key: Hashable, t_ns: int, n: int) -> None:
        """``key`` sent ``n`` (at most what was available) at ``t_ns``."""
        self._left[key] = (self._tokens(key, t_ns) - n, t_ns)

    def admit(self, key: Hashable, t_ns: int) -> bool:
        """One more from ``key`` at ``t_ns``, if the bucket has it."""
        if self.available(key, t_ns) < 1:
            self.spend(key, t_ns, 0)
            return False
        self.spend(key, t_ns, 1)
        return True

    def _tokens(self, key: Hashable, t_ns: int) -> float:
        tokens, since = self._left.get(key, (float(self.burst), t_ns))
        return min(float(self.burst), tokens + (t_ns - since) * self.rate_per_s / 1e9)
