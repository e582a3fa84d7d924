"""`dockpilot run` over MAVLink: the options, the dock database, the link's keyword options.

    --dock-link LINK              LANDING_TARGET from a detector on a second link
    --dock-local N,E,YAW_DEG      the dock's pose in the autopilot's local NED frame
    --dock-db FILE --dock ID      the same from a dock database (TOML):
                                      [[dock]]
                                      id = "garage"
                                      north_m = 12.0
                                      east_m = -5.0
                                      yaw_deg = 60.0          # heading of a docked vehicle
                                      fiducial_id = 7         # optional: LANDING_TARGET target_num
                                      fiducial_x_m = 0.5      # optional: fiducial on the dock axis
    --signing-key-file FILE | --signing-passphrase TEXT   MAVLink 2 signing
    --stay-armed, --tlog PATH, --heartbeat-timeout S, --twist-message, --cruise-speed

Errors name the option, the value and what was expected (ValueError; the caller prints one
line and exits 2).
"""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path
from typing import Any, NamedTuple

from controller.frames import DockNed


class DockEntry(NamedTuple):
    """One dock of a dock database: local NED pose, fiducial id and position on its axis."""

    dock_id: str
    dock_ned: DockNed
    fiducial_id: int | None
    fiducial_x_m: float | None


def configure(p: argparse.ArgumentParser) -> None:
    """Add the MAVLink options of `dockpilot run` to parser p."""
    g = p.add_argument_group("MAVLink vehicles (--link mavlink:...)")
    g.add_argument("--dock-link", metavar="LINK",
                   help="second link carrying LANDING_TARGET, e.g. mavlink:udpin:127.0.0.1:14600")
    g.add_argument("--dock-local", metavar="N,E,YAW_DEG",
                   help="dock pose in the autopilot's local NED frame [m, m, deg clockwise "
                        "from north] (default: the scenario's [autopilot] dock pose)")
    g.add_argument("--dock-db", metavar="FILE", help="dock database TOML ([[dock]] entries)")
    g.add_argument("--dock", metavar="ID", help="which dock of --dock-db")
    g.add_argument("--signing-key-file", metavar="FILE",
                   help="MAVLink 2 signing key: 32 raw bytes or 64 hex characters")
    g.add_argument("--signing-passphrase", metavar="TEXT",
                   help="MAVLink 2 signing key = sha256(TEXT), as MAVProxy's 'signing setup'")
    g.add_argument("--signing-timestamp-file", metavar="FILE",
                   help="keeps the signing timestamp monotonic across restarts "
                        "(default: KEYFILE.timestamp, or none with a passphrase)")
    g.add_argument("--stay-armed", action="store_true",
                   help="on exit: HOLD but do not disarm")
    g.add_argument("--tlog", metavar="PATH", help="record all MAVLink traffic (.tlog)")
    g.add_argument("--heartbeat-timeout", type=float, default=10.0, metavar="S",
                   help="wait this long for the vehicle's HEARTBEAT [s] (default 10)")
    g.add_argument("--twist-message", choices=("position_target", "attitude"),
                   default="position_target",
                   help="SET_POSITION_TARGET_LOCAL_NED (default) or SET_ATTITUDE_TARGET")
    g.add_argument("--cruise-speed", type=float, default=1.0, metavar="MPS",
                   help="the vehicle's CRUISE_SPEED (thrust 1) for --twist-message attitude")


def parse_dock_local(text: str) -> DockNed:
    """'N,E,YAW_DEG' -> DockNed (ValueError naming --dock-local)."""
    try:
        n, e, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--dock-local={text!r}: expected N,E,YAW_DEG (three numbers: "
                         "north [m], east [m], heading [deg clockwise from north])") from None
    if not all(math.isfinite(v) for v in (n, e, yaw)):
        raise ValueError(f"--dock-local={text!r}: expected finite numbers")
    return DockNed(n, e, math.radians(yaw))


