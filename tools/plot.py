"""PNG plot of a docking run: trajectory in the dock frame, and errors over time.

Works from the per-tick records the SIL runner logs (the same dicts as the MCAP /tick topic):
`t_s`, `phase`, `est` {x_m, y_m, yaw_rad} and, in SIL, `truth` {x_m, y_m, yaw_rad}.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path


def _column(records: Sequence[dict], group: str, key: str) -> list[float]:
    """Values of records[i][group][key], NaN where missing."""
    out = []
    for r in records:
        g = r.get(group)
        out.append(float(g[key]) if g and g.get(key) is not None else math.nan)
    return out


def plot_run(
    records: Sequence[dict],
    path: str | Path,
    *,
    staging_pose: tuple[float, float] = (-0.7, 0.0),
    title: str = "dockpilot docking run",
) -> Path:
    """Write a two-panel PNG (trajectory [m], errors vs time [s]) of a run to `path`; return it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = [float(r["t_s"]) for r in records]
    tx, ty = _column(records, "truth", "x_m"), _column(records, "truth", "y_m")
    ex, ey = _column(records, "est", "x_m"), _column(records, "est", "y_m")
    tyaw, eyaw = _column(records, "truth", "yaw_rad"), _column(records, "est", "yaw_rad")

    fig = plt.figure(figsize=(11, 10))
    grid = fig.add_gridspec(2, 2, height_ratios=[3, 2], width_ratios=[3, 2])
    ax_xy = fig.add_subplot(grid[0, 0])
    ax_zoom = fig.add_subplot(grid[0, 1])
    ax_err = fig.add_subplot(grid[1, :])
    fig.suptitle(title)

    # --- trajectory in the dock frame
    if not all(math.isnan(v) for v in tx):
        ax_xy.plot(tx, ty, "-", color="tab:blue", lw=2, label="ground truth")
    ax_xy.plot(ex, ey, "--", color="tab:orange", lw=1.2, label="estimate (EKF)")
    start = next(((x, y) for x, y in zip(tx, ty, strict=True) if not math.isnan(x)), None)
    start = start or next(((x, y) for x, y in zip(ex, ey, strict=True) if not math.isnan(x)), None)
    if start:
        ax_xy.plot(*start, "o", color="tab:green", ms=8, label="start")
    ax_xy.plot(*staging_pose, "s", color="tab:purple", ms=8, label="staging pose")
    ax_xy.plot([0.0], [0.0], "*", color="black", ms=14, label="dock goal (0, 0)")
    ax_xy.plot([0.01, 0.01], [-0.25, 0.25], "-", color="black", lw=6, label="dock")
    ax_xy.annotate("dock frame: x into the dock", (0.02, 0.02), xycoords="axes fraction")
    ax_xy.set_xlabel("x_dock [m]")
    ax_xy.set_ylabel("y_dock [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(True, alpha=0.3)
    ax_xy.legend(loc="best", fontsize=8)

    # --- the last metre: lateral offset [mm] against x [m]
    near = [i for i, x in enumerate(tx if not all(math.isnan(v) for v in tx) else ex)
            if not math.isnan(x) and x > -1.0]
    if near:
        ax_zoom.plot([tx[i] for i in near], [ty[i] * 1000 for i in near], "-", color="tab:blue",
                     lw=1.5, label="truth")
        ax_zoom.plot([ex[i] for i in near], [ey[i] * 1000 for i in near], "--",
                     color="tab:orange", lw=1, label="estimate")
        ax_zoom.axhline(0.0, color="black", lw=0.8)
        ax_zoom.axvline(0.0, color="black", lw=0.8, ls=":")
        ax_zoom.axhspan(-10, 10, color="tab:green", alpha=0.08, label="contact +-10 mm")
        ax_zoom.legend(loc="best", fontsize=8)
    else:
        ax_zoom.text(0.5, 0.5, "the vehicle did not reach\nthe last metre", ha="center",
                     va="center", transform=ax_zoom.transAxes)
    ax_zoom.set_xlabel("x_dock [m] (last metre)")
    ax_zoom.set_ylabel("y_dock [mm]")
    ax_zoom.grid(True, alpha=0.3)

    # --- errors over time
    dist = [math.hypot(x, y) for x, y in zip(tx, ty, strict=True)]
    if all(math.isnan(v) for v in dist):
        dist = [math.hypot(x, y) for x, y in zip(ex, ey, strict=True)]
    ax_err.semilogy(t, [max(d, 1e-5) for d in dist], color="tab:blue", label="distance to goal [m]")
    est_err = [
        math.hypot(a - b, c - d) for a, b, c, d in zip(ex, tx, ey, ty, strict=True)
    ]
    if not all(math.isnan(v) for v in est_err):
        ax_err.semilogy(
            t, [max(e, 1e-5) for e in est_err], color="tab:orange", label="|estimate - truth| [m]"
        )
        yaw_err = [
            abs(math.degrees(math.remainder(a - b, 2 * math.pi)))
            for a, b in zip(eyaw, tyaw, strict=True)
        ]
        ax_yaw = ax_err.twinx()
        ax_yaw.semilogy(t, [max(e, 1e-4) for e in yaw_err], color="tab:red", lw=0.7,
                        label="|yaw estimate - truth| [deg]")
        ax_yaw.set_ylabel("yaw error [deg]", color="tab:red")
        ax_yaw.legend(loc="lower left", fontsize=8)
    # phase bands
    phases = [str(r.get("phase", "")) for r in records]
    colors: dict[str, str] = {}
    palette = ["#eeeeee", "#dde8f5", "#f5e6d0", "#e0f0e0", "#f0dde8", "#e8e8d0", "#d8f0f0"]
    start_i = 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start_i]:
            name = phases[start_i]
            first = name not in colors
            color = colors.setdefault(name, palette[len(colors) % len(palette)])
            ax_err.axvspan(t[start_i], t[i - 1], color=color, alpha=0.6, lw=0,
                           label=name if first else None)
            start_i = i
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("error (log scale)")
    ax_err.grid(True, which="both", alpha=0.3)
    ax_err.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
