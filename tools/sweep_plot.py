"""PNG summary of a sweep: success and final errors against the start conditions.

A 3x3 grid over the sweep's run rows (`tools.sweep_cmd.run_one`): columns are the start
distance [m], bearing [deg] and heading [deg]; rows are the success rate per bin, the final
lateral error [mm] and the final heading error [deg] of each run. Docked runs are dots, runs
that did not dock are red crosses (at their final error, when it is finite), so the corner of
the start space where the controller is weakest stands out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

# (row key, axis label, x range) of each column
_STARTS = (
    ("distance_m", "start distance [m]", (1.0, 6.0)),
    ("bearing_deg", "start bearing [deg]", (-60.0, 60.0)),
    ("heading_deg", "start heading [deg]", (-180.0, 180.0)),
)
# (row key, axis label, scale to the plotted unit)
_ERRORS = (
    ("final_lateral_error_m", "final lateral error [mm]", 1000.0),
    ("final_heading_error_deg", "final heading error [deg]", 1.0),
)
_BINS = 6


def _abs_values(rows: Sequence[dict[str, Any]], key: str, scale: float) -> np.ndarray:
    """|rows[i][key]| * scale as floats, NaN where missing."""
    return np.array([math.nan if r.get(key) is None else abs(float(r[key])) * scale
                     for r in rows])


def _success_panel(ax: Any, x: np.ndarray, docked: np.ndarray, x_range: tuple) -> None:
    """Bar chart of the success rate per bin of x, with the run count on each bar."""
    edges = np.linspace(x_range[0], x_range[1], _BINS + 1)
    idx = np.clip(np.digitize(x, edges) - 1, 0, _BINS - 1)
    width = edges[1] - edges[0]
    for b in range(_BINS):
        n = int(np.sum(idx == b))
        rate = float(np.mean(docked[idx == b])) if n else 0.0
        ax.bar(edges[b] + width / 2, rate * 100.0, width=width * 0.9,
               color="tab:green" if rate == 1.0 else "tab:orange", alpha=0.8)
        ax.text(edges[b] + width / 2, 2.0, f"n={n}", ha="center", va="bottom", fontsize=7)
    ax.set_ylim(0.0, 105.0)
    ax.set_xlim(*x_range)


def _error_panel(ax: Any, x: np.ndarray, err: np.ndarray, docked: np.ndarray) -> None:
    """Scatter of one final error against one start variable; failures as red crosses.

    The y axis spans the docked runs' errors; a failure beyond it sits on the top edge.
    """
    ok = docked & np.isfinite(err)
    top = float(np.max(err[ok])) * 1.15 if np.any(ok) else 1.0
    top = top if top > 0 else 1.0
    ax.scatter(x[ok], err[ok], s=10, color="tab:blue", label="docked")
    failed = ~docked & np.isfinite(err)
    if np.any(failed):
        ax.scatter(x[failed], np.minimum(err[failed], top * 0.98), s=40, marker="x",
                   color="red", label="not docked (top edge: off scale)")
    ax.set_ylim(0.0, top)
    ax.grid(True, alpha=0.3)


def plot_sweep(rows: Sequence[dict[str, Any]], path: str | Path, *,
               title: str = "dockpilot sweep") -> Path:
    """Write the 3x3 sweep summary PNG of the run rows to `path`; return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    docked = np.array([bool(r["docked"]) for r in rows])
    fig, axes = plt.subplots(3, 3, figsize=(14, 10), sharex="col")
    for col, (key, label, x_range) in enumerate(_STARTS):
        x = np.array([float(r[key]) for r in rows])
        _success_panel(axes[0, col], x, docked, x_range)
        for row, (err_key, err_label, scale) in enumerate(_ERRORS, start=1):
            _error_panel(axes[row, col], x, _abs_values(rows, err_key, scale), docked)
            if col == 0:
                axes[row, col].set_ylabel(err_label)
        axes[2, col].set_xlabel(label)
    axes[0, 0].set_ylabel("success rate [%]")
    handles, labels = axes[1, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper left", ncols=2)
    rate = float(np.mean(docked)) * 100.0 if len(rows) else 0.0
    fig.suptitle(f"{title}: {int(np.sum(docked))}/{len(rows)} docked ({rate:.1f} %)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
