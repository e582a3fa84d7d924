"""Real-time helpers: SCHED_FIFO request (never a crash when not permitted) and GC control.

SCHED_FIFO needs CAP_SYS_NICE or an `rtprio` limit (ulimit -r); without it the request returns a
clear message and the loop runs with normal scheduling. The garbage collector is kept out of the
tick: `gc.freeze()` after start-up moves every start-up object to a permanent generation,
automatic collection is disabled, and `collect_if_idle` runs a young-generation collection only
when the loop has slack before its next deadline.
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RealtimeResult:
    """Outcome of a real-time request: ok, and a message saying what happened and why."""

    ok: bool
    message: str
    previous_policy: int | None = None
    previous_priority: int | None = None


def request_sched_fifo(priority: int = 50) -> RealtimeResult:
    """Ask for SCHED_FIFO at priority (1..99) for this process; report, never raise, if refused."""
    if not (isinstance(priority, int) and 1 <= priority <= 99):
        raise ValueError(f"priority={priority!r}: expected an integer in 1..99")
    if not hasattr(os, "sched_setscheduler"):
        return RealtimeResult(False, "SCHED_FIFO not available on this platform; normal scheduling")
    try:
        prev_policy = os.sched_getscheduler(0)
        prev_prio = os.sched_getparam(0).sched_priority
    except OSError:
        prev_policy, prev_prio = None, None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return RealtimeResult(
            False,
            f"SCHED_FIFO priority {priority} not permitted (needs CAP_SYS_NICE or an rtprio "
            "limit, e.g. `ulimit -r 99` or setcap cap_sys_nice+ep on the interpreter); "
            "running with normal scheduling",
            prev_policy,
            prev_prio,
        )
    except OSError as exc:
        return RealtimeResult(
            False, f"SCHED_FIFO request failed ({exc}); running with normal scheduling",
            prev_policy, prev_prio,
        )
    return RealtimeResult(True, f"SCHED_FIFO priority {priority} granted", prev_policy, prev_prio)


def restore_scheduler(result: RealtimeResult) -> None:
    """Undo a granted request_sched_fifo (back to the previous policy); no-op otherwise."""
    if not result.ok or result.previous_policy is None:
        return
    try:
        os.sched_setscheduler(0, result.previous_policy,
                              os.sched_param(result.previous_priority or 0))
    except OSError:
        pass


class GcGuard:
    """Keeps the garbage collector out of the tick: freeze start-up objects, no automatic GC.

    Use enter() after start-up and exit() at the end (or as a context manager).
    collect_if_idle(slack_s) runs a generation-0 collection when slack_s >= min_slack_s.
    """

    def __init__(self, min_slack_s: float = 0.0005, young_threshold: int = 500) -> None:
        if not min_slack_s >= 0.0:
            raise ValueError(f"min_slack_s={min_slack_s!r}: expected >= 0 s")
        if not (isinstance(young_threshold, int) and young_threshold >= 1):
            raise ValueError(f"young_threshold={young_threshold!r}: expected an integer >= 1")
        self.min_slack_s = float(min_slack_s)
        self.young_threshold = young_threshold
        self.collections = 0
        self._was_enabled = False
        self._active = False

    def enter(self) -> None:
        """Collect once, freeze all surviving objects, disable automatic collection."""
        if self._active:
            return
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._active = True

    def exit(self) -> None:
        """Unfreeze and restore automatic collection as it was before enter()."""
        if not self._active:
            return
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
        self._active = False

    def collect_if_idle(self, slack_s: float) -> bool:
        """Run a young-generation collection if enough garbage piled up and slack_s [s] allows."""
        if not self._active or slack_s < self.min_slack_s:
            return False
        if gc.get_count()[0] < self.young_threshold:
            return False
        gc.collect(0)
        self.collections += 1
        return True

    def __enter__(self) -> GcGuard:
        self.enter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.exit()
