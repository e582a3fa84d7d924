"""Lockstep software-in-the-loop run: firmware_sim vehicle + link + controller on a SimClock.

One tick at t (period T = 1/rate):

    vehicle.step(T)          plant and firmware advance to t, due sensor frames go on the bus
    link.read(t)             the controller side drains the bus (poll mode: deterministic)
    controller.step(...)     estimator -> mission -> regulators -> mixer -> commands
    link.write(cmd)          frames reach the vehicle, consumed at its next step

Everything runs in one thread on python-can's in-process virtual bus (a fresh channel per run),
so the same seed gives the same run, and a run is much faster than real time. The bus is
bridge.bus.LockstepBus by default (python-can's virtual-bus semantics, without its locks and
deep copies), or python-can's own virtual bus (bus="virtual"): the two give identical runs.
Ground truth is read through the emulator's side API, never over the wire.

wire="mavlink" runs the same loop with firmware_sim.mavlink_vehicle.MavlinkVehicle (the rover as
an ArduPilot Rover) and bridge.mavlink_link.MavlinkLink on the two ends of an in-process
bridge.byte_pipe.BytePipe, and the controller's twist output stage; `_open_wire` is the one
place the two wires differ.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bridge.bus import open_bus
from bridge.links import open_link
from controller.angles import wrap_angle
from controller.clock import MonotonicClock, SimClock
from controller.loop_stats import LoopStats
from controller.runner import FixedRateRunner
from controller.step import DockingController
from controller.types import Phase, Pose2D
from firmware_sim.scenario import Scenario
from firmware_sim.vehicle import VehicleSim
from tools.controller_config import (
    controller_config_from_scenario,
    dock_ned_from_scenario,
    nav_prior_from_scenario,
)

SIL_BUSES = ("lockstep", "virtual")
"""In-process buses a lockstep run can use (see run_sil)."""
WIRES = ("can", "mavlink")
"""Wire protocols between the emulator and the controller (see run_sil)."""


@dataclass
class SilResult:
    """Outcome of one lockstep run: ground-truth errors, timing, mission and estimator figures."""

    docked: bool
    reason: str
    final_position_error_m: float
    final_lateral_error_m: float
    final_heading_error_deg: float
    final_x_m: float
    time_to_dock_s: float | None
    direction_changes: int
    retries: int
    sim_time_s: float
    wall_time_s: float
    speedup: float
    post_time_s: float
    lateness_p99_us: float
    tick_compute_p99_us: float
    tick_compute_max_us: float
    outliers_rejected: int
    outliers_injected: int
    est_error_final_approach_rms_m: float
    est_error_final_approach_max_m: float
    phase_times_s: dict[str, float]
    safe_stops: list[str]
    seed: int
    vehicle: str
    cycles: list[dict[str, Any]] = field(default_factory=list)
    """Per dock/undock cycle (run_sil(cycles=N)): how it ended (tools.cycles)."""
    undock: dict[str, Any] = field(default_factory=dict)
    """A docked start without cycles: the undock's outcome (tools.undock.UndockDriver.result,
    plus the ground truth's staging_error_m and staging_heading_error_deg)."""
    vehicle_stats: dict[str, Any] = field(default_factory=dict)
    """The emulator's counters at the end (VehicleSim.stats(): fault injector, firmware)."""
    link_stats: dict[str, Any] = field(default_factory=dict)
    """The controller link's counters at the end (CanLink.stats(), plus bus-off counts)."""
    ticks: list[dict[str, Any]] = field(default_factory=list, repr=False)
    events: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (no per-tick records)."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("ticks", "events")}
        if not self.cycles:
            d.pop("cycles")
        if not self.undock:
            d.pop("undock")
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in d.items()}


def write_log(path: str | Path, config: dict[str, Any], ticks: list[dict[str, Any]],
              events: list[dict[str, Any]]) -> dict[str, int]:
    """Write a finished run's /tick and /event records to an MCAP log at path; return counts."""
    from tools.mcap_log import McapLogWriter

    writer = McapLogWriter(path, config, queue_size=len(ticks) + len(events) + 16)
    for rec in ticks:
        writer.put("/tick", rec)
    for ev in events:
        writer.put("/event", ev)
    return writer.close()


