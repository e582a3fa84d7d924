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
from typing import Any, NamedTuple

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
               raw_log_path: str | Path | None,
               mavlink: MavlinkOptions | None = None) -> tuple[Any, Any, Callable[[], None]]:
    """(vehicle emulator, controller-side link, release()) of a lockstep run on `wire`."""
    raw = str(raw_log_path) if raw_log_path else None
    if wire == "mavlink":
        from bridge.byte_pipe import BytePipe
        from bridge.mavlink_signing import Signer
        from firmware_sim.mavlink_vehicle import MavlinkVehicle, signing_time_unix_s

        def unix_s() -> float:
            return signing_time_unix_s(clock.now())

        opts = mavlink or MavlinkOptions()
        pipe = BytePipe()
        ends: tuple[Any, Any] = (pipe.a, pipe.b)
        if opts.tamper is not None:  # e.g. tools.mavlink_attack (campaign row 7d)
            ends = opts.tamper(pipe.a, pipe.b, unix_s)
        key = opts.signing_key
        vehicle = MavlinkVehicle(scenario, seed, ends[0], signing_key=key)
        # the run's own clock stamps the .tlog (and signing), as the emulator's side does
        link = open_link("mavlink:pipe", clock_now=clock.now, pipe=ends[1], tlog_path=raw,
                         fiducial_dock=Pose2D(scenario.dock.fiducial_x_m, 0.0, 0.0),
                         unix_time_s=unix_s,
                         signer=None if key is None else Signer(key, unix_time_s=unix_s))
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


class MavlinkOptions(NamedTuple):
    """MAVLink-wire extras of a lockstep run: signing on both ends, a byte-pipe tamperer
    (tamper(vehicle_end, controller_end, unix_time_s) -> the two ends to use instead)."""

    signing_key: bytes | None = None
    tamper: Callable[[Any, Any, Callable[[], float]], tuple[Any, Any]] | None = None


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


@dataclass(frozen=True)
class SilOptions:
    """How one lockstep run is made (the keyword arguments of run_sil)."""

    seed: int = 0
    rate_hz: float | None = None
    """Control rate [Hz]; None: the scenario's."""
    max_time_s: float = 90.0
    hold_after_dock_s: float = 1.0
    """The run ends this long after docking (and each cycle holds this long docked)."""
    record: bool = True
    """Keep the per-tick records and mission events (always, with log_path)."""
    log_path: str | Path | None = None
    can_log_path: str | Path | None = None
    """Raw wire log: candump of the CAN traffic, or the .tlog of the MAVLink traffic."""
    on_tick: Callable[[float], None] | None = None
    realtime: bool = False
    """Pace the same run on the MonotonicClock (SCHED_FIFO requested if permitted)."""
    bus: str = "lockstep"
    """"lockstep" (bridge.bus.LockstepBus: python-can's virtual-bus delivery without the thread
    locks and deep copies a single-threaded run does not need) or "virtual" (python-can's own
    virtual bus); both give the identical run."""
    wire: str = "can"
    """"can" or "mavlink"."""
    live_port: int | None = None
    """Realtime only: also serve the log's channels to Foxglove (tools.foxglove_live)."""
    cycles: int = 0
    """N >= 1: N dock/undock cycles (tools.cycles.CycleDriver) instead of one docking."""
    probe: Callable[[float, Any, Any, Any], None] | None = None
    """probe(t_s, measurements, step_output, truth) every tick (the campaign's observers)."""
    on_open: Callable[[Any, Any], None] | None = None
    """on_open(vehicle, link) once both exist (the soak's queue and counter checks)."""
    mavlink: MavlinkOptions | None = None
    """Signing key, byte-pipe tamperer of a wire="mavlink" run."""

    def __post_init__(self) -> None:
        if self.bus not in SIL_BUSES:
            raise ValueError(f"bus={self.bus!r}: expected one of {SIL_BUSES}")
        if self.wire not in WIRES:
            raise ValueError(f"wire={self.wire!r}: expected one of {WIRES}")


def run_sil(scenario: Scenario, **options: Any) -> SilResult:
    """Run one lockstep docking run of `scenario`; `options` are SilOptions' fields.

    The run stops hold_after_dock_s after docking, when the mission aborts, after max_time_s,
    or when the cycle / undock driver says so. A scenario that starts on the dock ([start]
    at = "docked") is adopted as DOCKED and undocked to the staging pose (tools.undock; with
    cycles, as the first cycle). A scenario bus-off (faults.busoff) on CAN also makes the
    controller's sends raise and error frames arrive (tools.fault_bus.BusOffBus).
    """
    return _SilRun(scenario, SilOptions(**options)).run()


