"""The synchronization clock: the only code in dataflow that reads a wall clock.

It decides the *horizon*, the last tick the executors may run:

- ``sim``: lockstep as fast as possible.  The horizon stays ``window`` ticks ahead of the slowest
  process, which bounds buffering without a barrier per tick (the ticks themselves ride on the
  data, see :mod:`dataflow.executor`).
- ``realtime``: tick k is released at ``start + k * period / speed`` of the wall clock; a tick that
  completes after its deadline (the release of the next tick) is an overrun, counted, reported at
  the end and recorded (``clock/overrun``).  A late clock keeps its schedule: the ticks behind are
  released at once, so the run catches up rather than drifting.  How late each tick was
  released (the clock's own lateness: a busy process, the OS waking it late) and how long after
  its release each tick completed (its response time; an overrun is a response past the period)
  are kept as histograms of 10 us bins, reported at the end as percentiles (:class:`Lateness`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

__all__ = ["Clock", "wall_ns", "monotonic_ns", "Overruns", "Lateness"]


def wall_ns() -> int:
    """Wall-clock time [ns since the epoch] (run ids, file names, log metadata)."""
    return time.time_ns()


def monotonic_ns() -> int:
    return time.monotonic_ns()


def sleep_until(deadline_ns: int) -> None:
    d = deadline_ns - time.monotonic_ns()
    if d > 0:
        time.sleep(d / 1e9)


@dataclass
class Overruns:
    count: int = 0
    worst_ns: int = 0
    events: list = field(default_factory=list)   # (tick, late_ns), the first ones

    def add(self, tick: int, late_ns: int) -> None:
        self.count += 1
        self.worst_ns = max(self.worst_ns, late_ns)
        if len(self.events) < 10_000:
            self.events.append((tick, late_ns))


class Lateness:
    """A histogram of durations in 10 us bins (bounded memory however long the run)."""

    BIN_NS = 10_000

    def __init__(self) -> None:
        self.bins: dict[int, int] = {}
        self.count = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        b = max(0, ns) // self.BIN_NS
        self.bins[b] = self.bins.get(b, 0) + 1
        self.count += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def quantile_ms(self, q: float) -> float:
        """The upper edge of the bin holding the q-quantile [ms] (0 for no samples)."""
        if not self.count:
            return 0.0
        rank, seen = q * self.count, 0
        for b in sorted(self.bins):
            seen += self.bins[b]
            if seen >= rank:
                return min((b + 1) * self.BIN_NS, self.max_ns) / 1e6
        return self.max_ns / 1e6

    def summary(self) -> dict[str, float]:
        return {"p50_ms": self.quantile_ms(0.5), "p99_ms": self.quantile_ms(0.99),
                "p999_ms": self.quantile_ms(0.999), "max_ms": self.max_ns / 1e6, "ticks": self.count}


class Clock:
    """Horizon keeper for one run."""

    def __init__(self, mode: str, period_ns: int, n_ticks: int, *, speed: float = 1.0, window: int = 256):
        if mode not in ("sim", "realtime"):
            raise ValueError(f"unknown clock mode {mode!r}")
        self.mode = mode
        self.period_ns = period_ns
        self.n_ticks = n_ticks
        self.speed = speed
        self.window = window
        self.start_ns: int | None = None
        self.released = -1
        self.overruns = Overruns()
        self.release_late = Lateness()    # realtime: now - scheduled release, as each tick is released
        self.response = Lateness()        # realtime: completion - scheduled release
        self._checked = -1     # realtime: last tick whose deadline was checked
        self.paused = False
        self._anchor_tick = 0  # realtime: release_time(k) = start + (k - anchor) * period / speed
        self.rebases: list[tuple[int, int]] = []   # (from tick, new start_ns) asked by seek
        self._no_deadline = -1   # realtime: ticks up to this one were released by step(), not the clock

    @property
    def realtime(self) -> bool:
        return self.mode == "realtime"

    def start(self) -> None:
        self.start_ns = time.monotonic_ns()

    def release_time(self, tick: int) -> int:
        assert self.start_ns is not None
        return self.start_ns + int((tick - self._anchor_tick) * self.period_ns / self.speed)

    # ----- player controls -----------------------------------------------------------------
    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        if self.paused and self.start_ns is not None:
            self._reanchor()
        self.paused = False

    def step(self, n: int = 1) -> None:
        """While paused: release ``n`` more ticks (stepped ticks have no deadline)."""
        self.paused = True
        self.released = min(self.released + n, self.n_ticks - 1)
        self._no_deadline = max(self._no_deadline, self.released)

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.speed = float(speed)
        if self.start_ns is not None:
            self._reanchor()

    def seek(self, t_ns: int) -> tuple[int, int]:
        """From the next unreleased tick on, simulation time restarts at ``t_ns``."""
        k0 = self.released + 1
        self.rebases.append((k0, t_ns - k0 * self.period_ns))
        return k0, t_ns

    def _reanchor(self) -> None:
        # the next tick is due now: no burst of catch-up ticks after a pause or a speed change
        self._anchor_tick = self.released + 1
        self.start_ns = time.monotonic_ns()
        self._checked = max(self._checked, self.released)

    def horizon(self, progress: int) -> int:
        """The last tick that may run, given that every process completed ``progress``."""
        if self.paused:
            return self.released
        if self.mode == "sim":
            h = progress + self.window
        else:
            now = time.monotonic_ns()
            h = self.released
            while h + 1 < self.n_ticks and (due := self.release_time(h + 1)) <= now:
                h += 1
                self.release_late.add(now - due)
        self.released = min(max(self.released, h), self.n_ticks - 1)
        return self.released

    def state(self) -> dict:
        return {"paused": self.paused, "speed": self.speed, "released_tick": self.released,
                "mode": self.mode, "overruns": self.overruns.count}

    def next_release_ns(self) -> int | None:
        """Realtime: when the next tick is due (monotonic ns); None when all are released."""
        if self.paused or self.mode != "realtime" or self.released + 1 >= self.n_ticks:
            return None
        return self.release_time(self.released + 1)

    def wait_next(self, timeout_s: float | None = None) -> None:
        nxt = self.next_release_ns()
        if nxt is None:
            return
        if timeout_s is not None:
            nxt = min(nxt, time.monotonic_ns() + int(timeout_s * 1e9))
        sleep_until(nxt)

    def completed(self, progress: int, done_ns: Callable[[int], int] | None = None) -> list[tuple[int, int]]:
        """Realtime: note that ticks up to ``progress`` are done, each at ``done_ns(tick)`` (when
        the processes say they completed it; default: now); return the new overruns."""
        if self.mode != "realtime" or progress <= self._checked:
            return []
        now = time.monotonic_ns()
        late = []
        for k in range(self._checked + 1, progress + 1):
            if k <= self._no_deadline:
                continue
            at = now if done_ns is None else done_ns(k)
            self.response.add(at - self.release_time(k))
            deadline = self.release_time(k + 1)
            if at > deadline:
                self.overruns.add(k, at - deadline)
                late.append((k, at - deadline))
        self._checked = progress
        return late

    def lateness(self) -> dict[str, dict[str, float]]:
        """Realtime: the percentiles of release lateness and response time ({} in sim mode)."""
        if self.mode != "realtime":
            return {}
        return {"release": self.release_late.summary(), "response": self.response.summary()}