def _record(tel: Any, truth: Any) -> dict[str, Any]:
    """The /tick record of one tick: the controller's telemetry plus the emulator's truth."""
    rec = tel.to_record()
    rec["truth"] = {"x_m": truth.x_m, "y_m": truth.y_m, "yaw_rad": truth.yaw_rad,
                    "v_mps": truth.v_mps, "omega_radps": truth.omega_radps}
    rec["truth_docked"] = truth.docked
    return rec


def _open_wire(wire: str, scenario: Scenario, seed: int, clock: Any, bus: str,
               raw_log_path: str | Path | None) -> tuple[Any, Any, Callable[[], None]]:
    """(vehicle emulator, controller-side link, release()) of a lockstep run on `wire`."""
    raw = str(raw_log_path) if raw_log_path else None
    if wire == "mavlink":
        from bridge.byte_pipe import BytePipe
        from firmware_sim.mavlink_vehicle import MavlinkVehicle, signing_time_unix_s

        pipe = BytePipe()
        vehicle = MavlinkVehicle(scenario, seed, pipe.a)
        # the run's own clock stamps the .tlog (and signing), as the emulator's side does
        link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b, tlog_path=raw,
                         fiducial_dock=Pose2D(scenario.dock.fiducial_x_m, 0.0, 0.0),
                         unix_time_s=lambda: signing_time_unix_s(clock.now()))
        return vehicle, link, lambda: None
    channel = f"dockpilot-sil-{uuid.uuid4().hex[:12]}"
    vbus = open_bus(f"can:{bus}:{channel}")
    try:
        if scenario.faults.busoff:  # the controller's side of a bus-off: sends raise, error frames
            from bridge.can_link import CanLink
            from tools.fault_bus import BusOffBus

            link: Any = CanLink(BusOffBus(open_bus(f"can:{bus}:{channel}"),
                                          scenario.faults.busoff, clock.now),
                                clock_now=clock.now, mode="poll", log_path=raw)
        else:
            link = open_link(f"can:{bus}:{channel}", clock_now=clock.now, mode="poll",
                             log_path=raw)
    except BaseException:  # e.g. --can-log not writable: leave no bus open behind
        vbus.shutdown()
        raise
    return VehicleSim(scenario, vbus, seed), link, vbus.shutdown


def _initialise_from_nav_prior(ctrl: DockingController, scenario: Scenario, seed: int) -> None:
    """The navigation stack's prior: the true start pose with a seeded error of the stated
    size (the scenario's [controller] nav_prior_std_m / _deg)."""
    prior = nav_prior_from_scenario(scenario)
    st = scenario.start
    rng = np.random.default_rng([seed, 0xD0C])
    ex, ey = rng.normal(0.0, prior.std_m, 2)
    eyaw = math.radians(rng.normal(0.0, prior.std_deg))
    ctrl.initialise_pose(
        Pose2D(st.x_m + ex, st.y_m + ey, wrap_angle(math.radians(st.yaw_deg) + eyaw)),
        max(prior.std_m, 1e-3), max(math.radians(prior.std_deg), 1e-3))


