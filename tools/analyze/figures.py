"""What to draw for a log (Figures specs): shared by the PNG plots and the HTML report."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tools.analyze.metrics_run import period_s
from tools.analyze.model import Figures, LogData, Panel, Series, autopilot_modes, spans

MAX_CAN_PANELS = 12
E2E_SIGNALS = ("CRC", "Counter", "Checksum", "AliveCounter")


def run_figures(data: LogData) -> Figures:
    """Trajectory, errors, speed, yaw rate and lateness of a dockpilot run log."""
    c = data.channels["tick"]
    t = c["t_s"]
    has_truth = "truth.x_m" in c and np.isfinite(c["truth.x_m"]).any()
    g = "truth" if has_truth else "est"
    traj = [Series("estimate (EKF)", c["est.x_m"], c["est.y_m"], "--")]
    if has_truth:
        traj.insert(0, Series("ground truth", c["truth.x_m"], c["truth.y_m"], "-"))
    errs = [Series("distance to goal [m]", t, np.hypot(c[f"{g}.x_m"], c[f"{g}.y_m"])),
            Series("|lateral| [m]", t, np.abs(c[f"{g}.y_m"]))]
    if has_truth:
        errs.append(Series("|estimate - truth| [m]", t,
                           np.hypot(c["est.x_m"] - c["truth.x_m"], c["est.y_m"] - c["truth.y_m"])))
    speed = [Series("commanded v [m/s]", t, c.get("twist.v_mps", np.full(len(t), np.nan)), "--"),
             Series(f"measured v ({g}) [m/s]", t, c.get(f"{g}.v_mps", c["est.v_mps"]))]
    yaw = [Series("commanded omega [rad/s]", t,
                  c.get("twist.omega_radps", np.full(len(t), np.nan)), "--"),
           Series(f"measured omega ({g}) [rad/s]", t,
                  c.get(f"{g}.omega_radps", c["est.omega_radps"]))]
    period = period_s(data, t)
    rel = t - t[0] if len(t) else t
    late = np.clip(rel - np.floor(rel / period + 1e-6) * period, 0, None) * 1e6 if len(t) else t
    panels = [
        Panel("trajectory", "trajectory in the dock frame", "x_dock [m]", "y_dock [m]", traj,
              "xy"),
        Panel("errors", "errors over time", "t [s]", "error [m]", errs, log_y=True),
        Panel("speed", "speed vs command", "t [s]", "v [m/s]", speed),
        Panel("yaw_rate", "yaw rate vs command", "t [s]", "omega [rad/s]", yaw),
        Panel("lateness", "loop wake-up lateness (vs the fixed-rate grid)", "lateness [us]",
              "ticks", [Series("lateness", late, late)], "hist"),
    ]
    mission = (data.config.get("controller") or {}).get("mission") or {}
    staging = mission.get("staging_pose_dock") or [-0.7, 0.0, 0.0]
    markers = [("dock goal", 0.0, 0.0), ("staging pose", float(staging[0]), float(staging[1]))]
    return Figures(panels, spans(t, c["phase"].astype(str)), markers)


def tlog_figures(data: LogData) -> Figures:
    """Trajectory, speed and yaw rate vs command, message intervals of a .tlog; modes shaded."""
    ch = data.channels
    panels: list[Panel] = []
    lp, att = ch.get("LOCAL_POSITION_NED"), ch.get("ATTITUDE")
    cmd = ch.get("SET_POSITION_TARGET_LOCAL_NED")
    if lp is not None:
        panels.append(Panel("trajectory", "LOCAL_POSITION_NED trajectory", "east y [m]",
                            "north x [m]", [Series("position", lp["y"], lp["x"])], "xy"))
        sp = [Series("measured speed [m/s]", lp["t_s"], np.hypot(lp["vx"], lp["vy"]))]
        if cmd is not None:
            sp.append(Series("commanded speed [m/s]", cmd["t_s"], np.hypot(cmd["vx"], cmd["vy"]),
                             "--"))
        panels.append(Panel("speed", "speed vs command", "t [s]", "v [m/s]", sp))
    if att is not None:
        yr = [Series("ATTITUDE.yawspeed [rad/s]", att["t_s"], att["yawspeed"])]
        if cmd is not None:
            yr.append(Series("commanded yaw rate [rad/s]", cmd["t_s"], cmd["yaw_rate"], "--"))
        panels.append(Panel("yaw_rate", "yaw rate vs command", "t [s]", "omega [rad/s]", yr))
    busiest = sorted(ch, key=lambda k: -len(ch[k]["t_s"]))[:6]
    panels.append(Panel("message_intervals", "message intervals (gaps show as spikes)", "t [s]",
                        "interval [s]", [Series(k, ch[k]["t_s"][1:], np.diff(ch[k]["t_s"]))
                                         for k in busiest if len(ch[k]["t_s"]) > 1]))
    t_end = max(float(c["t_s"][-1]) for c in ch.values())
    phases = autopilot_modes(ch, t_end)
    return Figures(panels, phases, [])


def can_figures(data: LogData) -> Figures:
    """Decoded CAN signals over time, one panel per DBC message."""
    panels = []
    units = data.config.get("units", {})
    for name, cols in sorted(data.channels.items(), key=lambda kv: -len(kv[1]["t_s"])):
        unit = units.get(name, {})
        keys = [k for k in cols if k != "t_s" and np.isfinite(cols[k]).any()]
        keys.sort(key=lambda k: k in E2E_SIGNALS)  # payload first, CRC/counter last
        series = [Series(f"{k} [{unit[k]}]" if unit.get(k) else k, cols["t_s"], cols[k])
                  for k in keys]
        panels.append(Panel(f"can_{name}", f"CAN {name}: decoded signals", "t [s]", "value",
                            series, "stack"))
    return Figures(panels[:MAX_CAN_PANELS], [], [])


def figures_for(data: LogData) -> Figures:
    """Figures of a log of any kind."""
    if data.kind == "mcap":
        return run_figures(data)
    if data.kind == "tlog":
        return tlog_figures(data)
    return can_figures(data)


def overlay(logs: list[LogData]) -> Figures:
    """Several logs' figures merged panel by panel (labels prefixed by the log name)."""
    figs = [figures_for(d) for d in logs]
    if len(figs) == 1:
        return figs[0]
    merged: dict[str, Panel] = {}
    for d, f in zip(logs, figs, strict=True):
        stem = Path(d.path).stem
        for p in f.panels:
            series = [s._replace(label=f"{stem}: {s.label}") for s in p.series]
            if p.name in merged:
                merged[p.name] = merged[p.name]._replace(series=merged[p.name].series + series)
            else:
                merged[p.name] = p._replace(series=series)
    return Figures(list(merged.values()), figs[0].phases, figs[0].markers)
