"""Metrics of wire logs: a MAVLink .tlog (any autopilot) and a decoded CAN log."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tools.analyze.model import LogData, autopilot_modes

GAP_FACTOR = 3.0
"""An interval longer than GAP_FACTOR x the median interval of a stream counts as a gap."""


def _f(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def stream_stats(t: np.ndarray) -> dict[str, Any]:
    """Count, rate [Hz], median/max interval [s] and gaps of one message stream."""
    out: dict[str, Any] = {"count": len(t)}
    if len(t) > 1:
        dt = np.diff(t)
        med = float(np.median(dt))
        span = float(t[-1] - t[0])
        out.update({"rate_hz": _f((len(t) - 1) / span) if span > 0 else None,
                    "median_interval_s": _f(med), "max_interval_s": _f(np.max(dt)),
                    "gaps": int(np.count_nonzero(dt > GAP_FACTOR * med)) if med > 0 else 0})
    return out


def _hold(t_cmd: np.ndarray, v_cmd: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of a command stream at times t (NaN before the first command)."""
    i = np.searchsorted(t_cmd, t, side="right") - 1
    out = np.where(i >= 0, v_cmd[np.clip(i, 0, None)], np.nan)
    return out


def tlog_tracking(ch: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """Commanded (SET_POSITION_TARGET_LOCAL_NED) vs measured speed and yaw rate, RMS."""
    cmd = ch.get("SET_POSITION_TARGET_LOCAL_NED")
    out: dict[str, Any] = {}
    if cmd is None:
        return out
    lp, att = ch.get("LOCAL_POSITION_NED"), ch.get("ATTITUDE")
    if lp is not None:
        v_meas = np.hypot(lp["vx"], lp["vy"])
        v_cmd = _hold(cmd["t_s"], np.hypot(cmd["vx"], cmd["vy"]), lp["t_s"])
        e = (v_cmd - v_meas)[np.isfinite(v_cmd)]
        out["speed_tracking_rms_mps"] = _f(math.sqrt(np.mean(e * e))) if len(e) else None
    if att is not None:
        w_cmd = _hold(cmd["t_s"], cmd["yaw_rate"], att["t_s"])
        e = (w_cmd - att["yawspeed"])[np.isfinite(w_cmd)]
        out["yaw_rate_tracking_rms_radps"] = _f(math.sqrt(np.mean(e * e))) if len(e) else None
    return out


def tlog_metrics(data: LogData) -> dict[str, Any]:
    """Trajectory extent, modes over time, tracking, message rates and gaps of a .tlog."""
    ch = data.channels
    t_end = max(float(c["t_s"][-1]) for c in ch.values())
    out: dict[str, Any] = {"log": data.path, "format": "tlog", "messages": data.messages,
                           "duration_s": _f(t_end), "bad_packets": data.config.get("bad_packets")}
    if "HEARTBEAT" in ch:
        out["modes"] = [{"mode": m, "t_start_s": a, "t_end_s": b}
                        for m, a, b in autopilot_modes(ch, t_end)]
    lp = ch.get("LOCAL_POSITION_NED")
    if lp is not None:
        step = np.hypot(np.diff(lp["x"]), np.diff(lp["y"]))
        out["trajectory"] = {"samples": len(lp["t_s"]), "distance_m": _f(np.sum(step)),
                             "final_north_m": _f(lp["x"][-1]), "final_east_m": _f(lp["y"][-1]),
                             "max_speed_mps": _f(np.max(np.hypot(lp["vx"], lp["vy"])))}
    out.update(tlog_tracking(ch))
    out["message_rates"] = {k: stream_stats(v["t_s"]) for k, v in sorted(ch.items())}
    if data.truncated:
        out["truncated"] = data.truncated
    return out


def can_metrics(data: LogData) -> dict[str, Any]:
    """Frames per DBC message, rates, gaps, signal ranges, unknown ids of a CAN log."""
    out: dict[str, Any] = {"log": data.path, "format": "can", "frames": data.messages,
                           "unknown_ids": data.config.get("unknown_ids", {}),
                           "decode_errors": data.config.get("decode_errors", 0)}
    msgs: dict[str, Any] = {}
    for name, cols in sorted(data.channels.items()):
        stats = stream_stats(cols["t_s"])
        stats["signals"] = {k: {"min": _f(np.nanmin(v)), "max": _f(np.nanmax(v)),
                                "mean": _f(np.nanmean(v))}
                            for k, v in cols.items() if k != "t_s" and np.isfinite(v).any()}
        msgs[name] = stats
    out["messages"] = msgs
    return out
