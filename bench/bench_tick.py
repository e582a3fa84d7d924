"""Lockstep SIL tick and controller step against one bare filterpy EKF step, in the same run.

Figures (per vehicle, the default scenario on bench.rig.SilRig: tools.sil's tick on a
SimClock and a LockstepBus, from the start until 1 s after docking, as `dockpilot sim`):

- SIL tick: CPU time of the whole run / ticks -- emulator step, CAN both ways, controller
  step, runner; target <= 3.5x the baseline.
- controller step p99: one run is recorded (every tick's Measurements, t, dt) and replayed
  into fresh controllers `replays` times with the collector held out of the tick as the
  real-time loop holds it (controller.realtime.GcGuard: young collections between ticks);
  each tick's cost is its minimum over the replays (the same inputs do the same work, so the
  minimum strips what the machine's other load added), and the figure is the p99 of those
  per-tick costs: the dearest ticks of a docking run (dock-pose updates, phase changes),
  not the scheduler's noise, which the real-time loop rows measure. Target <= 2.5x.
- emulator step (informative): VehicleSim.step of one period alone, with a command frame
  queued before every step as the controller would.

Baseline: bench.baseline.ekf_step (filterpy EKF predict + update, 8 states, 3 rows). For the
SIL tick it is timed inside the run: after every BASELINE_EVERY_TICKS ticks a block of
BASELINE_BLOCK_CALLS baseline steps (after a few untimed warm-up steps) is timed apart from the
ticks, so figure and
baseline sample the same moments of the machine's load (a shared machine moves both within a
second, and not alike); the tick row's baseline is the median of those in-run figures. The
step p99 rows' baseline blocks alternate with the replays. Each figure is the median over the
repeats. CPU time (bench.timing.cpu_s) throughout.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable

from bench.baseline import ekf_step
from bench.rig import SilRig, fresh_controller
from bench.timing import (
    Row,
    clock_overhead_s,
    cpu_s,
    mean_call_us,
    median_of,
    percentile,
    ratio_row,
)
from bridge.bus import open_bus
from bridge.wire import Wire
from controller.clock import SimClock
from controller.runner import FixedRateRunner
from controller.step import ControllerConfig
from controller.types import Measurements, Pose2D
from firmware_sim.scenario import Scenario, default_scenario
from firmware_sim.vehicle import VehicleSim
from tools.controller_config import controller_config_from_scenario

MAX_TICK_RATIO = 3.5
"""Whole lockstep SIL tick: at most this many baseline EKF steps."""
MAX_STEP_P99_RATIO = 2.5
"""Controller step p99: at most this many baseline EKF steps."""
VEHICLES = ("diffdrive", "ackermann")


BASELINE_EVERY_TICKS = 100
"""SIL tick row: ticks between two in-run baseline blocks."""
BASELINE_BLOCK_CALLS = 40
"""SIL tick row: baseline EKF steps timed per in-run block."""
BASELINE_WARMUP_CALLS = 5
"""SIL tick row: untimed baseline steps before each block's timed ones: after 100 ticks the
first steps run cold (the first ~5x, the fourth still ~1.5x a warm one), and the baseline is
the steady-state step, as its 300-call blocks elsewhere measure it."""


def _interleaved_run(vehicle: str, max_time_s: float,
                     baseline: Callable[[], None]) -> tuple[float, float]:
    """(CPU per tick [us], CPU per baseline step [us]) of one lockstep run until 1 s after
    docking, a baseline block timed after every BASELINE_EVERY_TICKS ticks (module doc)."""
    clock = SimClock()
    rig = SilRig(clock, vehicle=vehicle)
    ticks_s = baseline_s = 0.0
    ticks_in_chunk = blocks = 0
    chunk_t0 = 0.0

    def tick(t_s: float, dt_s: float) -> None:
        nonlocal ticks_s, baseline_s, ticks_in_chunk, blocks, chunk_t0
        rig.tick(t_s, dt_s)
        ticks_in_chunk += 1
        if ticks_in_chunk == BASELINE_EVERY_TICKS:
            ticks_s += cpu_s() - chunk_t0
            for _ in range(BASELINE_WARMUP_CALLS):
                baseline()
            t0 = cpu_s()
            for _ in range(BASELINE_BLOCK_CALLS):
                baseline()
            chunk_t0 = cpu_s()
            baseline_s += chunk_t0 - t0
            blocks += 1
            ticks_in_chunk = 0

    runner = FixedRateRunner(clock, rig.rate_hz, tick)
    try:
        chunk_t0 = cpu_s()
        stats = runner.run(duration_s=max_time_s, stop_when=rig.done)
        ticks_s += cpu_s() - chunk_t0
    finally:
        rig.close()
    if blocks:
        base_us = baseline_s / (blocks * BASELINE_BLOCK_CALLS) * 1e6
    else:  # a run shorter than one chunk: one block after it
        base_us = mean_call_us(baseline, BASELINE_BLOCK_CALLS)
    return ticks_s / stats.ticks * 1e6, base_us


def _lockstep_run(vehicle: str, max_time_s: float) -> tuple[float, SilRig]:
    """(CPU time per tick [us], the rig) of one lockstep run until 1 s after docking."""
    clock = SimClock()
    rig = SilRig(clock, vehicle=vehicle)
    runner = FixedRateRunner(clock, rig.rate_hz, rig.tick)
    try:
        t0 = cpu_s()
        stats = runner.run(duration_s=max_time_s, stop_when=rig.done)
        return (cpu_s() - t0) / stats.ticks * 1e6, rig
    finally:
        rig.close()


def record_run(vehicle: str | None, rate_hz: float | None = None) -> tuple[
        list[tuple[Measurements, float, float]], ControllerConfig,
        tuple[Pose2D, float, float], list[str], SilRig]:
    """One lockstep run recorded for replay: (step inputs, config, prior, phase names, rig)."""
    clock = SimClock()
    rig = SilRig(clock, rate_hz, vehicle=vehicle or "diffdrive", record=True)
    try:
        FixedRateRunner(clock, rig.rate_hz, rig.tick).run(duration_s=90.0, stop_when=rig.done)
    finally:
        rig.close()
    return rig.records, rig.config, rig.prior, rig.phases, rig


_fresh = fresh_controller  # the name bench_estimator imports


def replayed_step_p99_us(vehicle: str, replays: int) -> float:
    """p99 over the ticks of a recorded docking run of each tick's minimum step CPU time [us]
    across `replays` replays, the collector held out of the tick (see the module docstring)."""
    from controller.realtime import GcGuard

    records, cfg, prior, _phases, _rig = record_run(vehicle)
    overhead_s = clock_overhead_s()
    best = [float("inf")] * len(records)
    guard = GcGuard()
    for _ in range(replays):
        ctrl = fresh_controller(cfg, prior)
        with guard:
            for i, (meas, t_s, dt_s) in enumerate(records):
                t0 = cpu_s()
                ctrl.step(meas, t_s, dt_s)
                best[i] = min(best[i], cpu_s() - t0 - overhead_s)
                guard.collect_if_idle(1.0)
    return percentile(best, 99.0) * 1e6


def _emulator_step_us(scenario: Scenario, steps: int) -> float:
    """Mean VehicleSim.step(period) [us] on a LockstepBus, a command queued before each step."""
    channel = f"bench-emulator-{uuid.uuid4().hex[:8]}"
    bus_v, bus_c = open_bus(f"can:lockstep:{channel}"), open_bus(f"can:lockstep:{channel}")
    try:
        wire = Wire()
        vehicle = VehicleSim(scenario, bus_v, seed=1, wire=wire)
        sender = wire.sender()
        car = scenario.vehicle.type == "ackermann"
        period_s = 1.0 / controller_config_from_scenario(scenario).rate_hz
        total = 0.0
        for _ in range(steps):
            if car:
                arb, data = sender.encode("ACK_CMD", {"Mode": 1, "LongType": 0,
                                                      "Longitudinal": 0.3, "SteerAngle": 0.1})
            else:
                arb, data = sender.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.2,
                                                     "RightSpeed": 0.25})
            bus_c.send_frame(arb, data)  # type: ignore[attr-defined]
            t0 = cpu_s()
            vehicle.step(period_s)
            total += cpu_s() - t0
            bus_c.drain_frames()  # type: ignore[attr-defined]
        return total / steps * 1e6
    finally:
        bus_v.shutdown()
        bus_c.shutdown()


def results(quick: bool) -> list[Row]:
    """SIL tick, controller step p99 and emulator step rows for both vehicles."""
    repeats, max_time_s, emu_steps = (2, 6.0, 300) if quick else (5, 90.0, 3000)
    vehicles = VEHICLES[:1] if quick else VEHICLES
    ekf = ekf_step()
    ekf()
    base: list[float] = []
    tick_base: list[float] = []
    figures: dict[str, tuple[list[float], list[float], list[float]]] = {}
    for vehicle in vehicles:
        scenario = default_scenario(vehicle)
        tick_us, p99_us, emu_us = figures[vehicle] = ([], [], [])
        for _ in range(repeats):
            tick, tick_b = _interleaved_run(vehicle, max_time_s, ekf)
            tick_us.append(tick)
            tick_base.append(tick_b)
            base.append(mean_call_us(ekf, 300))
            p99_us.append(replayed_step_p99_us(vehicle, replays=3 if quick else 5))
            base.append(mean_call_us(ekf, 300))
            emu_us.append(_emulator_step_us(scenario, emu_steps // repeats))
    b = median_of(base)
    tb = median_of(tick_base)
    rows: list[Row] = []
    for vehicle, (tick_us, p99_us, emu_us) in figures.items():
        rows += [
            ratio_row(f"SIL tick {vehicle} (lockstep, whole tick)", median_of(tick_us), tb, "us",
                      MAX_TICK_RATIO),
            ratio_row(f"controller step p99 {vehicle}", median_of(p99_us), b, "us",
                      MAX_STEP_P99_RATIO),
            ratio_row(f"emulator step {vehicle} (VehicleSim.step)", median_of(emu_us), b, "us"),
        ]
    return rows
