"""PNG plots (matplotlib, Agg) of Figures: one file per panel, phases shaded on time panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tools.analyze.model import Figures, Panel

PALETTE = ("#eeeeee", "#dde8f5", "#f5e6d0", "#e0f0e0", "#f0dde8", "#e8e8d0", "#d8f0f0")
MAX_POINTS = 20000
"""Points drawn per series (decimated beyond this: a PNG cannot show more)."""


def _thin(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, len(x) // MAX_POINTS)
    return x[::step], y[::step]


def _shade(ax: object, phases: list[tuple[str, float, float]]) -> None:
    colors: dict[str, str] = {}
    for name, t0, t1 in phases:
        first = name not in colors
        color = colors.setdefault(name, PALETTE[len(colors) % len(PALETTE)])
        ax.axvspan(t0, t1, color=color, alpha=0.7, lw=0, label=name if first else None)


def _draw(ax: object, panel: Panel, figs: Figures) -> None:
    if panel.kind == "hist":
        for s in panel.series:
            ax.hist(s.y[np.isfinite(s.y)], bins=50, label=s.label)
        ax.set_yscale("log")
    else:
        if panel.kind == "time":
            _shade(ax, figs.phases)
        for s in panel.series:
            ax.plot(*_thin(s.x, s.y), s.style, lw=1.2, label=s.label)
        if panel.log_y:
            ax.set_yscale("log")
        if panel.kind == "xy":
            for label, x, y in figs.markers:
                ax.plot([x], [y], "*" if "dock" in label else "s", ms=11, label=label)
            ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(panel.title)
    ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)


def _draw_stack(plt: object, panel: Panel) -> object:
    """One axis per series, shared time axis (signals of different scales and units)."""
    n = max(len(panel.series), 1)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(9, 1.2 + 1.5 * n), squeeze=False)
    for ax, s in zip(axes[:, 0], panel.series, strict=False):
        ax.plot(*_thin(s.x, s.y), s.style, lw=1.0)
        ax.set_ylabel(s.label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(panel.title)
    axes[-1, 0].set_xlabel(panel.xlabel)
    return fig


def write_pngs(figs: Figures, out_dir: str | Path) -> list[Path]:
    """One PNG per panel in out_dir (created); returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for panel in figs.panels:
        if panel.kind == "stack":
            fig = _draw_stack(plt, panel)
        else:
            fig, ax = plt.subplots(figsize=(9, 6 if panel.kind == "xy" else 4.5))
            _draw(ax, panel, figs)
        fig.tight_layout()
        path = out / f"{panel.name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written
