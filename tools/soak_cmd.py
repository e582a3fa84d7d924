"""`dockpilot soak`: dock/undock cycles for a long simulated time with noise and random faults.

    dockpilot soak [--sim-time S] [--seed N] [--vehicle diffdrive|ackermann] [--json]

One lockstep run (tools.sil.run_sil with cycles) of `--sim-time` seconds (default 3600: one
simulated hour at 100 Hz). The scenario keeps its sensor noise and gets random faults drawn
from the seed: 2 % frame loss and 0.5 % duplication throughout, and one fault event per minute
on average (a 300 ms outage, a 0.5 s bus-off, a 2 s dock blackout, a 1 s frozen encoder or
gyro). Each cycle charges DOCKED_HOLD_S on the dock before it undocks (the lowest battery
voltage is reported). Checked at the end (exit 0 only if every check holds):

- memory: the live heap (tools.soak_memory.heap_reading: pymalloc blocks + malloc'd bytes, after
  gc.collect()) at the end of the run exceeds the one at the end of the warm-up by at most
  MEMORY_LIMIT_B; tracemalloc runs only in two windows (right after the warm-up, at the end)
  that give the precise growth there and its top allocation sites (docs/reliability.md, Soak);
- queue bounds: per tick at most MAX_FRAMES_PER_READ frames of a stream reach the controller,
  and the fault injector's in-flight queues stay below MAX_PENDING;
- counter consistency: every frame the emulator offered is accounted for (lost, dropped,
  delivered, in flight), every frame it sent was classified by the controller's E2E receiver,
  every command the controller sent reached the emulator (but the last tick's);
- every cycle docked and undocked, or stopped safely: a reason, the vehicle standing, and a
  fault event active in that cycle (a stop without one is an unexplained failure).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from tools.soak_memory import HeapReading, TraceWindow, heap_reading, heap_reading_available
from tools.usage import UsageError

MEMORY_LIMIT_B = 1_000_000
"""Allowed growth of the live heap after the warm-up [bytes]."""
WARMUP_S = 120.0
"""Simulated warm-up before the memory baseline [s] (capped at a tenth of the run)."""
TRACE_WINDOW_S = 60.0
"""Length of each tracemalloc window [simulated s] (a twentieth of a shorter run), after a
burn-in of half that length."""
END_MARGIN_S = 0.5
"""The final memory reading is taken this long before the run's end [simulated s]."""
PENDING_PERIOD_S = 1.0
"""How often the fault injector's in-flight queues and the battery are sampled [simulated s]."""
DOCKED_HOLD_S = 5.0
"""Time on the dock (charging) before each undock [s]: the default battery charges 5x as fast
as it drains, so 5 s recharge what about 25 s of driving used; a cycle drives about 11 s. With
1 s the battery ran low after about 35 simulated minutes (docs/reliability.md, Soak)."""
MAX_FRAMES_PER_READ = 8
"""Frames of one stream a single read may deliver (100 Hz streams: 1 or 2 per 10 ms tick)."""
MAX_PENDING = 64
"""Frames the fault injector may hold in flight (delayed / held back) in one direction."""
EVENT_KINDS = ("outage", "busoff", "dock_blackout", "freeze=encoder", "freeze=imu")
EVENT_DURATION_S = {"outage": 0.3, "busoff": 0.5, "dock_blackout": 2.0, "freeze=encoder": 1.0,
                    "freeze=imu": 1.0}


def random_faults(seed: int, sim_time_s: float) -> tuple[str, list[tuple[float, float, str]]]:
    """A fault SPEC for the soak and its events (start [s], end [s], kind), drawn from seed."""
    rng = np.random.default_rng([seed, 0x50A])
    parts = ["loss=0.02", "dup=0.005"]
    events = []
    t = float(rng.uniform(20.0, 60.0))
    while t < sim_time_s - 5.0:
        kind = EVENT_KINDS[int(rng.integers(len(EVENT_KINDS)))]
        dur = EVENT_DURATION_S[kind]
        t0 = round(t, 2)
        if kind.startswith("freeze="):
            parts.append(f"freeze={kind.split('=')[1]}@{t0}:{dur}")
        else:
            parts.append(f"{kind}={t0}:{dur}")
        events.append((t0, t0 + dur, kind))
        t += float(rng.exponential(60.0)) + dur + 5.0
    return ",".join(parts), events


