"""Run a VehicleSim in real time: fixed rate, absolute deadlines, one status line per second.

The loop period is 1/rate_hz in whole microseconds (the firmware keeps its own substep
grid inside VehicleSim.step; a period that is a multiple of the substep, e.g. the default
100 Hz with 10 ms substeps, avoids split plant pieces). Deadlines are
absolute (next += period); when the process falls behind, the missed periods are
counted and the plant is advanced over all of them in one step (its sim time keeps up
with wall time, no burst of catch-up iterations). This is the only place in
firmware_sim that reads a wall clock; lockstep runs never come here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from firmware_sim.vehicle import VehicleSim


@dataclass(slots=True)
class RealtimeStats:
    """Loop counters of a real-time run: iterations, missed periods, worst lateness [s]."""

    cycles: int = 0
    missed: int = 0
    worst_late_s: float = 0.0
    period_s: float = 0.0


MAX_RATE_HZ = 1000.0
"""Highest real-time loop rate [Hz]."""


def loop_period_s(sim: Any, rate_hz: float) -> float:
    """The loop period [s] for rate_hz (1 .. MAX_RATE_HZ): 1/rate in whole microseconds."""
    if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= MAX_RATE_HZ):
        raise ValueError(f"rate = {rate_hz!r} Hz: expected 1 .. {MAX_RATE_HZ:g} Hz "
                         f"(the firmware substep is {sim.h_s} s)")
    return round(1e6 / rate_hz) * 1e-6


def status_line(sim: VehicleSim, stats: RealtimeStats) -> str:
    """One-line status: sim time, state, pose, speed, dock, frame counters, missed cycles."""
    t = sim.truth
    s = sim.stats()
    return (
        f"t={t.t_s:7.1f}s state={t.state.name:<8} x={t.x_m:+7.3f} y={t.y_m:+7.3f} "
        f"yaw={math.degrees(t.yaw_rad):+7.1f}deg v={t.v_mps:+6.3f}m/s "
        f"docked={int(t.docked)} tx={s['frames_sent']} rx={s['frames_received']} "
        f"cmd_ok={s['commands_accepted']} cmd_bad={s['commands_rejected']} "
        f"wd={s['watchdog_trips']} tx_err={s['tx_errors']} missed={stats.missed}"
    )


def run_realtime(
    sim: Any,
    rate_hz: float,
    should_stop: Callable[[], bool],
    *,
    status_every_s: float = 1.0,
    emit: Callable[[str], None] = print,
    duration_s: float | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    status: Callable[[Any, RealtimeStats], str] = status_line,
) -> RealtimeStats:
    """Step `sim` at rate_hz until should_stop() (or duration_s [s] of sim time); return stats.

    `sim` is a VehicleSim or any vehicle with step(dt_s), t_s and h_s (MavlinkVehicle), whose
    one-line status `status(sim, stats)` is emitted every status_every_s [s] of sim time.
    """
    period = loop_period_s(sim, rate_hz)
    stats = RealtimeStats(period_s=period)
    next_deadline = clock() + period
    next_status = status_every_s
    while not should_stop():
        if duration_s is not None and sim.t_s >= duration_s - 1e-9:
            break
        now = clock()
        if now < next_deadline:
            sleep(min(next_deadline - now, 0.02))
            continue
        late = now - next_deadline
        k = 1 + int(late // period)
        stats.missed += k - 1
        stats.worst_late_s = max(stats.worst_late_s, late)
        sim.step(k * period)
        stats.cycles += 1
        next_deadline += k * period
        if sim.t_s >= next_status - 1e-9:
            emit(status(sim, stats))
            while next_status <= sim.t_s + 1e-9:
                next_status += status_every_s
    return stats