def run_sil(
    scenario: Scenario,
    *,
    seed: int = 0,
    rate_hz: float | None = None,
    max_time_s: float = 90.0,
    hold_after_dock_s: float = 1.0,
    record: bool = True,
    log_path: str | Path | None = None,
    can_log_path: str | Path | None = None,
    on_tick: Callable[[float], None] | None = None,
    realtime: bool = False,
    bus: str = "lockstep",
    wire: str = "can",
    live_port: int | None = None,
    cycles: int = 0,
    probe: Callable[[float, Any, Any, Any], None] | None = None,
    on_open: Callable[[Any, Any], None] | None = None,
) -> SilResult:
    """Run one lockstep docking run of `scenario` [seeded]; stop hold_after_dock_s after docking.

    realtime=True paces the same run on the MonotonicClock (SCHED_FIFO requested if permitted).
    bus: "lockstep" (bridge.bus.LockstepBus: python-can's virtual-bus delivery without the
    thread locks and deep copies a single-threaded lockstep run does not need) or "virtual"
    (python-can's own virtual bus); both give the identical run. wire: "can" or "mavlink"
    (then can_log_path is the raw .tlog of the MAVLink traffic). cycles=N >= 1 runs N
    dock/undock cycles (tools.cycles.CycleDriver) instead of one docking. A scenario that starts
    on the dock ([start] at = "docked") is adopted as DOCKED and undocked to the staging pose
    (tools.undock; with cycles, as the first cycle). A scenario bus-off
    (faults.busoff) on CAN also makes the controller's sends raise and error frames arrive
    (tools.fault_bus.BusOffBus). probe(t_s, measurements, step_output, truth), if given, sees
    every tick (the fault campaign's observers); on_open(vehicle, link) is called once both
    exist (the soak's queue and counter checks). Mission events are kept only when record.
    live_port (realtime only): also serve the log's channels to Foxglove (tools.foxglove_live).
    """
    if bus not in SIL_BUSES:
        raise ValueError(f"bus={bus!r}: expected one of {SIL_BUSES}")
    if wire not in WIRES:
        raise ValueError(f"wire={wire!r}: expected one of {WIRES}")
    cfg = controller_config_from_scenario(scenario, rate_hz=rate_hz,
                                          output="twist" if wire == "mavlink" else None,
                                          vehicle_clock_synchronised=not realtime)
    wall = MonotonicClock()
    clock = wall if realtime else SimClock()
    vehicle, link, release = _open_wire(wire, scenario, seed, clock, bus, can_log_path)
    ctrl = DockingController(cfg)
    if wire == "mavlink":
        ctrl.estimator.set_dock_ned(dock_ned_from_scenario(scenario))
    start_docked = scenario.start.at == "docked"
    if not start_docked:  # on the dock: the dock sensor (or the local position) gives the pose
        _initialise_from_nav_prior(ctrl, scenario, seed)
        ctrl.request_dock()
    if on_open is not None:
        on_open(vehicle, link)
    driver: Any = None
    undock = None
    if cycles:
        from tools.cycles import CycleDriver

        driver = CycleDriver(ctrl, cycles, hold_s=hold_after_dock_s, start_docked=start_docked)
    elif start_docked:
        from tools.undock import UndockDriver

        undock = UndockDriver(ctrl, wait_s=10.0)

    # Real time: the tick enqueues each record for the log's writer thread. Lockstep: the
    # records are kept in memory and handed to the writer after the run, so its JSON encoding
    # does not compete with the simulation for the interpreter.
    log_config = {"scenario": scenario.source, "seed": seed, "controller": cfg.to_dict()}
    writer = None
    if log_path is not None:
        record = True
    if realtime and (log_path is not None or live_port is not None):
        from tools.foxglove_live import announce
        from tools.mcap_log import McapLogWriter

        writer = McapLogWriter(log_path, log_config, live_port=live_port)
        announce(writer.live_port)

    compute = LoopStats(cfg.rate_hz)
    raw: list[tuple[Any, Any]] = []
    events: list[dict[str, Any]] = []
    period = 1.0 / cfg.rate_hz
    state = {"docked_at": None, "done": False}

    def tick(t_s: float, dt_s: float) -> None:
        if t_s > 0.0:
            vehicle.step(period)
        meas = link.read(t_s)
        w0 = wall.now()
        out = ctrl.step(meas, t_s, dt_s)
        compute.record(0.0, wall.now() - w0, False)
        for cmd in out.commands:
            link.write(cmd)
        tel = out.telemetry
        truth = vehicle.truth
        if writer is not None:
            writer.put("/tick", _record(tel, truth))
        if record:
            raw.append((tel, truth))  # turned into records after the run
        for ev in out.events:
            e = {"t_s": t_s, **ev}
            if record:
                events.append(e)
            if writer is not None:
                writer.put("/event", e)
        if tel.phase == Phase.DOCKED and state["docked_at"] is None:
            state["docked_at"] = t_s
        if driver is not None:
            state["done"] = driver.after_tick(t_s, tel.phase, tel.mission.reason, truth)
        elif undock is not None:
            state["done"] = undock.after_tick(t_s, tel.phase, tel.mission.reason,
                                              tel.estimate.v_mps)
        elif state["docked_at"] is not None and t_s - state["docked_at"] >= hold_after_dock_s:
            state["done"] = True
        elif tel.phase == Phase.ABORTED:
            state["done"] = True
        if on_tick is not None:
            on_tick(t_s)
        if probe is not None:
            probe(t_s, meas, out, truth)

    runner = FixedRateRunner(clock, cfg.rate_hz, tick, realtime=realtime)
    w_start = wall.now()
    try:
        stats = runner.run(duration_s=max_time_s, stop_when=lambda: state["done"])
    finally:
        wall_time = wall.now() - w_start
        link_stats = link.stats()
        busoff_bus = getattr(link, "bus", None)
        if hasattr(busoff_bus, "send_errors"):  # tools.fault_bus.BusOffBus
            link_stats.update(busoff_send_errors=busoff_bus.send_errors,
                              busoff_error_frames=busoff_bus.error_frames)
        link.close()
        release()
        if writer is not None:
            writer.close()
    p0 = wall.now()
    ticks = [_record(tel, truth) for tel, truth in raw]
    if log_path is not None and not realtime:
        write_log(log_path, log_config, ticks, events)
    post_time = wall.now() - p0

    truth = vehicle.truth
    summary = ctrl.summary()
    est_err = [
        math.hypot(r["est"]["x_m"] - r["truth"]["x_m"], r["est"]["y_m"] - r["truth"]["y_m"])
        for r in ticks if r["phase"] == Phase.FINAL_APPROACH.name and r["est"]["valid"]
    ]
    rms = math.sqrt(sum(e * e for e in est_err) / len(est_err)) if est_err else math.nan
    sim_time = vehicle.t_s
    loop = stats.summary()
    comp = compute.summary()
    docked, reason = summary["docked"], summary["reason"]
    if driver is not None:
        bad = [r for r in driver.records if not (r["docked"] and r["undocked"])]
        docked = len(driver.records) == cycles and not bad
        reason = bad[0]["reason"] if bad else ("" if docked else "cycles not finished")
    undock_result: dict[str, Any] = {}
    if undock is not None:
        from tools.undock import staging_error

        undock_result = undock.result()
        undock_result["staging_error_m"], undock_result["staging_heading_error_deg"] = (
            staging_error(Pose2D(truth.x_m, truth.y_m, truth.yaw_rad),
                          cfg.mission.staging_pose_dock))
        reason = undock_result["reason"]
    return SilResult(
        docked=docked,
        reason=reason,
        final_position_error_m=math.hypot(truth.x_m, truth.y_m),
        final_lateral_error_m=abs(truth.y_m),
        final_heading_error_deg=abs(math.degrees(truth.yaw_rad)),
        final_x_m=truth.x_m,
        time_to_dock_s=state["docked_at"],
        direction_changes=summary["direction_changes"],
        retries=summary["retries"],
        sim_time_s=sim_time,
        wall_time_s=wall_time,
        speedup=sim_time / wall_time if wall_time > 0 else math.inf,
        post_time_s=post_time,
        lateness_p99_us=float(loop["lateness_p99_us"]),
        tick_compute_p99_us=float(comp["tick_compute_p99_us"]),
        tick_compute_max_us=float(comp["tick_compute_max_us"]),
        outliers_rejected=summary["outliers_rejected"],
        outliers_injected=vehicle.camera.outliers_injected,
        est_error_final_approach_rms_m=rms,
        est_error_final_approach_max_m=max(est_err) if est_err else math.nan,
        phase_times_s=summary["phase_times_s"],
        safe_stops=summary["safe_stops"],
        seed=seed,
        vehicle=scenario.vehicle.type,
        ticks=ticks,
        events=events,
        cycles=driver.records if driver is not None else [],
        undock=undock_result,
        vehicle_stats=vehicle.stats(),
        link_stats=link_stats,
    )
