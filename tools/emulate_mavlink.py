"""`dockpilot emulate --link mavlink:...`: the emulated ArduPilot Rover as a real-time process.

Opens the link (and `--dock-link`) with bridge.mavlink_transport, loads the signing key
(bridge.mavlink_signing), runs firmware_sim.mavlink_vehicle.MavlinkVehicle at a fixed rate on
the wall clock (firmware_sim.realtime) until SIGINT/SIGTERM (exit 0), one status line per
second. Bad options, links or keys: one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any

from firmware_sim.scenario import Scenario

PROG = "dockpilot emulate"


def _signing_key(args: argparse.Namespace) -> bytes | None:
    """The signing key from --signing-passphrase or --signing-key-file (None: no signing)."""
    from bridge.mavlink_signing import key_from_passphrase, load_key_file

    if args.signing_passphrase is not None and args.signing_key_file is not None:
        raise ValueError("--signing-passphrase and --signing-key-file: give one of them")
    if args.signing_key_file is not None:
        return load_key_file(args.signing_key_file)
    if args.signing_passphrase is not None:
        return key_from_passphrase(args.signing_passphrase)
    return None


def _open(link: str, what: str) -> Any:
    """Open a mavlink: link string's transport (ValueError/OSError naming it)."""
    from bridge.mavlink_transport import open_transport, parse_mavlink_link

    spec = parse_mavlink_link(link)
    if spec.kind == "pipe":
        raise ValueError(f"{what} = {link!r}: 'pipe' is for in-process lockstep runs only")
    return open_transport(spec)


def _where(link: str, transport: Any) -> str:
    """The link string with the port actually bound (tcpin/udpin on port 0)."""
    port = getattr(transport, "port", None)
    if isinstance(port, int) and link.rsplit(":", 1)[-1] == "0":
        return f"{link.rsplit(':', 1)[0]}:{port}"
    return link


def run_mavlink(args: argparse.Namespace, scenario: Scenario, stop: threading.Event) -> int:
    """Run the MAVLink emulator until `stop` is set (or --duration); the exit code."""
    from firmware_sim.mavlink_vehicle import MavlinkVehicle, status_line
    from firmware_sim.realtime import loop_period_s, run_realtime

    transports: list[Any] = []
    try:
        key = _signing_key(args)
        transports.append(_open(args.link, "--link"))
        if args.dock_link:
            transports.append(_open(args.dock_link, "--dock-link"))
        vehicle = MavlinkVehicle(scenario, args.seed, transports[0],
                                 camera_transport=transports[1] if args.dock_link else None,
                                 signing_key=key, unix_time_s=time.time)
        period = loop_period_s(vehicle, args.rate)
    except (ValueError, OSError) as exc:
        for t in transports:
            t.close()
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    try:
        dock = _where(args.dock_link, transports[1]) if args.dock_link else "on --link"
        print(f"{PROG}: ArduPilot Rover (system {vehicle.system_id}) from {scenario.source}, "
              f"link {_where(args.link, transports[0])}, dock camera {dock}, seed {args.seed}, "
              f"{1.0 / period:g} Hz, signing {'on' if key else 'off'}, "
              f"faults {args.faults or 'from scenario'}", flush=True)
        try:
            stats = run_realtime(vehicle, args.rate, stop.is_set, duration_s=args.duration,
                                 emit=lambda line: print(line, flush=True), status=status_line)
        except Exception as exc:  # noqa: BLE001 - a dead link ends the run with a message
            print(f"{PROG}: link {args.link} failed at t={vehicle.t_s:.2f}s: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        print(f"{PROG}: stopped at t={vehicle.t_s:.2f}s after {stats.cycles} cycles, "
              f"{stats.missed} missed, worst lateness {stats.worst_late_s * 1e3:.1f} ms; "
              f"{status_line(vehicle, stats)}", flush=True)
        return 0
    finally:
        for t in transports:
            t.close()
