"""`dockpilot emulate`: the SIL vehicle emulator as its own real-time process (CAN or MAVLink).

    dockpilot emulate --link can:remote:ws://127.0.0.1:54701/ [--vehicle diffdrive|ackermann]
                      [--scenario FILE] [--faults SPEC] [--start pose|docked] [--seed N]
                      [--rate HZ]
                      [--duration S] [--print-schema]
    dockpilot emulate --link mavlink:tcpin:127.0.0.1:5760 [--dock-link mavlink:udpout:...]
                      [--signing-passphrase P | --signing-key-file F] [...]

With a `mavlink:` link the emulator is an ArduPilot Rover (firmware_sim.mavlink_vehicle);
`--dock-link` puts its dock camera's LANDING_TARGET on a link of its own (a detector process).
`--start docked` puts the vehicle on the dock, contact made and charging (the scenario's
[start] at = "docked"), for `dockpilot run --undock`.

Runs at a fixed rate with absolute deadlines until SIGINT or SIGTERM (exit code 0),
printing a one-line status every second. `--print-schema` lists every scenario key.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

DEFAULT_LINK = "can:remote:ws://127.0.0.1:54701/"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the emulate options to `parser`."""
    parser.add_argument("--link", default=DEFAULT_LINK,
                        help=f"CAN link string (default {DEFAULT_LINK}; also "
                             "can:socketcan:vcan0, can:virtual:CHANNEL)")
    parser.add_argument("--vehicle", choices=("diffdrive", "ackermann"), default=None,
                        help="vehicle type (overrides vehicle.type; without --scenario: that "
                             "type's built-in default scenario)")
    parser.add_argument("--scenario", default=None, metavar="FILE",
                        help="scenario TOML (default: the built-in default scenario)")
    parser.add_argument("--faults", default=None, metavar="SPEC",
                        help="fault SPEC, e.g. 'loss=0.05,dup=0.01,corrupt=0.001,delay=0.005,"
                             "jitter=0.002,reorder=0.01,busoff=10.0:0.5,freeze=imu@20:5,"
                             "encoder_glitch=left@12,dock_blackout=30:4' (overrides [faults])")
    parser.add_argument("--start", choices=("pose", "docked"), default=None,
                        help="docked: on the dock, contact made and charging (for "
                             "`dockpilot run --undock`); pose: the scenario's [start] pose "
                             "(default: the scenario's [start] at)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                        help="loop rate [Hz], 1..1000 (default 100: one loop per 10 ms "
                             "firmware tick)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after this much time [s] (default: run until interrupted)")
    parser.add_argument("--dock-link", default=None, metavar="LINK",
                        help="MAVLink only: the dock camera's own link for LANDING_TARGET, e.g. "
                             "mavlink:udpout:127.0.0.1:14600 (default: on --link)")
    parser.add_argument("--signing-passphrase", default=None, metavar="TEXT",
                        help="MAVLink only: sign with key sha256(TEXT) and refuse unsigned, "
                             "wrongly signed or replayed commands")
    parser.add_argument("--signing-key-file", default=None, metavar="FILE",
                        help="MAVLink only: the signing key (32 raw bytes or 64 hex characters)")
    parser.add_argument("--print-schema", action="store_true",
                        help="print every scenario key (type, default, range) and exit")


def _print_schema() -> None:
    from firmware_sim.scenario import schema_table

    for key, typ, default, allowed, doc in schema_table():
        print(f"{key:<42} {typ:<11} {default!s:<18} {allowed:<24} {doc}")


def run(args: argparse.Namespace) -> int:
    """Run the emulator until SIGINT/SIGTERM; exit 0 clean, 2 bad configuration, 1 link lost."""
    if args.print_schema:
        _print_schema()
        return 0
    stop = threading.Event()

    def _on_signal(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, stop)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _run(args: argparse.Namespace, stop: threading.Event) -> int:
    """Load, open, run; SIGINT/SIGTERM (already routed to `stop`) end the loop cleanly."""
    from bridge.bus import open_bus
    from firmware_sim.realtime import loop_period_s, run_realtime
    from firmware_sim.scenario import ScenarioError, load_scenario, with_faults, with_start
    from firmware_sim.vehicle import VehicleSim

    try:
        scenario = load_scenario(args.scenario, args.vehicle)
        if args.faults:
            scenario = with_faults(scenario, args.faults)
        if args.start:
            scenario = with_start(scenario, args.start)
    except (ScenarioError, OSError) as exc:
        print(f"dockpilot emulate: {exc}", file=sys.stderr)
        return 2
    if args.link.startswith("mavlink:"):
        from tools.emulate_mavlink import run_mavlink

        return run_mavlink(args, scenario, stop)
    if args.dock_link or args.signing_passphrase or args.signing_key_file:
        print("dockpilot emulate: --dock-link/--signing-*: need a mavlink: --link, got "
              f"{args.link!r}", file=sys.stderr)
        return 2
    try:
        bus = open_bus(args.link)
    except Exception as exc:  # noqa: BLE001 - any backend error is a configuration error here
        print(f"dockpilot emulate: cannot open {args.link}: {exc}", file=sys.stderr)
        return 2
    try:
        try:
            sim = VehicleSim(scenario, bus, seed=args.seed)
            period = loop_period_s(sim, args.rate)
        except ValueError as exc:
            print(f"dockpilot emulate: {exc}", file=sys.stderr)
            return 2
        print(f"dockpilot emulate: {scenario.vehicle.type} from {scenario.source}, "
              f"link {args.link}, seed {args.seed}, {1.0 / period:g} Hz, "
              f"faults {args.faults or 'from scenario'}", flush=True)
        try:
            stats = run_realtime(
                sim, args.rate, stop.is_set, duration_s=args.duration,
                emit=lambda line: print(line, flush=True),
            )
        except Exception as exc:  # noqa: BLE001 - a dead link ends the run with a message
            print(f"dockpilot emulate: link {args.link} failed at t={sim.t_s:.2f}s: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        print(f"dockpilot emulate: stopped at t={sim.t_s:.2f}s after {stats.cycles} cycles, "
              f"{stats.missed} missed, worst lateness {stats.worst_late_s * 1e3:.1f} ms",
              flush=True)
        return 0
    finally:
        try:
            bus.shutdown()
        except Exception:  # noqa: BLE001 - shutting down a dead link must not change the exit
            bus._is_shutdown = True  # python-can would retry (and fail loudly) in __del__