class _SilRun:
    """One lockstep run: the rig (vehicle, link, controller, drivers), its tick, its result."""

    def __init__(self, scenario: Scenario, opts: SilOptions) -> None:
        self.scenario = scenario
        self.opts = opts
        self.cfg = controller_config_from_scenario(
            scenario, rate_hz=opts.rate_hz, output="twist" if opts.wire == "mavlink" else None,
            vehicle_clock_synchronised=not opts.realtime)
        self.wall = MonotonicClock()
        self.clock = self.wall if opts.realtime else SimClock()
        self.vehicle, self.link, self._release = _open_wire(
            opts.wire, scenario, opts.seed, self.clock, opts.bus, opts.can_log_path, opts.mavlink)
        self.ctrl = self._open_controller()
        if opts.on_open is not None:
            opts.on_open(self.vehicle, self.link)
        self.driver: Any = None
        self.undock: Any = None
        start_docked = scenario.start.at == "docked"
        if opts.cycles:
            from tools.cycles import CycleDriver

            self.driver = CycleDriver(self.ctrl, opts.cycles, hold_s=opts.hold_after_dock_s,
                                      start_docked=start_docked)
        elif start_docked:
            from tools.undock import UndockDriver

            self.undock = UndockDriver(self.ctrl, wait_s=10.0)
        self.record = opts.record or opts.log_path is not None
        self.log_config = {"scenario": scenario.source, "seed": opts.seed,
                           "controller": self.cfg.to_dict()}
        self.writer = self._open_live_writer()
        self.compute = LoopStats(self.cfg.rate_hz)
        self.raw: list[tuple[Any, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.period_s = 1.0 / self.cfg.rate_hz
        self.docked_at_s: float | None = None
        self.done = False

    def _open_controller(self) -> DockingController:
        """The controller, given the dock (MAVLink) and the navigation prior unless docked."""
        ctrl = DockingController(self.cfg)
        if self.opts.wire == "mavlink":
            ctrl.estimator.set_dock_ned(dock_ned_from_scenario(self.scenario))
        if self.scenario.start.at != "docked":  # docked: the dock sensor gives the pose
            _initialise_from_nav_prior(ctrl, self.scenario, self.opts.seed)
            ctrl.request_dock()
        return ctrl

    def _open_live_writer(self) -> Any:
        """Real time: a log writer thread fed every tick. Lockstep: None, the records are
        kept in memory and written after the run (JSON encoding does not compete with it)."""
        opts = self.opts
        if not opts.realtime or (opts.log_path is None and opts.live_port is None):
            return None
        from tools.foxglove_live import announce
        from tools.mcap_log import McapLogWriter

        writer = McapLogWriter(opts.log_path, self.log_config, live_port=opts.live_port)
        announce(writer.live_port)
        return writer

    def tick(self, t_s: float, dt_s: float) -> None:
        """One control period: vehicle step, link read, controller step, link write."""
        vehicle, link, writer = self.vehicle, self.link, self.writer
        if t_s > 0.0:
            vehicle.step(self.period_s)
        meas = link.read(t_s)
        w0 = self.wall.now()
        out = self.ctrl.step(meas, t_s, dt_s)
        self.compute.record(0.0, self.wall.now() - w0, False)
        for cmd in out.commands:
            link.write(cmd)
        tel = out.telemetry
        truth = vehicle.truth
        if writer is not None:
            writer.put("/tick", _record(tel, truth))
        if self.record:
            self.raw.append((tel, truth))  # turned into records after the run
        for ev in out.events:
            e = {"t_s": t_s, **ev}
            if self.record:
                self.events.append(e)
            if writer is not None:
                writer.put("/event", e)
        self.done = self._finished(t_s, tel, truth)
        if self.opts.on_tick is not None:
            self.opts.on_tick(t_s)
        if self.opts.probe is not None:
            self.opts.probe(t_s, meas, out, truth)

    def _finished(self, t_s: float, tel: Any, truth: Any) -> bool:
        """Whether the run ends after this tick (docked and held, aborted, driver done)."""
        if tel.phase == Phase.DOCKED and self.docked_at_s is None:
            self.docked_at_s = t_s
        if self.driver is not None:
            return self.driver.after_tick(t_s, tel.phase, tel.mission.reason, truth)
        if self.undock is not None:
            return self.undock.after_tick(t_s, tel.phase, tel.mission.reason, tel.estimate.v_mps)
        held = (self.docked_at_s is not None
                and t_s - self.docked_at_s >= self.opts.hold_after_dock_s)
        return held or tel.phase == Phase.ABORTED

    def run(self) -> SilResult:
        """Run until finished or max_time_s; close everything; the result."""
        runner = FixedRateRunner(self.clock, self.cfg.rate_hz, self.tick,
                                 realtime=self.opts.realtime)
        w_start = self.wall.now()
        try:
            stats = runner.run(duration_s=self.opts.max_time_s, stop_when=lambda: self.done)
        finally:
            wall_time_s = self.wall.now() - w_start
            link_stats = self._close()
        p0 = self.wall.now()
        ticks = [_record(tel, truth) for tel, truth in self.raw]
        if self.opts.log_path is not None and not self.opts.realtime:
            write_log(self.opts.log_path, self.log_config, ticks, self.events)
        post_time_s = self.wall.now() - p0
        return self._result(stats.summary(), ticks, wall_time_s, post_time_s, link_stats)

    def _close(self) -> dict[str, Any]:
        """Close link, bus and writer; the link's counters (plus a bus-off bus's)."""
        link_stats = self.link.stats()
        busoff_bus = getattr(self.link, "bus", None)
        if hasattr(busoff_bus, "send_errors"):  # tools.fault_bus.BusOffBus
            link_stats.update(busoff_send_errors=busoff_bus.send_errors,
                              busoff_error_frames=busoff_bus.error_frames)
        self.link.close()
        self._release()
        if self.writer is not None:
            self.writer.close()
        return link_stats

    def _outcome(self, summary: dict[str, Any], truth: Any) -> tuple[bool, str, dict[str, Any]]:
        """(docked, reason, undock result) of the mission, the cycles or the undock."""
        docked, reason = summary["docked"], summary["reason"]
        if self.driver is not None:
            bad = [r for r in self.driver.records if not (r["docked"] and r["undocked"])]
            docked = len(self.driver.records) == self.opts.cycles and not bad
            reason = bad[0]["reason"] if bad else ("" if docked else "cycles not finished")
        undock_result: dict[str, Any] = {}
        if self.undock is not None:
            from tools.undock import staging_error

            undock_result = self.undock.result()
            undock_result["staging_error_m"], undock_result["staging_heading_error_deg"] = (
                staging_error(Pose2D(truth.x_m, truth.y_m, truth.yaw_rad),
                              self.cfg.mission.staging_pose_dock))
            reason = undock_result["reason"]
        return docked, reason, undock_result

    def _result(self, loop: dict[str, Any], ticks: list[dict[str, Any]], wall_time_s: float,
                post_time_s: float, link_stats: dict[str, Any]) -> SilResult:
        """The SilResult of the finished run."""
        vehicle = self.vehicle
        truth = vehicle.truth
        summary = self.ctrl.summary()
        docked, reason, undock_result = self._outcome(summary, truth)
        est_err = [
            math.hypot(r["est"]["x_m"] - r["truth"]["x_m"], r["est"]["y_m"] - r["truth"]["y_m"])
            for r in ticks if r["phase"] == Phase.FINAL_APPROACH.name and r["est"]["valid"]
        ]
        rms = math.sqrt(sum(e * e for e in est_err) / len(est_err)) if est_err else math.nan
        comp = self.compute.summary()
        return SilResult(
            docked=docked,
            reason=reason,
            final_position_error_m=math.hypot(truth.x_m, truth.y_m),
            final_lateral_error_m=abs(truth.y_m),
            final_heading_error_deg=abs(math.degrees(truth.yaw_rad)),
            final_x_m=truth.x_m,
            time_to_dock_s=self.docked_at_s,
            direction_changes=summary["direction_changes"],
            retries=summary["retries"],
            sim_time_s=vehicle.t_s,
            wall_time_s=wall_time_s,
            speedup=vehicle.t_s / wall_time_s if wall_time_s > 0 else math.inf,
            post_time_s=post_time_s,
            lateness_p99_us=float(loop["lateness_p99_us"]),
            tick_compute_p99_us=float(comp["tick_compute_p99_us"]),
            tick_compute_max_us=float(comp["tick_compute_max_us"]),
            outliers_rejected=summary["outliers_rejected"],
            outliers_injected=vehicle.camera.outliers_injected,
            est_error_final_approach_rms_m=rms,
            est_error_final_approach_max_m=max(est_err) if est_err else math.nan,
            phase_times_s=summary["phase_times_s"],
            safe_stops=summary["safe_stops"],
            seed=self.opts.seed,
            vehicle=self.scenario.vehicle.type,
            ticks=ticks,
            events=self.events,
            cycles=self.driver.records if self.driver is not None else [],
            undock=undock_result,
            vehicle_stats=vehicle.stats(),
            link_stats=link_stats,
        )
