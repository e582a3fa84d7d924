"""MAVLink telemetry log (.tlog) -> LogData, for a log from dockpilot or any autopilot/GCS.

A .tlog is a stream of (8-byte big-endian time [us since the epoch], MAVLink packet) pairs, as
pymavlink, MAVProxy and ground stations write it. Every message type becomes a channel of its
numeric fields; HEARTBEAT also gets a "mode" column: the autopilot's mode name, "" for the
heartbeats of components that are not an autopilot (GCS, companion computer, camera: autopilot
MAV_AUTOPILOT_INVALID), whose custom_mode means nothing.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from tools.analyze.model import AnalyzeError, LogData

MAV_AUTOPILOT_INVALID = 8
"""HEARTBEAT.autopilot of a component that is not a flight controller."""
MAVLINK_STX = (0xFE, 0xFD)
"""First byte of a MAVLink 1 / MAVLink 2 packet (the byte after the first timestamp)."""


def check_tlog(path: str) -> None:
    """AnalyzeError unless path looks like a .tlog (timestamp, then a MAVLink start byte)."""
    with open(path, "rb") as f:
        head = f.read(9)
    if not head:
        raise AnalyzeError(f"{path}: empty file, expected a MAVLink .tlog")
    if len(head) < 9 or head[8] not in MAVLINK_STX:
        raise AnalyzeError(f"{path}: not a MAVLink .tlog (byte 8 is not a MAVLink start byte "
                           "0xFE/0xFD after the 8-byte timestamp)")


def _fields(msg: Any) -> dict[str, float]:
    """Numeric scalar fields of a pymavlink message."""
    out = {}
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, int | float) and not isinstance(v, bool):
            out[name] = float(v)
    return out


def read_tlog(path: str, *, progress: bool = False, allow_truncated: bool = False) -> LogData:
    """Read every MAVLink message of a .tlog into per-type columns; AnalyzeError if none."""
    from pymavlink import mavutil
    from tqdm import tqdm

    check_tlog(path)
    conn = mavutil.mavlink_connection(path, robust_parsing=True, dialect="ardupilotmega")
    rows: dict[str, list[dict[str, float]]] = {}
    modes: list[str] = []
    bad = 0
    n = 0
    size = os.path.getsize(path)
    bar = tqdm(total=size, unit="B", unit_scale=True, desc=path, disable=not progress,
               leave=False)
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                bad += 1
                continue
            rec = _fields(msg)
            rec["t_s"] = float(getattr(msg, "_timestamp", math.nan))
            rec["sysid"] = float(msg.get_srcSystem())
            rec["compid"] = float(msg.get_srcComponent())
            rows.setdefault(kind, []).append(rec)
            n += 1
            if kind == "HEARTBEAT":
                modes.append(mavutil.mode_string_v10(msg) if msg.autopilot != MAV_AUTOPILOT_INVALID
                             else "")
            if progress and n % 4096 == 0:
                bar.n = conn.f.tell()
                bar.refresh()
    except Exception as exc:  # noqa: BLE001 - pymavlink raises many kinds on damaged input
        raise AnalyzeError(f"{path}: cannot parse the .tlog ({type(exc).__name__}: {exc})"
                           ) from None
    finally:
        bar.close()
    leftover = conn.mav.buf_len() if hasattr(conn.mav, "buf_len") else 0
    conn.close()
    if n == 0:
        raise AnalyzeError(f"{path}: no MAVLink message could be decoded ({bad} bad packets)")
    data = LogData(path=path, kind="tlog", messages=n)
    if leftover:
        detail = f"truncated: the last packet is incomplete ({leftover} bytes) after {n} messages"
        if not allow_truncated:
            raise AnalyzeError(f"{path}: .tlog is {detail}; --partial analyses what was read")
        data.truncated = detail
    t0 = min(r[0]["t_s"] for r in rows.values())
    for kind, recs in rows.items():
        keys = list(recs[0])
        cols = {k: np.array([r.get(k, math.nan) for r in recs], dtype=float) for k in keys}
        cols["t_s"] = cols["t_s"] - t0
        data.channels[kind] = cols
    if modes:
        data.channels["HEARTBEAT"]["mode"] = np.array(modes, dtype=object)
    data.config = {"bad_packets": bad, "start_time_unix_s": t0}
    return data
