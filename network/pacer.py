"""Virtual time held to the wall clock for a paced run, apart from the conductor that
plans the windows (as SimPy keeps ``RealtimeEnvironment`` apart from ``Environment``):
the conductor asks how far it may grant, the pacer answers from the wall clock and
records how far behind it the network is."""

from __future__ import annotations

import time
from typing import Callable

from network.window import NEVER_NS

PACED_AHEAD_NS = 20_000_000       # a paced run grants at most this far past the wall clock
LAG_BUCKET_NS = 20_000            # resolution of the paced-lag percentiles
LAG_BUCKETS = 5_000               # 0..100 ms; larger lags count in the last bucket (and in max)
FALLING_BEHIND_NS = 100_000_000   # a paced run this far behind the wall clock says so, once
PAUSE_S = 0.0002                  # a paced conductor's nap when the wall clock holds it back


def falling_behind(lag_ns: int) -> bool:
    """A paced run this far behind the wall clock cannot keep up (not a moment's hiccup)."""
    return lag_ns > FALLING_BEHIND_NS


def behind_text(speed: float, lag_ns: int, t_ns: int, factor: float) -> str:
    """What the hub's log and the launcher's terminal say, once, of a run that cannot keep up."""
    return (f"cannot keep up with --speed {speed:g}: {lag_ns / 1e9:.3f} virtual s behind the wall clock at "
            f"t={t_ns / 1e9:.3f} s (real-time factor {factor:.2f}); the run goes on, slower")


class Pacer:
    """Keeps virtual time on the wall clock at ``speed`` (None: as fast as possible).

    A paced run never grants further than ``PACED_AHEAD_NS`` past the wall clock's
    virtual instant; the lag is how far the network's commit horizon is behind that
    instant when a round starts (percentiles over the run, resolution 20 µs).
    """

    def __init__(self, speed: float | None, log: Callable[[str], None] | None = None) -> None:
        self.speed = speed
        self._log = log
        self._wall_start = time.monotonic()
        self._virtual_start_ns = 0
        self.lag_ns = 0
        self.max_lag_ns = 0
        self.max_lag_at_ns = 0
        self._lags = [0] * LAG_BUCKETS
        self._warned = False

    def restart(self, t_ns: int) -> None:
        self._wall_start = time.monotonic()
        self._virtual_start_ns = t_ns

    def wall_virtual_ns(self) -> int:
        """The virtual instant the wall clock is at now."""
        return self._virtual_start_ns + int((time.monotonic() - self._wall_start) * self.speed * 1e9)

    def limit_ns(self) -> int:
        return NEVER_NS if self.speed is None else self.wall_virtual_ns() + PACED_AHEAD_NS

    def note(self, horizon_ns: int) -> None:
        """Record the lag of the network's commit horizon behind the wall clock."""
        if self.speed is None:
            return
        lag = max(0, self.wall_virtual_ns() - horizon_ns)
        self.lag_ns = lag
        if lag > self.max_lag_ns:
            self.max_lag_ns, self.max_lag_at_ns = lag, horizon_ns
        self._lags[min(lag // LAG_BUCKET_NS, LAG_BUCKETS - 1)] += 1
        if falling_behind(lag) and not self._warned and self._log is not None:
            self._warned = True
            self._log(behind_text(self.speed, lag, horizon_ns, self.real_time_factor(horizon_ns)))

    def pause(self) -> None:
        """Nothing can be granted before the wall clock moves on: let it, briefly."""
        time.sleep(PAUSE_S)

    def lag_percentiles(self) -> dict[str, float]:
        total = sum(self._lags)
        out = {"samples": total, "max_ms": self.max_lag_ns / 1e6, "max_at_s": self.max_lag_at_ns / 1e9}
        for name, q in (("p50_ms", 0.50), ("p99_ms", 0.99)):
            seen, rank = 0, q * total
            for i, n in enumerate(self._lags):
                seen += n
                if total and seen >= rank:
                    out[name] = (i + 1) * LAG_BUCKET_NS / 1e6   # the bucket's upper edge
                    break
            else:
                out[name] = 0.0
        return out

    def real_time_factor(self, t_ns: int) -> float:
        wall = time.monotonic() - self._wall_start
        return (t_ns - self._virtual_start_ns) / 1e9 / wall if wall > 0 else 0.0
