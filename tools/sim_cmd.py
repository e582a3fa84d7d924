"""`dockpilot sim`: the main job, a lockstep SIL docking run with summary, MCAP log and PNG plot."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

DEFAULT_LOG = "out/sim.mcap"
DEFAULT_PLOT = "out/sim.png"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot sim` arguments to parser p."""
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML (default: built-in)")
    p.add_argument("--vehicle", choices=("diffdrive", "ackermann"),
                   help="vehicle type (default: the scenario's)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--faults", metavar="SPEC", help="fault injection, e.g. loss=0.05,dup=0.01")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate [Hz] (default: scenario, 100)")
    p.add_argument("--max-time", type=float, default=90.0, metavar="S",
                   help="give up after this much simulated time [s] (default 90)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the lockstep run on the wall clock (SCHED_FIFO if permitted)")
    p.add_argument("--log", default=DEFAULT_LOG, metavar="PATH",
                   help=f"MCAP log (default {DEFAULT_LOG}; 'none' to skip)")
    p.add_argument("--plot", default=DEFAULT_PLOT, metavar="PATH",
                   help=f"PNG plot (default {DEFAULT_PLOT}; 'none' to skip)")
    p.add_argument("--can-log", metavar="PATH", help="also record the raw bus (candump .log)")
    p.add_argument("--bus", choices=("lockstep", "virtual"), default="lockstep",
                   help="in-process bus: lockstep (default, fastest) or python-can's virtual "
                        "bus; both give the identical run")
    p.add_argument("--wire", choices=("can", "mavlink"), default="can",
                   help="wire between emulator and controller: can (default) or mavlink "
                        "(the emulator as an ArduPilot Rover; --can-log then writes a .tlog)")
    p.add_argument("--cycles", type=int, default=0, metavar="N",
                   help="run N dock/undock cycles in one lockstep run (default: one docking)")
    p.add_argument("--start", choices=("pose", "docked"), default=None,
                   help="docked: start on the dock, adopt it as DOCKED and undock to the "
                        "staging pose (with --cycles: as the first cycle); pose: the "
                        "scenario's [start] pose (default: the scenario's [start] at)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from tools.foxglove_live import add_foxglove_argument

    add_foxglove_argument(p)


def load_run_scenario(args: argparse.Namespace) -> Any:
    """Scenario from --scenario/--vehicle/--faults/--start (errors name the key and value)."""
    from firmware_sim.scenario import load_scenario, with_faults, with_start

    scenario = load_scenario(args.scenario, vehicle_type=args.vehicle)
    if getattr(args, "faults", None):
        scenario = with_faults(scenario, args.faults)
    if getattr(args, "start", None):
        scenario = with_start(scenario, args.start)
    return scenario


def _opt_path(value: str | None) -> str | None:
    return None if value in (None, "", "none") else value


def format_summary(s: dict[str, Any]) -> str:
    """Readable multi-line summary of a SIL run (figures against ground truth)."""
    docked = "DOCKED" if s["docked"] else f"NOT DOCKED ({s['reason']})"
    ttd = s["time_to_dock_s"]
    lines = [
        f"dockpilot sim: {s['vehicle']}, seed {s['seed']}: {docked}",
        f"  final error (ground truth): position {s['final_position_error_m'] * 1000:.1f} mm "
        f"(x {s['final_x_m'] * 1000:+.1f} mm: contact press-in), lateral "
        f"{s['final_lateral_error_m'] * 1000:.2f} mm, heading "
        f"{s['final_heading_error_deg']:.3f} deg",
        f"  time to dock {ttd:.2f} s" if ttd is not None else "  time to dock: -",
        f"  retries {s['retries']}, direction changes {s['direction_changes']}",
        "  phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in s["phase_times_s"].items()),
        f"  estimator: final-approach position error RMS "
        f"{_mm(s['est_error_final_approach_rms_m'])} mm (max "
        f"{_mm(s['est_error_final_approach_max_m'])} mm); dock-sensor outliers injected "
        f"{s['outliers_injected']}, rejected by the gate {s['outliers_rejected']}",
        f"  loop: {s['sim_time_s']:.2f} s simulated in {s['wall_time_s']:.3f} s wall "
        f"({s['speedup']:.0f}x real time; then {s['post_time_s']:.3f} s for the records and the "
        f"log); tick compute p99 {s['tick_compute_p99_us']:.0f} us "
        f"(max {s['tick_compute_max_us']:.0f} us); wake-up lateness p99 "
        f"{s['lateness_p99_us']:.0f} us",
    ]
    if s["safe_stops"]:
        lines.append("  safe stops: " + "; ".join(s["safe_stops"]))
    return "\n".join(lines)


def _mm(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x * 1000:.2f}"


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot sim`; exit 0 when docked, 1 when not, 2 on bad input."""
    from firmware_sim.scenario import ScenarioError
    from tools.controller_config import ConfigError
    from tools.sil import run_sil
    from tools.usage import UsageError

    if args.cycles < 0:
        raise UsageError(f"--cycles={args.cycles}: expected an integer >= 1 (0: one docking)")
    if not (math.isfinite(args.max_time) and args.max_time > 0):
        raise UsageError(f"--max-time={args.max_time}: expected a finite time > 0 [s]")
    max_time = args.max_time if not args.cycles else max(args.max_time, 90.0 * args.cycles)
    if args.foxglove is not None and not args.realtime:
        print(f"dockpilot sim: error: --foxglove={args.foxglove}: a live view needs --realtime "
              "(a lockstep run is over before a viewer connects)", file=sys.stderr)
        return 2
    try:
        scenario = load_run_scenario(args)
        with terminate_as_interrupt():
            result = run_sil(scenario, seed=args.seed, rate_hz=args.rate,
                             max_time_s=max_time, realtime=args.realtime, bus=args.bus,
                             wire=args.wire, log_path=_opt_path(args.log),
                             can_log_path=_opt_path(args.can_log), live_port=args.foxglove,
                             cycles=args.cycles)
    except (ScenarioError, ConfigError, ValueError) as exc:
        print(f"dockpilot sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # --log / --can-log not writable
        raise UsageError(f"cannot write {exc.filename!r}: {exc.strerror}; expected a writable "
                         "--log / --can-log path") from None
    except KeyboardInterrupt:  # SIGINT or SIGTERM: the log was closed by run_sil's finally
        print("dockpilot sim: interrupted (the log was closed)", file=sys.stderr)
        return 130
    summary = result.summary()
    ok = summary["undock"]["undocked"] if "undock" in summary else summary["docked"]
    plot = _opt_path(args.plot)
    if plot:
        from tools.plot import plot_run

        staging = scenario_staging(scenario)
        try:
            outcome = "docked" if summary["docked"] else "not docked"
            if "undock" in summary:
                outcome = "undocked" if ok else "not undocked"
            plot_run(result.ticks, plot, staging_pose=staging,
                     title=f"dockpilot sim ({summary['vehicle']}, seed {args.seed}): {outcome}")
        except OSError as exc:
            raise UsageError(f"--plot={plot!r}: cannot write ({exc.strerror})") from None
        summary["plot"] = str(Path(plot))
    if _opt_path(args.log):
        summary["log"] = str(Path(args.log))
    if _opt_path(args.can_log):
        summary["can_log"] = str(Path(args.can_log))
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_undock(summary) if "undock" in summary else format_summary(summary))
        if result.cycles:
            from tools.cycles import cycles_summary

            c = cycles_summary(result.cycles)
            print(f"  cycles {c['cycles']}: docked {c['docked']}, undocked {c['undocked']}, "
                  f"stopped {c['stopped']}" + (f" ({'; '.join(c['stop_reasons'])})"
                                               if c["stop_reasons"] else ""))
        for key in ("log", "can_log", "plot"):
            if key in summary:
                print(f"  wrote {summary[key]}")
    return 0 if ok else 1


def format_undock(s: dict[str, Any]) -> str:
    """Readable summary of a docked-start run (`--start docked`): adopted, undocked, errors."""
    u = s["undock"]
    status = "UNDOCKED (staging pose reached)" if u["undocked"] else f"NOT UNDOCKED ({u['reason']})"
    lines = [f"dockpilot sim: {s['vehicle']}, seed {s['seed']}, started docked: {status}"]
    if u["adopted"]:
        lines.append(f"  adopted as DOCKED at t = {u['t_adopted_s']:.2f} s")
    lines.append(f"  final error from the staging pose (ground truth): "
                 f"{u['staging_error_m'] * 1000:.1f} mm, {u['staging_heading_error_deg']:.2f} deg")
    lines.append(f"  {s['sim_time_s']:.2f} s simulated in {s['wall_time_s']:.3f} s wall")
    if s["safe_stops"]:
        lines.append("  safe stops: " + "; ".join(s["safe_stops"]))
    return "\n".join(lines)


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt inside the block, so the log is finished either way."""
    def _raise(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, _raise)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def scenario_staging(scenario: Any) -> tuple[float, float]:
    """Staging position (x, y) [m] the controller uses for this scenario."""
    from tools.controller_config import controller_config_from_scenario

    p = controller_config_from_scenario(scenario).mission.staging_pose_dock
    return (p.x_m, p.y_m)
