"""Readable terminal table of analysis results (one column per log) and the config diff."""

from __future__ import annotations

from typing import Any

HEADLINE = {
    "mcap": ("docked", "reason", "time_to_dock_s", "final_position_error_m",
             "final_lateral_error_m", "final_heading_error_deg", "final_errors_from", "retries",
             "cross_track_final_approach_rms_m", "speed_tracking_rms_mps",
             "yaw_rate_tracking_rms_radps", "est_position_error_rms_m", "nis_mean", "nees_mean",
             "lateness_p50_us", "lateness_p99_us", "lateness_max_us", "overruns",
             "command_saturation_share", "ticks"),
    "tlog": ("messages", "duration_s", "bad_packets", "speed_tracking_rms_mps",
             "yaw_rate_tracking_rms_radps"),
    "can": ("frames", "decode_errors"),
}


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return "-" if v is None else ("yes" if v else "no")
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) or "-"
    return str(v)


def format_table(rows: list[dict[str, Any]], comparison: dict[str, Any] | None = None) -> str:
    """Metric-per-line table; several logs side by side; then phases, modes, events."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in HEADLINE.get(r.get("format", ""), ()) if k in r and k not in keys]
    extra = [k for k in ("phase_times_s", "fault_onsets_by_class", "unknown_ids")
             if any(r.get(k) for r in rows)]
    names = [str(r["log"]) for r in rows]
    width = max([len(k) for k in keys + extra] + [6])
    cols = [max(len(n), 12) for n in names]
    lines = ["metric".ljust(width) + "  " + "  ".join(n.ljust(c) for n, c in zip(names, cols,
                                                                                  strict=True))]
    for k in keys + extra:
        lines.append(k.ljust(width) + "  " + "  ".join(
            _fmt(r.get(k)).ljust(c) for r, c in zip(rows, cols, strict=True)))
    for r in rows:
        if r.get("modes"):
            lines.append(f"{r['log']}: modes " + ", ".join(
                f"{m['mode']} @{m['t_start_s']:.1f}s" for m in r["modes"]))
        if r.get("message_rates"):
            lines.append(f"{r['log']}: message rates " + ", ".join(
                f"{k} {_fmt(v.get('rate_hz'))} Hz ({v.get('gaps', 0)} gaps)"
                for k, v in r["message_rates"].items()))
        if r.get("messages") and isinstance(r["messages"], dict):
            lines.append(f"{r['log']}: frames " + ", ".join(
                f"{k} {v['count']} @{_fmt(v.get('rate_hz'))} Hz" for k, v in r["messages"].items()))
        if r.get("events"):
            lines.append(f"{r['log']}: events")
            lines += [f"  {e.get('t_s', 0):8.2f} s  {e.get('event', '')}" for e in r["events"]]
        if r.get("truncated"):
            lines.append(f"{r['log']}: {r['truncated']}")
    if comparison and comparison.get("config_differences"):
        lines.append("configuration differences:")
        for k, vals in comparison["config_differences"].items():
            lines.append(f"  {k}: " + " | ".join(_fmt(v) for v in vals))
    return "\n".join(lines)