Probe = Callable[[float, Any, Any, Any], None]
"""run_sil's probe hook: (t_s, measurements, step_output, truth) every tick."""


class MemoryPlan(NamedTuple):
    """When the soak reads memory [simulated s]: the whole-run readings at warmup_s and end_s,
    trace window 1 right after the warm-up and trace window 2 ending at end_s."""

    warmup_s: float
    end_s: float
    burn_in_s: float
    window_s: float

    @classmethod
    def for_run(cls, sim_time_s: float) -> MemoryPlan:
        """The plan of a run of sim_time_s [s] (windows scaled down in short runs)."""
        window_s = min(TRACE_WINDOW_S, sim_time_s / 20.0)
        return cls(min(WARMUP_S, 0.1 * sim_time_s), sim_time_s - END_MARGIN_S,
                   0.5 * window_s, window_s)

    def events(self) -> list[tuple[float, str]]:
        """(time [s], action) in time order."""
        w, b, n, e = self.warmup_s, self.burn_in_s, self.window_s, self.end_s
        return [(0.5 * w, "all_start"), (w, "heap_start"), (w, "w1_start"), (w + b, "w1_base"),
                (w + b + n, "w1_end"), (e - b - n, "w2_start"), (e - n, "w2_base"),
                (e, "w2_end"), (e, "heap_end")]


class SoakMonitor:
    """run_sil hooks: per-tick queue bounds; memory readings and trace windows on a schedule."""

    def __init__(self, plan: MemoryPlan) -> None:
        self.plan = plan
        self.vehicle: Any = None
        self.link: Any = None
        self.max_frames_per_read = 0
        self.max_pending = 0
        self.min_battery_v = math.inf
        self.heap: list[HeapReading] = []
        self.whole_run_traced = not heap_reading_available()
        self.windows = {"w1": TraceWindow("after warm-up"), "w2": TraceWindow("end of run")}
        self._events = plan.events()
        self._next_pending_s = 0.0
        self._next_s = 0.0

    def open(self, vehicle: Any, link: Any) -> None:
        """on_open hook: keep the emulator and the link for the queue checks."""
        self.vehicle, self.link = vehicle, link

    def __call__(self, t_s: float, meas: Any, out: Any, truth: Any) -> None:
        """probe hook: this tick's frames per read; the scheduled work when it is due."""
        n = max(len(meas.odometry), len(meas.imu), len(meas.dock_pose), len(meas.status),
                len(meas.steering))
        if n > self.max_frames_per_read:
            self.max_frames_per_read = n
        if t_s >= self._next_s:
            self._due(t_s)

    def _due(self, t_s: float) -> None:
        """Sample the in-flight queues and the battery (every PENDING_PERIOD_S) and run the
        memory events that are due."""
        if t_s >= self._next_pending_s:
            p = max(self.vehicle.tx_faults.pending, self.vehicle.rx_faults.pending)
            self.max_pending = max(self.max_pending, p)
            self.min_battery_v = min(self.min_battery_v, self.vehicle.battery.voltage_v)
            self._next_pending_s = t_s + PENDING_PERIOD_S
        while self._events and t_s >= self._events[0][0]:
            self._memory_event(self._events.pop(0)[1], t_s)
        self._next_s = min(self._next_pending_s,
                           self._events[0][0] if self._events else math.inf)

    def _memory_event(self, action: str, t_s: float) -> None:
        """One scheduled memory action (MemoryPlan.events)."""
        if self.whole_run_traced:  # no cheap reading here: tracemalloc over the whole run
            window = self.windows["w1"]
            if action == "all_start":
                window.name = "whole run"
                window.start()
            elif action == "heap_start":
                window.baseline(t_s)
            elif action == "heap_end":
                window.end(t_s)
        elif action.startswith("heap_"):
            self.heap.append(heap_reading(t_s))
        elif action != "all_start":
            window = self.windows[action[:2]]
            if action.endswith("_start"):
                window.start()
            elif action.endswith("_base"):
                window.baseline(t_s)
            else:
                window.end(t_s)

    def memory(self) -> dict[str, Any]:
        """Growth after the warm-up [bytes] (None if the run ended early) and how it was read."""
        windows = [w.result for w in self.windows.values() if w.result is not None]
        if self.whole_run_traced:
            growth = windows[0]["growth_b"] if windows else None
            return {"method": "tracemalloc over the whole run (no mallinfo2 here)",
                    "memory_growth_b": growth, "memory_growth_blocks": None,
                    "heap_readings": [], "trace_windows": windows}
        growth = blocks = None
        if len(self.heap) == 2:
            a, b = self.heap
            growth, blocks = b.total_b - a.total_b, b.blocks - a.blocks
        return {"method": "heap readings (pymalloc + mallinfo2) after gc.collect(), "
                          "tracemalloc in two windows",
                "memory_growth_b": growth, "memory_growth_blocks": blocks,
                "heap_readings": [r._asdict() for r in self.heap], "trace_windows": windows}


