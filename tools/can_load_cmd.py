"""`dockpilot can-load [--json] [--schedule full|diffdrive|ackermann] [--dbc PATH]`.

Bus load of the DBC's frame schedule at its cycle times (GenMsgCycleTime), in bit/s and percent
of 250k / 500k / 1M bit/s, counting worst-case bit stuffing. Frame length on the wire for a
classic frame with n data bytes (Davis, Burns, Bril, Lukkien 2007, eq. 1; includes the 3-bit
interframe space):

    standard 11-bit ID:  8n + 47 + floor((34 + 8n - 1) / 4)   -> 135 bits for n = 8
    extended 29-bit ID:  8n + 67 + floor((54 + 8n - 1) / 4)   -> 160 bits for n = 8

Schedules: "full" counts every DBC message, i.e. BOTH DD_CMD and ACK_CMD (and STEER_FB) although
a vehicle uses one drive type -- the conservative default; "diffdrive" / "ackermann" count what
one vehicle of that type sends and receives (DBC attribute DpVehicleType).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from bridge.wire import Wire

BITRATES = {"250k": 250_000, "500k": 500_000, "1m": 1_000_000}
"""Reference bit rates [bit/s] for the load percentages."""
SCHEDULES = {
    "full": ("any", "diffdrive", "ackermann"),
    "diffdrive": ("any", "diffdrive"),
    "ackermann": ("any", "ackermann"),
}
"""Which DpVehicleType values each schedule counts."""
SCHEDULE_NOTES = {
    "full": "every DBC frame, both DD_CMD and ACK_CMD (+STEER_FB): conservative, a vehicle "
            "uses only one drive type",
    "diffdrive": "differential-drive vehicle: DD_CMD, no ACK_CMD/STEER_FB",
    "ackermann": "Ackermann vehicle: ACK_CMD + STEER_FB, no DD_CMD",
}


def frame_bits_worst_case(dlc: int, extended: bool = False) -> int:
    """Bits on the wire of one classic CAN data frame with `dlc` bytes, worst-case stuffing."""
    if not 0 <= dlc <= 8:
        raise ValueError(f"dlc = {dlc!r}: expected 0..8 for classic CAN")
    g = 54 if extended else 34  # bits exposed to stuffing besides the data
    overhead = 67 if extended else 47
    return 8 * dlc + overhead + (g + 8 * dlc - 1) // 4


def bus_load(wire: Wire, schedule: str = "full") -> dict[str, Any]:
    """Load summary of `schedule` for the DBC behind `wire`: bits_per_s, percents, frame rows."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule = {schedule!r}: expected one of {sorted(SCHEDULES)}")
    rows = []
    for m in wire.messages.values():
        if m.vehicle_type not in SCHEDULES[schedule]:
            continue
        bits = frame_bits_worst_case(m.length)
        rate_hz = 1.0 / m.cycle_time_s
        rows.append({
            "name": m.name, "id": f"0x{m.arb_id:03X}", "dlc": m.length,
            "cycle_ms": round(m.cycle_time_s * 1000.0, 3), "rate_hz": round(rate_hz, 3),
            "sender": ",".join(m.senders), "bits_per_frame": bits,
            "bits_per_s": round(bits * rate_hz, 1),
        })
    total = sum(r["bits_per_s"] for r in rows)
    out: dict[str, Any] = {
        "schedule": schedule,
        "schedule_note": SCHEDULE_NOTES[schedule],
        "worst_case_bit_stuffing": True,
        "frames_per_s": round(sum(r["rate_hz"] for r in rows), 3),
        "bits_per_s": round(total, 1),
    }
    for label, rate in BITRATES.items():
        out[f"load_percent_{label}"] = round(100.0 * total / rate, 3)
    out["frames"] = rows
    return out


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the can-load options."""
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--schedule", choices=sorted(SCHEDULES), default="full",
                        help="frames to count (default: full = every DBC frame, conservative)")
    parser.add_argument("--dbc", default=None, help="DBC file (default: the packaged one)")


def run(args: argparse.Namespace) -> int:
    """Print the bus load; exit code 0 (2 when --dbc is not a usable DBC file)."""
    from tools.usage import UsageError

    try:
        wire = Wire(args.dbc)
    except OSError as exc:
        raise UsageError(f"--dbc={args.dbc!r}: cannot read ({exc.strerror}); expected a DBC "
                         "file such as bridge/dbc/dockpilot.dbc") from None
    except Exception as exc:  # noqa: BLE001 - cantools' parse errors have no common base
        raise UsageError(f"--dbc={args.dbc!r}: not a usable dockpilot DBC file "
                         f"({type(exc).__name__}: {exc})") from None
    result = bus_load(wire, args.schedule)
    result["schedules"] = {
        name: {k: v for k, v in bus_load(wire, name).items() if k != "frames"}
        for name in SCHEDULES
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"CAN bus load of {wire.dbc_path.name}, schedule '{args.schedule}' "
          f"({result['schedule_note']}), worst-case bit stuffing")
    print(f"{'frame':<11} {'id':>5} {'dlc':>3} {'cycle':>8} {'rate':>9} {'bits':>5} "
          f"{'bit/s':>9}  sender")
    for r in result["frames"]:
        print(f"{r['name']:<11} {r['id']:>5} {r['dlc']:>3} {r['cycle_ms']:>5g} ms "
              f"{r['rate_hz']:>6.2f} Hz {r['bits_per_frame']:>5} {r['bits_per_s']:>9.1f}  "
              f"{r['sender']}")
    print(f"total: {result['frames_per_s']:.2f} frames/s, {result['bits_per_s']:.0f} bit/s = "
          + ", ".join(f"{result[f'load_percent_{k}']:.2f} % of {k}" for k in BITRATES))
    for name, s in result["schedules"].items():
        if name != args.schedule:
            print(f"  ({name}: {s['bits_per_s']:.0f} bit/s = {s['load_percent_500k']:.2f} % "
                  f"of 500k)")
    return 0
