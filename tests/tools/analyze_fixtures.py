"""Logs for the analyze tests, made at test time: a lockstep SIL run (MCAP + candump), tlogs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2


def sim_run(out_dir: Path, seed: int = 1, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """`dockpilot sim --json --log --can-log` in a subprocess; its JSON plus the paths."""
    log, can_log = out_dir / f"sim{seed}.mcap", out_dir / f"sim{seed}.log"
    proc = subprocess.run(
        [sys.executable, "-m", "tools.cli", "sim", "--json", "--seed", str(seed), "--log",
         str(log), "--can-log", str(can_log), "--plot", "none", *extra],
        capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode in (0, 1), proc.stderr
    return {"summary": json.loads(proc.stdout), "log": log, "can_log": can_log}


def analyze(*args: str) -> subprocess.CompletedProcess[str]:
    """`dockpilot analyze ARGS` in a subprocess (stdout, stderr and exit code as a user sees)."""
    return subprocess.run([sys.executable, "-m", "tools.cli", "analyze", *args],
                          capture_output=True, text=True, timeout=300, check=False)


def autopilot_messages(mav: Any, t_s: float, i: int) -> list[Any]:
    """What a Rover autopilot streams at t_s: a square-ish drive with a mode change at 2 s."""
    mode = 15 if t_s >= 2.0 else 0  # GUIDED after MANUAL (ArduPilot Rover custom_mode)
    v, w = 0.5, 0.2 * math.sin(t_s)
    yaw = 0.2 * (1 - math.cos(t_s))
    x, y = 0.5 * t_s * math.cos(yaw), 0.5 * t_s * math.sin(yaw)
    ms = int(t_s * 1000)
    out = [mav.local_position_ned_encode(ms, x, y, 0.0, v * math.cos(yaw), v * math.sin(yaw), 0),
           mav.attitude_encode(ms, 0.0, 0.0, yaw, 0.0, 0.0, w)]
    if i % 10 == 0:
        out.append(mav.heartbeat_encode(10, 3, 1 | 128 if mode else 1, mode, 4))
    if mode:
        out.append(mav.set_position_target_local_ned_encode(
            ms, 1, 1, 8, 1479, 0, 0, 0, 0.52, 0.0, 0, 0, 0, 0, 0.0, w + 0.01))
    return out


def write_tlog(path: Path, seconds: float = 6.0, rate_hz: float = 20.0,
               t0_us: int = 1_700_000_000_000_000) -> Path:
    """A .tlog as autopilots and GCSs write it: 8-byte big-endian usec time + MAVLink 2 packet."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(path, "wb") as f:
        for i in range(int(seconds * rate_hz)):
            t = i / rate_hz
            for msg in autopilot_messages(mav, t, i):
                f.write((t0_us + int(t * 1e6)).to_bytes(8, "big") + msg.pack(mav))
    return path
