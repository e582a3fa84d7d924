"""`dockpilot run`: the controller alone against a vehicle reached through a link, in real time.

The vehicle may be `dockpilot emulate` in another process (over python-can-remote or vcan0) or
real hardware. The scenario file gives the vehicle's nominal geometry and the [controller]
settings; its [start] pose is used as the navigation prior (what a robot's localisation would
report before the dock is in view), unless --start-pose overrides it (over MAVLink the
autopilot's local position is that prior, so [start] is not used). Exits 0 once docked,
1 with the reason on abort or time-out, 2 on bad input.

`--undock` (tools.undock): the vehicle stands on the dock. Once every stream and a measured
pose (a stable dock pose, or over MAVLink the autopilot's local position and the dock's local
pose) have arrived, the mission adopts it as DOCKED (it must report dock contact or charging
and the estimate be within the docked tolerances; refusals are retried until --wait-s), backs
it out to the staging pose and stops: exit 0 there, 1 with the reason otherwise. No prior
pose is assumed (--start-pose gives one). Mission events go to stderr as they happen.

With `--link mavlink:...` (an ArduPilot Rover, or `dockpilot emulate --link mavlink:...`) the
controller uses its twist output stage, the dock's local NED pose (tools.run_mavlink) as the
navigation prior for the autopilot's local position, and the link's session: GUIDED and armed
before commanding, HOLD and disarm (unless --stay-armed) on exit. The session's events (vehicle
found, lost, mode changes) go to stderr as they happen. No HEARTBEAT: exit 2; the vehicle
refusing GUIDED or arming: exit 1 with the MAV_RESULT name.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from typing import Any, NamedTuple

from tools import run_mavlink

PROG = "dockpilot run"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot run` arguments to parser p."""
    p.add_argument("--link", required=True,
                   help="vehicle link, e.g. can:remote:ws://127.0.0.1:54701/, "
                        "can:socketcan:vcan0, mavlink:tcp:127.0.0.1:5760")
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML (default: built-in)")
    p.add_argument("--vehicle", choices=("diffdrive", "ackermann"),
                   help="vehicle type (default: the scenario's)")
    p.add_argument("--start-pose", metavar="X,Y,YAW_DEG",
                   help="navigation prior in the dock frame [m, m, deg] (default: [start]; "
                        "MAVLink: the autopilot's local position)")
    p.add_argument("--prior-std", type=float, default=0.1, metavar="M",
                   help="1-sigma of the prior position [m] (default 0.1; heading 5 deg)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="control rate [Hz]")
    p.add_argument("--max-time", type=float, default=120.0, metavar="S",
                   help="give up after this long [s] (default 120)")
    p.add_argument("--undock", action="store_true",
                   help="back a vehicle standing on the dock out to the staging pose and stop "
                        "(exit 0 there; 1 with the reason: no dock contact, estimate outside "
                        "the docked tolerance, streams missing after --wait-s, a safe stop)")
    p.add_argument("--wait-s", type=float, default=10.0, metavar="S",
                   help="give up (exit 1) when no vehicle answered within S seconds (default 10)")
    p.add_argument("--realtime", action="store_true",
                   help="SCHED_FIFO if permitted, GC kept out of the tick")
    p.add_argument("--log", metavar="PATH", help="MCAP log of every tick")
    p.add_argument("--can-log", metavar="PATH", help="raw bus log (candump .log)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    run_mavlink.configure(p)
    from tools.foxglove_live import add_foxglove_argument

    add_foxglove_argument(p)


def _parse_pose(text: str) -> tuple[float, float, float]:
    """'x,y,yaw_deg' -> (x_m, y_m, yaw_rad); ValueError naming the option otherwise."""
    parts = text.split(",")
    try:
        x, y, yaw = (float(v) for v in parts)
    except ValueError:
        raise ValueError(f"--start-pose={text!r}: expected X,Y,YAW_DEG (three numbers)") from None
    return x, y, math.radians(yaw)


def _undock_result(args: argparse.Namespace, driver: Any, silent: str, summary: dict[str, Any],
                   stats: Any, interrupted: list[str]) -> int:
    """Print the --undock outcome; exit 0 when the staging pose was reached, else 1."""
    result = driver.result("interrupted by " + interrupted[0] if interrupted else "")
    if silent or summary.get("link_failure"):
        result["reason"] = silent or summary["link_failure"]
    ok = result["undocked"] and not result["reason"]
    result.update(undocked=ok, safe_stops=summary["safe_stops"], phase=summary["phase"])
    if args.json:
        print(json.dumps(result, default=str))
    else:
        print(f"dockpilot run --undock over {args.link}: "
              + ("UNDOCKED (staging pose reached)" if ok else f"NOT UNDOCKED ({result['reason']})"))
        if "est_staging_error_m" in result:
            print(f"  estimated error from the staging pose: "
                  f"{result['est_staging_error_m'] * 1e3:.1f} mm, "
                  f"{result['est_staging_heading_error_deg']:.2f} deg")
        print("  " + stats.format().replace("\n", "\n  "))
    return 0 if ok else 1


def _report_events(link: Any) -> None:
    """Print the link's new session events (vehicle found, lost, mode changes) on stderr."""
    events = getattr(link, "events", None)
    if events:
        for text in events:
            print(f"{PROG}: {text}", file=sys.stderr, flush=True)
        events.clear()


class _Opened(NamedTuple):
    """What `dockpilot run` opened from its arguments, before the controller exists."""

    cfg: Any
    link: Any
    clock: Any
    dock_ned: Any
    prior_pose: tuple[float, float, float]
    """Navigation prior (x_m, y_m, yaw_rad): --start-pose, else the scenario's [start]."""
    mavlink: bool


def _open(args: argparse.Namespace) -> _Opened | int:
    """Scenario, controller config and link from the arguments; 2 (printed) on bad input."""
    from bridge.links import open_link
    from controller.clock import MonotonicClock
    from firmware_sim.scenario import ScenarioError, load_scenario
    from tools.controller_config import ConfigError, controller_config_from_scenario
    from tools.usage import finite_float

    finite_float("--wait-s", args.wait_s, 0.1, 3600.0, allow_none=False)
    finite_float("--max-time", args.max_time, 0.1, 1e6, allow_none=False)
    finite_float("--prior-std", args.prior_std, 1e-4, 100.0, allow_none=False)
    mavlink = args.link.startswith("mavlink:")
    try:
        scenario = load_scenario(args.scenario, vehicle_type=args.vehicle)
        cfg = controller_config_from_scenario(scenario, rate_hz=args.rate,
                                              output="twist" if mavlink else None)
        if args.start_pose:
            pose = _parse_pose(args.start_pose)
        else:
            st = scenario.start
            pose = (st.x_m, st.y_m, math.radians(st.yaw_deg))
        clock = MonotonicClock()
        if mavlink:
            opts, dock_ned = run_mavlink.link_options(args, scenario)
        else:
            run_mavlink.reject_mavlink_options_on_can(args)
            opts, dock_ned = {"mode": "notifier", "log_path": args.can_log}, None
        link = open_link(args.link, clock_now=clock.now, **opts)
    except (ScenarioError, ConfigError, ValueError, NotImplementedError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:  # the bus could not be opened (no server, no vcan0, ...)
        print(f"{PROG}: error: cannot open link {args.link!r}: {' '.join(str(exc).split())}",
              file=sys.stderr)
        return 2
    return _Opened(cfg, link, clock, dock_ned, pose, mavlink)


def _controller(args: argparse.Namespace, opened: _Opened) -> tuple[Any, Any]:
    """(DockingController asked to dock or undock, UndockDriver or None)."""
    from controller.step import DockingController
    from controller.types import Pose2D
    from tools.undock import UndockDriver

    ctrl = DockingController(opened.cfg)
    if opened.dock_ned is not None:
        ctrl.estimator.set_dock_ned(opened.dock_ned)
    # MAVLink: the local pose initialises it; --undock: the dock pose (or the local pose) does
    if args.start_pose or not (opened.mavlink or args.undock):
        ctrl.initialise_pose(Pose2D(*opened.prior_pose), args.prior_std, math.radians(5.0))
    if args.undock:
        return ctrl, UndockDriver(ctrl, args.wait_s)
    ctrl.request_dock()
    return ctrl, None


def _open_writer(args: argparse.Namespace, opened: _Opened) -> tuple[Any, int]:
    """(MCAP / Foxglove writer or None, 0); (None, 2) printed when it cannot be opened."""
    if not (args.log or args.foxglove is not None):
        return None, 0
    from tools.foxglove_live import announce
    from tools.mcap_log import McapLogWriter

    try:
        writer = McapLogWriter(args.log, {"link": args.link, "controller": opened.cfg.to_dict()},
                               live_port=args.foxglove)
    except ValueError as exc:  # e.g. the --foxglove port is taken
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return None, 2
    announce(writer.live_port)
    return writer, 0


class _RunLoop:
    """The real-time tick: read, give up on silence, step, write, log, end when finished."""

    def __init__(self, args: argparse.Namespace, ctrl: Any, link: Any, writer: Any,
                 undock: Any) -> None:
        self.args, self.ctrl, self.link, self.writer, self.undock = (
            args, ctrl, link, writer, undock)
        self.required = tuple(ctrl.config.streams_required)
        self.heard: set[str] = set()
        self.t0_s: float | None = None
        self.docked_after_s: float | None = None
        """Time from the first tick to DOCKED [s]."""
        self.silent = ""
        """Why the run gave up on a silent vehicle ('' if it did not)."""
        self.done = False

    def tick(self, t_s: float, dt_s: float) -> None:
        """One control period."""
        if self.t0_s is None:
            self.t0_s = t_s
        meas = self.link.read(t_s)
        if len(self.heard) < len(self.required) and self._gave_up(t_s, meas):
            self.done = True
            return
        out = self.ctrl.step(meas, t_s, dt_s)
        for cmd in out.commands:
            self.link.write(cmd)
        tel = out.telemetry
        if self.writer is not None:
            self.writer.put("/tick", tel.to_record())
            for ev in out.events:
                self.writer.put("/event", {"t_s": t_s, **ev})
        self.done = self._finished(t_s, tel, out.events)
        _report_events(self.link)
        if getattr(self.link, "failure", ""):
            self.done = True

    def _gave_up(self, t_s: float, meas: Any) -> bool:
        """Note the streams heard; True (with the reason) once --wait-s passed without all."""
        required, heard = self.required, self.heard
        heard.update(n for n in required if math.isfinite(meas.ages_s.get(n, math.inf)))
        if len(heard) == len(required) or t_s - self.t0_s < self.args.wait_s:
            return False
        missing = ", ".join(n for n in required if n not in heard)
        self.silent = (f"no vehicle answered within {self.args.wait_s:g} s on "
                       f"{self.args.link}: never received {missing}")
        return True

    def _finished(self, t_s: float, tel: Any, events: Any) -> bool:
        """Docked (or undocked at staging), aborted: the run ends after this tick."""
        from controller.types import Phase

        if self.undock is not None:  # adopt the docked vehicle, undock, stop at staging
            for ev in events:
                print(f"{PROG}: {ev['event']}", file=sys.stderr, flush=True)
            return self.undock.after_tick(t_s, tel.phase, tel.mission.reason, tel.estimate.v_mps)
        if tel.phase == Phase.DOCKED and self.docked_after_s is None:
            self.docked_after_s = t_s - self.t0_s
            return True
        return tel.phase == Phase.ABORTED


def _run_until_done(runner: Any, loop: _RunLoop, mavlink: bool) -> tuple[Any, dict, list[str]]:
    """(loop stats, mission summary, signals that stopped it): run, hold, exit sequence.

    SIGINT / SIGTERM stop the runner (then the same exit sequence runs); the link and the
    writer are closed whatever happens.
    """
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupted: list[str] = []

    def _stop(signum: int, _frame: Any) -> None:
        interrupted.append(signal.Signals(signum).name)
        runner.stop()

    for s in previous:
        signal.signal(s, _stop)
    link = loop.link
    try:
        stats = runner.run(duration_s=loop.args.max_time, stop_when=lambda: loop.done)
        # hold the vehicle still for a moment after docking: zero commands, then close
        if loop.docked_after_s is not None:
            runner.run(duration_s=0.3)
        summary = loop.ctrl.summary()  # the docking run's, before the exit sequence below
        if mavlink:  # zero twist, HOLD, disarm (unless --stay-armed), acknowledged
            link.shutdown()
            runner.run(duration_s=6.0, stop_when=lambda: link.shutdown_done)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        link.close()
        if loop.writer is not None:
            loop.writer.close()
    return stats, summary, interrupted


def _docking_result(loop: _RunLoop, summary: dict[str, Any], stats: Any,
                    interrupted: list[str]) -> dict[str, Any]:
    """The JSON result of a docking run."""
    loop_summary = stats.summary()
    return {
        "docked": summary["docked"],
        "reason": loop.silent or summary["reason"] or (
            "interrupted by " + interrupted[0] if interrupted
            else ("" if summary["docked"] else "timed out")),
        "time_to_dock_s": loop.docked_after_s,
        "retries": summary["retries"],
        "direction_changes": summary["direction_changes"],
        "lateness_p99_us": loop_summary["lateness_p99_us"],
        "tick_compute_p99_us": loop_summary["tick_compute_p99_us"],
        "ticks": loop_summary["ticks"], "overruns": loop_summary["overruns"],
        "skipped": loop_summary["skipped"], "realtime": loop_summary["realtime"],
        "est_final_position_error_m": summary.get("est_final_position_error_m"),
        "est_final_lateral_error_m": summary.get("est_final_lateral_error_m"),
        "est_final_heading_error_deg": summary.get("est_final_heading_error_deg"),
        "safe_stops": summary["safe_stops"],
        "link": loop.link.stats(),
    }


def _print_docking(args: argparse.Namespace, result: dict[str, Any], stats: Any) -> None:
    """The human-readable outcome of a docking run."""
    status = "DOCKED" if result["docked"] else f"NOT DOCKED ({result['reason']})"
    print(f"dockpilot run over {args.link}: {status}")
    if result["time_to_dock_s"] is not None:
        print(f"  time to dock {result['time_to_dock_s']:.2f} s, retries {result['retries']}")
    if result["est_final_lateral_error_m"] is not None:
        lat_mm = result["est_final_lateral_error_m"] * 1e3
        print(f"  estimated final error: lateral {lat_mm:.2f} mm, heading "
              f"{result['est_final_heading_error_deg']:.3f} deg")
    print("  " + stats.format().replace("\n", "\n  "))


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot run`; see the module docstring for exit codes."""
    from controller.runner import FixedRateRunner

    opened = _open(args)
    if isinstance(opened, int):
        return opened
    link = opened.link
    ctrl, undock = _controller(args, opened)
    writer, code = _open_writer(args, opened)
    if code:
        link.close()
        return code
    loop = _RunLoop(args, ctrl, link, writer, undock)
    runner = FixedRateRunner(opened.clock, opened.cfg.rate_hz, loop.tick, realtime=args.realtime)
    stats, summary, interrupted = _run_until_done(runner, loop, opened.mavlink)
    failure = getattr(link, "failure", "")
    if failure and link.session.failure_kind == "connect":
        print(f"{PROG}: error: {failure} on {args.link}", file=sys.stderr)
        return 2
    if failure:  # a refusal at run time: the reason is the last line on stderr, exit 1
        _report_events(link)
        print(f"{PROG}: error: {failure}", file=sys.stderr)
        summary["reason"] = summary["link_failure"] = failure
    if undock is not None:
        return _undock_result(args, undock, loop.silent, summary, stats, interrupted)
    result = _docking_result(loop, summary, stats, interrupted)
    if args.json:
        print(json.dumps(result, default=str))
    else:
        _print_docking(args, result, stats)
    return 0 if result["docked"] else 1
