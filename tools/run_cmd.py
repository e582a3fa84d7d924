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
from typing import Any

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


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot run`; see the module docstring for exit codes."""
    from bridge.links import open_link
    from controller.clock import MonotonicClock
    from controller.runner import FixedRateRunner
    from controller.step import DockingController
    from controller.types import Phase, Pose2D
    from firmware_sim.scenario import ScenarioError, load_scenario
    from tools.controller_config import ConfigError, controller_config_from_scenario
    from tools.undock import UndockDriver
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
            x, y, yaw = _parse_pose(args.start_pose)
        else:
            st = scenario.start
            x, y, yaw = st.x_m, st.y_m, math.radians(st.yaw_deg)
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

    ctrl = DockingController(cfg)
    if dock_ned is not None:
        ctrl.estimator.set_dock_ned(dock_ned)
    # MAVLink: the local pose initialises it; --undock: the dock pose (or the local pose) does
    if args.start_pose or not (mavlink or args.undock):
        ctrl.initialise_pose(Pose2D(x, y, yaw), args.prior_std, math.radians(5.0))
    undock = UndockDriver(ctrl, args.wait_s) if args.undock else None
    if undock is None:
        ctrl.request_dock()
    writer = None
    if args.log or args.foxglove is not None:
        from tools.foxglove_live import announce
        from tools.mcap_log import McapLogWriter

        try:
            writer = McapLogWriter(args.log, {"link": args.link, "controller": cfg.to_dict()},
                                   live_port=args.foxglove)
        except ValueError as exc:  # e.g. the --foxglove port is taken
            link.close()
            print(f"dockpilot run: error: {exc}", file=sys.stderr)
            return 2
        announce(writer.live_port)
    state: dict[str, Any] = {"t_docked": None, "t0": None, "done": False, "silent": ""}
    required = tuple(cfg.streams_required)
    heard: set[str] = set()

    def tick(t_s: float, dt_s: float) -> None:
        if state["t0"] is None:
            state["t0"] = t_s
        meas = link.read(t_s)
        if len(heard) < len(required):
            heard.update(n for n in required if math.isfinite(meas.ages_s.get(n, math.inf)))
            if len(heard) < len(required) and t_s - state["t0"] >= args.wait_s:
                missing = ", ".join(n for n in required if n not in heard)
                state["silent"] = (f"no vehicle answered within {args.wait_s:g} s on "
                                   f"{args.link}: never received {missing}")
                state["done"] = True
                return
        out = ctrl.step(meas, t_s, dt_s)
        for cmd in out.commands:
            link.write(cmd)
        tel = out.telemetry
        if writer is not None:
            writer.put("/tick", tel.to_record())
            for ev in out.events:
                writer.put("/event", {"t_s": t_s, **ev})
        if undock is not None:  # adopt the docked vehicle, undock, stop at staging
            state["done"] = undock.after_tick(t_s, tel.phase, tel.mission.reason,
                                              tel.estimate.v_mps)
            for ev in out.events:
                print(f"{PROG}: {ev['event']}", file=sys.stderr, flush=True)
        elif tel.phase == Phase.DOCKED and state["t_docked"] is None:
            state["t_docked"] = t_s - state["t0"]
            state["done"] = True
        elif tel.phase == Phase.ABORTED:
            state["done"] = True
        _report_events(link)
        if getattr(link, "failure", ""):
            state["done"] = True

    runner = FixedRateRunner(clock, cfg.rate_hz, tick, realtime=args.realtime)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupted = []

    def _stop(signum: int, _frame: Any) -> None:
        interrupted.append(signal.Signals(signum).name)
        runner.stop()

    for s in previous:
        signal.signal(s, _stop)
    try:
        stats = runner.run(duration_s=args.max_time, stop_when=lambda: state["done"])
        # hold the vehicle still for a moment after docking: zero commands, then close
        if state["t_docked"] is not None:
            runner.run(duration_s=0.3)
        summary = ctrl.summary()  # the docking run's, before the exit sequence below
        if mavlink:  # zero twist, HOLD, disarm (unless --stay-armed), acknowledged
            link.shutdown()
            runner.run(duration_s=6.0, stop_when=lambda: link.shutdown_done)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        link.close()
        if writer is not None:
            writer.close()
    loop = stats.summary()
    failure = getattr(link, "failure", "")
    if failure and link.session.failure_kind == "connect":
        print(f"{PROG}: error: {failure} on {args.link}", file=sys.stderr)
        return 2
    if failure:  # a refusal at run time: the reason is the last line on stderr, exit 1
        _report_events(link)
        print(f"{PROG}: error: {failure}", file=sys.stderr)
        summary["reason"] = summary["link_failure"] = failure
    if undock is not None:
        return _undock_result(args, undock, state["silent"], summary, stats, interrupted)
    result = {
        "docked": summary["docked"],
        "reason": state["silent"] or summary["reason"] or (
            "interrupted by " + interrupted[0] if interrupted
            else ("" if summary["docked"] else "timed out")),
        "time_to_dock_s": state["t_docked"],
        "retries": summary["retries"],
        "direction_changes": summary["direction_changes"],
        "lateness_p99_us": loop["lateness_p99_us"],
        "tick_compute_p99_us": loop["tick_compute_p99_us"],
        "ticks": loop["ticks"], "overruns": loop["overruns"], "skipped": loop["skipped"],
        "realtime": loop["realtime"],
        "est_final_position_error_m": summary.get("est_final_position_error_m"),
        "est_final_lateral_error_m": summary.get("est_final_lateral_error_m"),
        "est_final_heading_error_deg": summary.get("est_final_heading_error_deg"),
        "safe_stops": summary["safe_stops"],
        "link": link.stats(),
    }
    if args.json:
        print(json.dumps(result, default=str))
    else:
        status = "DOCKED" if result["docked"] else f"NOT DOCKED ({result['reason']})"
        print(f"dockpilot run over {args.link}: {status}")
        if result["time_to_dock_s"] is not None:
            print(f"  time to dock {result['time_to_dock_s']:.2f} s, retries {result['retries']}")
        if result["est_final_lateral_error_m"] is not None:
            lat_mm = result["est_final_lateral_error_m"] * 1e3
            print(f"  estimated final error: lateral {lat_mm:.2f} mm, heading "
                  f"{result['est_final_heading_error_deg']:.3f} deg")
        print("  " + stats.format().replace("\n", "\n  "))
    return 0 if result["docked"] else 1
