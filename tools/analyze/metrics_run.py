"""Metrics of a dockpilot run log (MCAP): the `dockpilot sim --json` docking keys and more.

Docking keys are named and computed as `dockpilot sim --json` does (tools/sil.py): final
errors from the last tick's ground truth (the estimate when the log has no truth), time to
dock = first tick in DOCKED, phase times = the sum of each tick's dt by the phase it ended in
(dt: time since the previous tick, one period for the first). Loop lateness is measured against
the fixed-rate grid (t0 + k * period) the runner keeps.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from tools.analyze.model import LogData

_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?")


def _f(x: float) -> float | None:
    """JSON-safe float."""
    x = float(x)
    return x if math.isfinite(x) else None


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return _f(math.sqrt(float(np.mean(x * x)))) if len(x) else None


def _max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return _f(float(np.max(x))) if len(x) else None


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def period_s(data: LogData, t: np.ndarray) -> float:
    """Control period [s]: 1/rate_hz of the logged configuration, else the median dt."""
    rate = (data.config.get("controller") or {}).get("rate_hz")
    if isinstance(rate, int | float) and rate > 0:
        return 1.0 / float(rate)
    return float(np.median(np.diff(t))) if len(t) > 1 else math.nan


def tick_dt(t: np.ndarray, period: float) -> np.ndarray:
    """Each tick's dt [s] as the runner passed it (one period for the first tick)."""
    dt = np.empty_like(t)
    if len(t):
        dt[0] = period
        dt[1:] = np.diff(t)
    return dt


def phase_times(phase: np.ndarray, dt: np.ndarray) -> dict[str, float]:
    """Time per phase [s] in order of first appearance (same sums as the controller's)."""
    out: dict[str, float] = {}
    names, first, inverse = np.unique(phase.astype(str), return_index=True, return_inverse=True)
    sums = np.bincount(inverse, weights=dt, minlength=len(names))
    for i in np.argsort(first):
        out[str(names[i])] = float(sums[i])
    return out


def _truth_or_est(c: dict[str, np.ndarray]) -> tuple[str, str]:
    """("truth", "ground truth") when the log has truth, else ("est", "estimate")."""
    if "truth.x_m" in c and np.isfinite(c["truth.x_m"]).any():
        return "truth", "ground truth"
    return "est", "estimate"


def docking_metrics(data: LogData) -> dict[str, Any]:
    """The docking keys of `dockpilot sim --json` from the log's /tick records."""
    c = data.channels["tick"]
    t = c["t_s"]
    if len(t) == 0:
        return {"docked": False, "reason": "no /tick records", "ticks": 0}
    phase = c["phase"].astype(str)
    period = period_s(data, t)
    g, source = _truth_or_est(c)
    x, y, yaw = c[f"{g}.x_m"][-1], c[f"{g}.y_m"][-1], c[f"{g}.yaw_rad"][-1]
    docked_i = np.flatnonzero(phase == "DOCKED")
    out: dict[str, Any] = {
        "docked": bool(phase[-1] == "DOCKED"),
        "reason": str(c["reason"][-1]) if "reason" in c and c["reason"][-1] else "",
        "final_position_error_m": _f(math.hypot(x, y)),
        "final_lateral_error_m": _f(abs(y)),
        "final_heading_error_deg": _f(abs(math.degrees(yaw))),
        "final_x_m": _f(x),
        "final_errors_from": source,
        "time_to_dock_s": float(t[docked_i[0]]) if len(docked_i) else None,
        "retries": int(c["retries"][-1]) if "retries" in c else 0,
        "phase_times_s": phase_times(phase, tick_dt(t, period)),
        "sim_time_s": _f(t[-1]),
        "ticks": len(t),
    }
    if "est.outliers_rejected" in c:
        out["outliers_rejected"] = int(np.nan_to_num(c["est.outliers_rejected"][-1]))
    if g == "truth":
        fa = (phase == "FINAL_APPROACH") & (c.get("est.valid", np.ones(len(t))) > 0)
        err = np.hypot(c["est.x_m"] - c["truth.x_m"], c["est.y_m"] - c["truth.y_m"])[fa]
        out["est_error_final_approach_rms_m"] = _rms(err)
        out["est_error_final_approach_max_m"] = _max(err)
    for key in ("seed",):
        if key in data.config:
            out[key] = data.config[key]
    vehicle = (data.config.get("controller") or {}).get("vehicle")
    if vehicle:
        out["vehicle"] = vehicle
    return out


