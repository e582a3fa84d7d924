"""Clocks: the only place in dockpilot that reads the time [s].

`Clock` is the seam (DESIGN.md): `now() -> float` [s] and `sleep_until(t_s)`.

- `MonotonicClock`: real time from `time.perf_counter` (monotonic, sub-us resolution), zero at
  construction. `sleep_until` sleeps with `time.sleep` until a short *tail* before the deadline
  and then busy-waits the tail, because the kernel's sleep overshoots by 50-100 us.
- `SimClock`: lockstep simulated time. `sleep_until` never sleeps, it only advances time, so a
  SIL run goes as fast as the CPU allows and is fully deterministic.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Time source of the control loop: now() [s] and sleep_until(t_s) [s]."""

    def now(self) -> float:
        """Current time [s] on this clock."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return once now() >= t_s [s] (immediately if already past)."""
        ...


class MonotonicClock:
    """Real monotonic clock [s] (perf_counter, zero at construction) with a busy-wait tail.

    busy_tail_s: the last part of every wait [s] that is spun instead of slept (0 = pure sleep).
    """

    def __init__(self, busy_tail_s: float = 0.0003) -> None:
        if not (math.isfinite(busy_tail_s) and 0.0 <= busy_tail_s <= 0.01):
            raise ValueError(f"busy_tail_s={busy_tail_s!r}: expected a time in [0, 0.01] s")
        self.busy_tail_s = float(busy_tail_s)
        self._t0 = time.perf_counter()

    def now(self) -> float:
        """Seconds [s] since this clock was created."""
        return time.perf_counter() - self._t0

    def sleep_until(self, t_s: float) -> None:
        """Sleep until t_s [s] minus the tail, then busy-wait until t_s."""
        deadline = t_s + self._t0
        remaining = deadline - time.perf_counter()
        if remaining > self.busy_tail_s:
            time.sleep(remaining - self.busy_tail_s)
        while time.perf_counter() < deadline:
            pass


class SimClock:
    """Lockstep simulated clock [s]: sleep_until(t_s) jumps to t_s, nothing ever sleeps."""

    def __init__(self, t0_s: float = 0.0) -> None:
        if not math.isfinite(t0_s):
            raise ValueError(f"t0_s={t0_s!r}: expected a finite start time [s]")
        self._t_s = float(t0_s)

    def now(self) -> float:
        """Current simulated time [s]."""
        return self._t_s

    def sleep_until(self, t_s: float) -> None:
        """Advance simulated time to t_s [s] (never backwards)."""
        if t_s > self._t_s:
            self._t_s = float(t_s)

    def advance(self, dt_s: float) -> None:
        """Advance simulated time by dt_s >= 0 [s] (e.g. to model compute time in tests)."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s={dt_s!r}: expected a finite time step >= 0 s")
        self._t_s += dt_s