def counter_checks(vs: dict[str, Any], ls: dict[str, Any]) -> dict[str, bool]:
    """Consistency of the emulator's and the link's counters at the end of a run."""
    checks = {}
    for d in ("tx", "rx"):
        accounted = (vs[f"{d}_lost"] + vs[f"{d}_busoff_dropped"] + vs[f"{d}_outage_dropped"]
                     + vs[f"{d}_delivered"] + vs[f"{d}_pending"])
        checks[f"{d}_frames_accounted"] = vs[f"{d}_offered"] + vs[f"{d}_duplicated"] == accounted
    checks["sent_equals_delivered"] = vs["frames_sent"] == vs["tx_delivered"] - vs["tx_errors"]
    checks["every_sent_frame_classified"] = sum(ls["e2e"].values()) == vs["frames_sent"]
    checks["rx_offered_equals_received"] = vs["rx_offered"] == vs["frames_received"]
    in_flight = ls["tx_ok"] - vs["frames_received"]
    checks["commands_reached_vehicle"] = 0 <= in_flight <= 2  # the last tick's, not yet drained
    return checks


def judge_cycles(cycles: list[dict[str, Any]],
                 events: list[tuple[float, float, str]]) -> dict[str, Any]:
    """Cycles docked/undocked or stopped safely; a stop with no fault event in its cycle is an
    unexplained failure."""
    unexplained = []
    unsafe = []
    ends = [c["t_start_s"] for c in cycles[1:]] + [math.inf]
    for c, t_end in zip(cycles, ends, strict=True):
        if c["docked"] and c["undocked"]:
            continue
        if not c["reason"] or c["stop_speed_mps"] is None or c["stop_speed_mps"] > 0.05:
            unsafe.append(c["cycle"])
        if not any(a < t_end and b > c["t_start_s"] for a, b, _ in events):
            unexplained.append({"cycle": c["cycle"], "reason": c["reason"]})
    return {"unsafe_stops": unsafe, "unexplained_failures": unexplained}


