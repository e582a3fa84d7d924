"""One self-contained interactive HTML report (Plotly, its JS inlined: opens offline).

Layout: the metrics table of each log, the xy panels (trajectory), then every time panel in
one figure with linked time axes (zoom one, all follow) under a phase timeline, then the
histograms.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from tools.analyze.model import Figures, Panel

MAX_POINTS = 20000
PHASE_COLORS = ("#9ecae1", "#fdae6b", "#a1d99b", "#bcbddc", "#fc9272", "#d9d9d9", "#c7e9c0")


def _xy(x: np.ndarray, y: np.ndarray) -> tuple[list[float | None], list[float | None]]:
    step = max(1, len(x) // MAX_POINTS)
    xs, ys = x[::step], y[::step]
    return ([None if not np.isfinite(v) else float(v) for v in xs],
            [None if not np.isfinite(v) else float(v) for v in ys])


def _timeline(fig: Any, phases: list[tuple[str, float, float]], row: int) -> None:
    import plotly.graph_objects as go

    colors: dict[str, str] = {}
    for name, t0, t1 in phases:
        first = name not in colors
        color = colors.setdefault(name, PHASE_COLORS[len(colors) % len(PHASE_COLORS)])
        fig.add_trace(go.Bar(x=[max(t1 - t0, 1e-3)], base=[t0], y=["phase"], orientation="h",
                             marker_color=color, name=name, legendgroup="phase",
                             showlegend=first, hovertext=f"{name}: {t0:.2f}-{t1:.2f} s"),
                      row=row, col=1)
        fig.add_vrect(x0=t0, x1=t1, fillcolor=color, opacity=0.15, line_width=0,
                      row="all", col=1)


def _time_figure(panels: list[Panel], phases: list[tuple[str, float, float]]) -> Any:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    top = 1 if phases else 0  # the phase timeline row, when the log has phases or modes
    rows = len(panels) + top
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True,
                        vertical_spacing=min(0.04, 60.0 / (260.0 * rows)),
                        row_heights=[0.4] * top + [1.0] * len(panels),
                        subplot_titles=["phase timeline"] * top + [p.title for p in panels])
    if phases:
        _timeline(fig, phases, 1)
    for i, p in enumerate(panels, start=1 + top):
        for s in p.series:
            x, y = _xy(s.x, s.y)
            fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=s.label,
                                     showlegend=len(p.series) > 1,
                                     line={"dash": "dash" if s.style == "--" else "solid"}),
                          row=i, col=1)
        fig.update_yaxes(title_text=p.ylabel, type="log" if p.log_y else "linear", row=i, col=1)
    fig.update_xaxes(title_text="t [s]", row=rows, col=1)
    fig.update_layout(height=260 * rows, barmode="overlay", hovermode="x unified",
                      margin={"t": 40, "b": 40})
    return fig


def _xy_figure(panel: Panel, figs: Figures) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure()
    for s in panel.series:
        x, y = _xy(s.x, s.y)
        fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=s.label,
                                 line={"dash": "dash" if s.style == "--" else "solid"}))
    for label, x, y in figs.markers:
        fig.add_trace(go.Scatter(x=[x], y=[y], mode="markers", name=label,
                                 marker={"size": 12, "symbol": "star" if "dock" in label
                                         else "square"}))
    fig.update_layout(title=panel.title, xaxis_title=panel.xlabel, yaxis_title=panel.ylabel,
                      height=520)
    fig.update_yaxes(scaleanchor="x", scaleratio=1)
    return fig


def _hist_figure(panel: Panel) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure([go.Histogram(x=_xy(s.x, s.y)[1], name=s.label, nbinsx=50)
                     for s in panel.series])
    fig.update_layout(title=panel.title, xaxis_title=panel.xlabel, yaxis_title=panel.ylabel,
                      height=360, yaxis_type="log")
    return fig


def _table(rows: list[dict[str, Any]]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k, v in r.items() if k not in keys and not isinstance(v, dict | list)]
    head = "".join(f"<th>{html.escape(str(r.get('log', '')))}</th>" for r in rows)
    body = "".join(
        f"<tr><td>{html.escape(k)}</td>"
        + "".join(f"<td>{html.escape(_fmt(r.get(k)))}</td>" for r in rows) + "</tr>"
        for k in keys if k != "log")
    return f"<table><tr><th>metric</th>{head}</tr>{body}</table>"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return "-" if v is None else str(v)


def write_report(path: str | Path, figs: Figures, rows: list[dict[str, Any]],
                 comparison: dict[str, Any] | None = None) -> Path:
    """Write the HTML report of one or several logs to path; return it."""
    import plotly.io as pio

    parts = []
    xy = [p for p in figs.panels if p.kind == "xy"]
    time_panels = [p for p in figs.panels if p.kind == "time"]
    for p in (p for p in figs.panels if p.kind == "stack"):  # one row per signal
        time_panels += [p._replace(title=f"{p.title.split(':')[0]}.{s.label}", ylabel=s.label,
                                   series=[s]) for s in p.series]
    hists = [p for p in figs.panels if p.kind == "hist"]
    plot_figs = [_xy_figure(p, figs) for p in xy]
    if time_panels:
        plot_figs.append(_time_figure(time_panels, figs.phases))
    plot_figs += [_hist_figure(p) for p in hists]
    for i, fig in enumerate(plot_figs):
        parts.append(pio.to_html(fig, full_html=False, include_plotlyjs=(i == 0),
                                 config={"responsive": True}))
    diff = ""
    if comparison and comparison.get("config_differences"):
        diff = ("<h2>configuration differences</h2><pre>"
                + html.escape(json.dumps(comparison["config_differences"], indent=1)) + "</pre>")
    doc = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>dockpilot analyze</title>"
        "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:12px}</style></head><body>"
        "<h1>dockpilot analyze</h1>" + _table(rows) + diff + "".join(parts) + "</body></html>")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(doc, encoding="utf-8")
    return out