def tracking_metrics(data: LogData) -> dict[str, Any]:
    """Cross-track, speed and yaw-rate tracking, estimator error and consistency."""
    c = data.channels["tick"]
    phase = c["phase"].astype(str)
    g, _ = _truth_or_est(c)
    fa = phase == "FINAL_APPROACH"
    out: dict[str, Any] = {
        "cross_track_final_approach_rms_m": _rms(c[f"{g}.y_m"][fa]),
        "cross_track_final_approach_max_m": _max(np.abs(c[f"{g}.y_m"][fa])),
    }
    meas_v = c.get(f"{g}.v_mps", c.get("est.v_mps"))
    meas_w = c.get(f"{g}.omega_radps", c.get("est.omega_radps"))
    moving = np.isin(phase, ("NAVIGATE", "FINAL_APPROACH", "BACKOUT", "UNDOCK"))
    if meas_v is not None and "twist.v_mps" in c:
        out["speed_tracking_rms_mps"] = _rms((c["twist.v_mps"] - meas_v)[moving])
    if meas_w is not None and "twist.omega_radps" in c:
        out["yaw_rate_tracking_rms_radps"] = _rms((c["twist.omega_radps"] - meas_w)[moving])
    if "est.nis_last" in c:
        nis = c["est.nis_last"]
        nis = nis[np.isfinite(nis)]
        out["nis_mean"] = _f(np.mean(nis)) if len(nis) else None
    if g == "truth":
        valid = c.get("est.valid", np.ones(len(phase))) > 0
        ex = (c["est.x_m"] - c["truth.x_m"])[valid]
        ey = (c["est.y_m"] - c["truth.y_m"])[valid]
        eyaw = _wrap(c["est.yaw_rad"] - c["truth.yaw_rad"])[valid]
        out["est_position_error_rms_m"] = _rms(np.hypot(ex, ey))
        out["est_heading_error_rms_deg"] = _rms(np.degrees(eyaw))
        if "est.std_x_m" in c:
            sx, sy, syaw = (c[k][valid] for k in ("est.std_x_m", "est.std_y_m", "est.std_yaw_rad"))
            with np.errstate(divide="ignore", invalid="ignore"):
                nees = (ex / sx) ** 2 + (ey / sy) ** 2 + (eyaw / syaw) ** 2
            nees = nees[np.isfinite(nees)]
            out["nees_mean"] = _f(np.mean(nees)) if len(nees) else None
            out["nees_dof"] = 3
    return out


def loop_metrics(data: LogData) -> dict[str, Any]:
    """Loop timing (lateness against the fixed-rate grid, overruns) and command saturation."""
    c = data.channels["tick"]
    t = c["t_s"]
    period = period_s(data, t)
    out: dict[str, Any] = {}
    if len(t) > 1 and math.isfinite(period):
        rel = t - t[0]
        k = np.floor(rel / period + 1e-6)
        late_us = np.clip(rel - k * period, 0.0, None) * 1e6
        dt = np.diff(t)
        out.update({
            "lateness_p50_us": _f(np.percentile(late_us, 50)),
            "lateness_p99_us": _f(np.percentile(late_us, 99)),
            "lateness_max_us": _f(np.max(late_us)),
            "overruns": int(np.count_nonzero(dt > 1.5 * period)),
            "ticks_skipped": int(np.sum(np.clip(np.round(dt / period) - 1, 0, None))),
        })
    ctrl = data.config.get("controller") or {}
    sat = np.zeros(len(t), dtype=bool)
    if "cmd.left_mps" in c and ctrl.get("max_wheel_speed_mps"):
        lim = float(ctrl["max_wheel_speed_mps"]) * (1 - 1e-6)
        sat = (np.abs(c["cmd.left_mps"]) >= lim) | (np.abs(c["cmd.right_mps"]) >= lim)
    elif "cmd.steer_rad" in c and ctrl.get("steer_limit_rad"):
        sat = np.abs(c["cmd.steer_rad"]) >= float(ctrl["steer_limit_rad"]) * (1 - 1e-6)
    out["command_saturation_share"] = _f(np.mean(sat)) if len(t) else None
    return out


def fault_metrics(data: LogData) -> dict[str, Any]:
    """Faults and link/E2E errors by class (onsets of each fault text, numbers blanked)."""
    c = data.channels["tick"]
    classes: dict[str, int] = {}
    if "fault" in c:
        faults = c["fault"].astype(str)
        onset = np.flatnonzero((faults != "") & (np.concatenate(([""], faults[:-1])) != faults))
        for i in onset:
            key = _NUMBER.sub("#", faults[i].split(":")[0]).strip()
            classes[key] = classes.get(key, 0) + 1
    return {
        "fault_onsets_by_class": classes,
        "safe_stops": [e.get("reason") or e.get("event", "") for e in data.events
                       if e.get("phase") == "SAFE_STOP"],
        "events": [dict(e) for e in data.events],
    }


def run_metrics(data: LogData) -> dict[str, Any]:
    """Every metric of a dockpilot run log, flat (events last)."""
    out = {"log": data.path, "format": "mcap"}
    out.update(docking_metrics(data))
    if len(data.channels["tick"]["t_s"]):
        out.update(tracking_metrics(data))
        out.update(loop_metrics(data))
        out.update(fault_metrics(data))
    if data.truncated:
        out["truncated"] = data.truncated
    return out