def run_soak(sim_time_s: float, seed: int, vehicle: str = "diffdrive", *,
             observer: Probe | None = None) -> dict[str, Any]:
    """Run the soak and return its figures and checks (see the module docstring).

    observer(t_s, measurements, step_output, truth), if given, also sees every tick, after the
    soak's own monitor (the tests inject a deliberate leak with it).
    """
    from firmware_sim.scenario import load_scenario, with_faults
    from tools.cycles import cycles_summary
    from tools.sil import run_sil

    spec, events = random_faults(seed, sim_time_s)
    scenario = with_faults(load_scenario(None, vehicle_type=vehicle), spec)
    monitor = SoakMonitor(MemoryPlan.for_run(sim_time_s))
    probe: Probe = monitor
    if observer is not None:
        def probe(t_s: float, meas: Any, out: Any, truth: Any) -> None:
            monitor(t_s, meas, out, truth)
            observer(t_s, meas, out, truth)
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        r = run_sil(scenario, seed=seed, max_time_s=sim_time_s, record=False, cycles=10**9,
                    hold_after_dock_s=DOCKED_HOLD_S, probe=probe, on_open=monitor.open)
    finally:
        if tracemalloc.is_tracing():  # the run ended inside a trace window
            tracemalloc.stop()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    memory = monitor.memory()
    growth = memory["memory_growth_b"]
    counters = counter_checks(r.vehicle_stats, r.link_stats)
    cycles = judge_cycles(r.cycles, events)
    checks = {
        "memory_growth_ok": growth is not None and growth <= MEMORY_LIMIT_B,
        "frames_per_read_ok": monitor.max_frames_per_read <= MAX_FRAMES_PER_READ,
        "pending_ok": monitor.max_pending <= MAX_PENDING,
        **counters,
        "every_cycle_docked_or_stopped_safely": not cycles["unsafe_stops"],
        "no_unexplained_failure": not cycles["unexplained_failures"],
        "cycles_ran": len(r.cycles) >= 1,
    }
    return {
        "passed": all(checks.values()), "sim_time_s": r.sim_time_s, "wall_time_s": wall,
        "cpu_time_s": cpu,
        "seed": seed, "vehicle": vehicle, "fault_events": len(events), **memory,
        "max_frames_per_read": monitor.max_frames_per_read,
        "max_pending": monitor.max_pending, "min_battery_v": monitor.min_battery_v,
        **cycles_summary(r.cycles), **cycles,
        "checks": checks, "vehicle_stats": r.vehicle_stats,
    }


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot soak` arguments to parser p."""
    p.add_argument("--sim-time", type=float, default=3600.0, metavar="S",
                   help="simulated time [s] (default 3600: one hour at 100 Hz)")
    p.add_argument("--seed", type=int, default=1, help="seed of the noise and the faults")
    p.add_argument("--vehicle", choices=("diffdrive", "ackermann"), default="diffdrive")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot soak`; exit 0 when every check holds, 1 otherwise, 2 on bad input."""
    if not (math.isfinite(args.sim_time) and 30.0 <= args.sim_time <= 86400.0):
        raise UsageError(f"--sim-time={args.sim_time}: expected seconds in [30, 86400]")
    if args.seed < 0:
        raise UsageError(f"--seed={args.seed}: expected an integer >= 0")
    res = run_soak(args.sim_time, args.seed, args.vehicle)
    if args.json:
        print(json.dumps(res, default=str))
    else:
        growth = res["memory_growth_b"]
        print(f"dockpilot soak: {res['sim_time_s']:.0f} s simulated in {res['wall_time_s']:.1f} s "
              f"wall ({res['cpu_time_s']:.1f} s CPU), seed {res['seed']}: "
              f"{'PASSED' if res['passed'] else 'FAILED'}")
        print(f"  cycles {res['cycles']}: docked {res['docked']}, undocked {res['undocked']}, "
              f"stopped {res['stopped']}; fault events {res['fault_events']}")
        print(f"  memory growth after warm-up "
              f"{'-' if growth is None else f'{growth / 1e3:.1f} kB'}; max frames per read "
              f"{res['max_frames_per_read']}; max in flight {res['max_pending']}")
        for w in res["trace_windows"]:
            sites = ", ".join(f"{s['site']} {s['growth_b']:+d} B" for s in w["top_sites"][:3])
            print(f"  traced {w['window']} ({w['t0_s']:.0f}-{w['t1_s']:.0f} s): "
                  f"{w['growth_b']:+d} B; top sites {sites}")
        for name, ok in res["checks"].items():
            if not ok:
                print(f"  FAILED check: {name}", file=sys.stderr)
        for reason in res["stop_reasons"][:8]:
            print(f"  stop: {reason}")
    return 0 if res["passed"] else 1