def load_dock_db(path: str, dock_id: str | None) -> DockEntry:
    """The entry `dock_id` of a dock database file (ValueError naming the file and key)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"--dock-db={path!r}: cannot read it ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"--dock-db={path!r}: not valid TOML ({exc})") from None
    docks = data.get("dock")
    if not isinstance(docks, list) or not docks:
        raise ValueError(f"--dock-db={path!r}: expected [[dock]] entries")
    ids = [str(d.get("id")) for d in docks if isinstance(d, dict)]
    if dock_id is None:
        if len(docks) != 1:
            raise ValueError(f"--dock: required with --dock-db={path!r} (docks: "
                             f"{', '.join(ids)})")
        dock_id = ids[0]
    for d in docks:
        if isinstance(d, dict) and str(d.get("id")) == dock_id:
            return _entry(path, dock_id, d)
    raise ValueError(f"--dock={dock_id!r}: not in --dock-db={path!r} (docks: {', '.join(ids)})")


def _entry(path: str, dock_id: str, d: dict[str, Any]) -> DockEntry:
    values = {}
    for key in ("north_m", "east_m", "yaw_deg"):
        v = d.get(key)
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"--dock-db={path!r}: dock {dock_id!r} {key}={v!r}: expected a "
                             "number")
        values[key] = float(v)
    fid = d.get("fiducial_id")
    if fid is not None and not (isinstance(fid, int) and 0 <= fid <= 255):
        raise ValueError(f"--dock-db={path!r}: dock {dock_id!r} fiducial_id={fid!r}: "
                         "expected an integer 0..255")
    fx = d.get("fiducial_x_m")
    if fx is not None and not (isinstance(fx, int | float) and abs(fx) <= 5.0):
        raise ValueError(f"--dock-db={path!r}: dock {dock_id!r} fiducial_x_m={fx!r}: "
                         "expected -5..5 m")
    return DockEntry(dock_id, DockNed(values["north_m"], values["east_m"],
                                      math.radians(values["yaw_deg"])), fid,
                     None if fx is None else float(fx))


def dock_for(args: argparse.Namespace, scenario: Any) -> DockEntry:
    """The dock to dock on: local NED pose, fiducial id and position (from the options)."""
    fiducial_x = float(scenario.dock.fiducial_x_m)
    if args.dock_local and args.dock_db:
        raise ValueError("--dock-local and --dock-db: give one of them")
    if args.dock and not args.dock_db:
        raise ValueError(f"--dock={args.dock!r}: needs --dock-db FILE")
    if args.dock_local:
        return DockEntry("--dock-local", parse_dock_local(args.dock_local), None, fiducial_x)
    if args.dock_db:
        entry = load_dock_db(args.dock_db, args.dock)
        return entry._replace(fiducial_x_m=fiducial_x if entry.fiducial_x_m is None
                              else entry.fiducial_x_m)
    ap = scenario.autopilot
    return DockEntry("scenario", DockNed(ap.dock_north_m, ap.dock_east_m,
                                         math.radians(ap.dock_yaw_deg)), None, fiducial_x)


def signer_for(args: argparse.Namespace) -> Any:
    """A bridge.mavlink_signing.Signer from the signing options (None: signing off)."""
    from bridge.mavlink_signing import Signer, key_from_passphrase, load_key_file

    if args.signing_key_file and args.signing_passphrase:
        raise ValueError("--signing-key-file and --signing-passphrase: give one of them")
    ts_path = args.signing_timestamp_file
    if args.signing_key_file:
        key = load_key_file(args.signing_key_file)
        ts_path = ts_path or str(args.signing_key_file) + ".timestamp"
    elif args.signing_passphrase:
        key = key_from_passphrase(args.signing_passphrase)
    else:
        return None
    return Signer(key, timestamp_path=ts_path)


def link_options(args: argparse.Namespace, scenario: Any) -> tuple[dict[str, Any], DockNed]:
    """open_link keyword options of a MAVLink `dockpilot run`, and the dock's NED pose."""
    from bridge.mavlink_session import SessionConfig
    from controller.types import Pose2D

    if not (math.isfinite(args.heartbeat_timeout) and 0.5 <= args.heartbeat_timeout <= 600):
        raise ValueError(f"--heartbeat-timeout={args.heartbeat_timeout!r}: expected 0.5..600 s")
    if not (math.isfinite(args.cruise_speed) and 0.05 <= args.cruise_speed <= 50):
        raise ValueError(f"--cruise-speed={args.cruise_speed!r}: expected 0.05..50 m/s")
    dock = dock_for(args, scenario)
    opts: dict[str, Any] = {
        "session": SessionConfig(heartbeat_timeout_s=args.heartbeat_timeout,
                                 stay_armed=args.stay_armed),
        "signer": signer_for(args),
        "fiducial_dock": Pose2D(dock.fiducial_x_m or 0.0, 0.0, 0.0),
        "fiducial_id": dock.fiducial_id,
        "command": args.twist_message,
        "cruise_speed_mps": args.cruise_speed,
        "tlog_path": args.tlog,
    }
    if args.dock_link:
        if not args.dock_link.startswith("mavlink:"):
            raise ValueError(f"--dock-link={args.dock_link!r}: expected a mavlink: link, e.g. "
                             "mavlink:udpin:127.0.0.1:14600")
        opts["dock_link"] = args.dock_link
    return opts, dock.dock_ned


def reject_mavlink_options_on_can(args: argparse.Namespace) -> None:
    """ValueError if a MAVLink-only option is given with a CAN link."""
    for opt, value in (("--dock-link", args.dock_link), ("--dock-local", args.dock_local),
                       ("--dock-db", args.dock_db), ("--signing-key-file", args.signing_key_file),
                       ("--signing-passphrase", args.signing_passphrase),
                       ("--tlog", args.tlog), ("--stay-armed", args.stay_armed or None)):
        if value is not None:
            raise ValueError(f"{opt}: only for MAVLink links (--link mavlink:...), got "
                             f"--link {args.link!r}")
