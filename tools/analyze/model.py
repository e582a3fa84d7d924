"""The in-memory log every reader produces, and the figure specs plots and report share."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np


class AnalyzeError(ValueError):
    """Bad input for `dockpilot analyze` (one line for the user, exit code 2)."""


@dataclass
class LogData:
    """One log read into columns: channel -> {column: array}, plus config and events.

    kind: "mcap" (dockpilot run log), "tlog" (MAVLink telemetry log) or "can" (bus log).
    Every channel has a "t_s" column [s]; string columns are numpy object arrays.
    """

    path: str
    kind: str
    config: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    truncated: str = ""
    """Empty, or what was wrong at the end of a file cut short (read with --partial)."""
    messages: int = 0


def autopilot_modes(ch: dict[str, dict[str, np.ndarray]],
                    t_end: float) -> list[tuple[str, float, float]]:
    """Spans of the autopilot's mode from a .tlog's HEARTBEAT channel (others' heartbeats out)."""
    hb = ch.get("HEARTBEAT")
    if hb is None or "mode" not in hb:
        return []
    sel = hb["mode"] != ""
    return spans(hb["t_s"][sel], hb["mode"][sel], t_end)


class Series(NamedTuple):
    """One line of a panel: label, x values, y values, matplotlib-style line style."""

    label: str
    x: np.ndarray
    y: np.ndarray
    style: str = "-"


class Panel(NamedTuple):
    """One plot: name (file stem), title, axis labels, series.

    kind: "time" (series over t, phases shaded), "stack" (one time axis per series, for
    signals of different scales), "xy" (trajectory, equal axes) or "hist".
    """

    name: str
    title: str
    xlabel: str
    ylabel: str
    series: list[Series]
    kind: str = "time"
    log_y: bool = False


class Figures(NamedTuple):
    """What to draw for one log: panels, phase spans (name, t0_s, t1_s), xy markers."""

    panels: list[Panel]
    phases: list[tuple[str, float, float]]
    markers: list[tuple[str, float, float]]
    """Points drawn on every xy panel: (label, x_m, y_m), e.g. the dock and staging pose."""


def spans(t: np.ndarray, labels: np.ndarray,
          t_end: float | None = None) -> list[tuple[str, float, float]]:
    """Runs of equal labels as (label, t_start, t_end); a run ends where the next one starts,
    the last at t_end (default: the last sample)."""
    if len(t) == 0:
        return []
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate(([0], change))
    ends = [float(t[i]) for i in change] + [float(t[-1]) if t_end is None else t_end]
    return [(str(labels[s]), float(t[s]), e) for s, e in zip(starts, ends, strict=True)]
