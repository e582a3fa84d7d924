"""`dockpilot sweep`: a Monte Carlo of lockstep docking runs with randomised conditions.

Seeds: run i of a sweep with master seed S draws everything from numpy's Generator on
`SeedSequence(S).spawn(runs)[i]` (= `SeedSequence(S, spawn_key=(i,))`, independent of the
number of runs), so a run's draws depend only on (S, i) and every executor path (in-process,
process pool, Dask) gives the same row. Each run draws:
- a start pose: distance 1-6 m from the dock goal, bearing within +-60 deg of the dock axis
  (the start lies in front of the dock), any heading;
- the emulator's noise seed;
- a slope on part of the floor: a 1-2 m wide band across the approach at 1-3 m from the dock,
  grade 0-3 deg, uphill towards or away from the dock;
- a wheel-radius mismatch of the true vehicle: each wheel scale uniform in [0.99, 1.01].
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import Any, NamedTuple

import numpy as np

from tools.executor import ExecutorError, ExecutorSpec, add_executor_args, run_indexed

SUMMARY_KEYS = (
    "docked", "reason", "final_position_error_m", "final_lateral_error_m",
    "final_heading_error_deg", "time_to_dock_s", "direction_changes", "retries", "sim_time_s",
    "wall_time_s", "outliers_rejected", "est_error_final_approach_rms_m",
)
# Row keys that depend on the machine, not on the seed (left out when rows are compared).
TIMING_KEYS = ("wall_time_s",)


class SweepJob(NamedTuple):
    """Everything run `index` of a sweep needs, picklable for a worker process or Dask task."""

    base: Any  # firmware_sim.scenario.Scenario
    root_seed: int
    seed_seq: np.random.SeedSequence
    index: int
    max_time_s: float
    wire: str = "can"


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot sweep` arguments to parser p."""
    p.add_argument("--runs", type=int, default=50, help="number of runs (default 50)")
    p.add_argument("--seed", type=int, default=1, help="master seed >= 0 (default 1)")
    p.add_argument("--scenario", metavar="FILE", help="base scenario TOML (default: built-in)")
    p.add_argument("--vehicle", choices=("diffdrive", "ackermann"),
                   help="vehicle type (default: the scenario's)")
    p.add_argument("--faults", metavar="SPEC",
                   help="fault injection in every run, e.g. loss=0.2 or outage=5:0.3 "
                        "(as dockpilot sim --faults)")
    add_executor_args(p)
    p.add_argument("--max-time", type=float, default=90.0, metavar="S",
                   help="simulated time limit per run [s] (default 90)")
    p.add_argument("--wire", choices=("can", "mavlink"), default="can",
                   help="wire between emulator and controller (default can)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--runs-json", metavar="PATH",
                   help="also write one JSON row per run (JSONL, ordered by index)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="also plot success and final errors against the start conditions")


def make_jobs(base: Any, seed: int, runs: int, max_time_s: float,
              wire: str = "can") -> list[SweepJob]:
    """The jobs of a sweep: run i seeded from SeedSequence(seed).spawn(runs)[i]."""
    children = np.random.SeedSequence(seed).spawn(runs)
    return [SweepJob(base, seed, ss, i, max_time_s, wire) for i, ss in enumerate(children)]


def randomise(base: Any, seed_seq: np.random.SeedSequence) -> tuple[Any, int, dict[str, float]]:
    """Scenario of one sweep run drawn from seed_seq: (scenario, sim seed, draws)."""
    from firmware_sim.scenario import FloorParams, SlopeRegion

    rng = np.random.default_rng(seed_seq)
    dist = rng.uniform(1.0, 6.0)
    bearing = rng.uniform(-math.radians(60.0), math.radians(60.0))
    heading = rng.uniform(-180.0, 180.0)
    x, y = -dist * math.cos(bearing), dist * math.sin(bearing)
    band_x = -rng.uniform(1.0, 3.0)
    width = rng.uniform(1.0, 2.0)
    grade = rng.uniform(0.0, 3.0)
    uphill = float(rng.choice([0.0, 180.0]))
    scale_l, scale_r = rng.uniform(0.99, 1.01, 2)
    sim_seed = int(rng.integers(0, 2**31 - 1))
    slope = SlopeRegion(x_min_m=band_x - width / 2, x_max_m=band_x + width / 2,
                        y_min_m=-10.0, y_max_m=10.0, grade_deg=grade, uphill_deg=uphill)
    sc = dataclasses.replace(
        base,
        start=dataclasses.replace(base.start, x_m=x, y_m=y, yaw_deg=heading),
        floor=FloorParams(slope=(slope,)),
        vehicle=dataclasses.replace(base.vehicle, wheel_radius_scale_left=float(scale_l),
                                    wheel_radius_scale_right=float(scale_r)),
    )
    draws = {"distance_m": dist, "bearing_deg": math.degrees(bearing), "heading_deg": heading,
             "start_x_m": x, "start_y_m": y, "slope_center_x_m": band_x,
             "slope_width_m": width, "grade_deg": grade, "uphill_deg": uphill,
             "wheel_scale_left": float(scale_l), "wheel_scale_right": float(scale_r)}
    return sc, sim_seed, draws


def run_one(job: SweepJob) -> dict[str, Any]:
    """Run one randomised run (in-process, in a worker process or a Dask task): its row."""
    from tools.sil import run_sil

    sc, sim_seed, draws = randomise(job.base, job.seed_seq)
    r = run_sil(sc, seed=sim_seed, max_time_s=job.max_time_s, record=False,
                wire=job.wire).summary()
    row: dict[str, Any] = {"index": job.index, "seed": job.root_seed,
                           "spawn_key": list(job.seed_seq.spawn_key), "sim_seed": sim_seed,
                           "vehicle": sc.vehicle.type}
    row.update(draws)
    row.update({k: r[k] for k in SUMMARY_KEYS})
    return row


def _p95(values: list[float]) -> float | None:
    return float(np.percentile(values, 95)) if values else None


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Sweep statistics over run rows (errors over the docked runs)."""
    ok = [r for r in rows if r["docked"]]
    return {
        "runs": len(rows),
        "docked": len(ok),
        "success_rate": len(ok) / len(rows) if rows else 0.0,
        "position_error_p95_m": _p95([r["final_position_error_m"] for r in ok]),
        "lateral_error_p95_m": _p95([r["final_lateral_error_m"] for r in ok]),
        "heading_error_p95_deg": _p95([r["final_heading_error_deg"] for r in ok]),
        "lateral_error_max_m": max((r["final_lateral_error_m"] for r in ok), default=None),
        "heading_error_max_deg": max((r["final_heading_error_deg"] for r in ok), default=None),
        "time_to_dock_p95_s": _p95([r["time_to_dock_s"] for r in ok]),
        "max_direction_changes": max((r["direction_changes"] for r in rows), default=0),
        "max_sim_time_s": max((r["sim_time_s"] for r in rows), default=0.0),
        "max_retries": max((r["retries"] for r in rows), default=0),
        "failures": [{"index": r["index"], "reason": r["reason"]} for r in rows
                     if not r["docked"]],
    }


def format_table(stats: dict[str, Any]) -> str:
    """Readable summary table of a sweep."""
    def f(v: Any, scale: float = 1.0, fmt: str = ".2f") -> str:
        return "-" if v is None else format(v * scale, fmt)

    lines = [
        f"runs {stats['runs']}, docked {stats['docked']} "
        f"(success rate {stats['success_rate'] * 100:.1f} %)",
        f"{'metric':<28}{'p95':>10}{'max':>10}",
        f"{'lateral error [mm]':<28}{f(stats['lateral_error_p95_m'], 1000):>10}"
        f"{f(stats['lateral_error_max_m'], 1000):>10}",
        f"{'heading error [deg]':<28}{f(stats['heading_error_p95_deg'], 1, '.3f'):>10}"
        f"{f(stats['heading_error_max_deg'], 1, '.3f'):>10}",
        f"{'position error [mm]':<28}{f(stats['position_error_p95_m'], 1000):>10}",
        f"{'time to dock [s]':<28}{f(stats['time_to_dock_p95_s']):>10}"
        f"{f(stats['max_sim_time_s']):>10}",
        f"{'direction changes':<28}{'':>10}{stats['max_direction_changes']:>10}",
        f"{'retries':<28}{'':>10}{stats['max_retries']:>10}",
    ]
    for fail in stats["failures"][:10]:
        lines.append(f"  run {fail['index']}: {fail['reason'] or 'not docked within --max-time'}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot sweep`; exit 0 when every run docked, 1 otherwise, 2 on bad input."""
    from firmware_sim.scenario import ScenarioError, load_scenario

    def fail(message: str) -> int:
        print(f"dockpilot sweep: error: {message}", file=sys.stderr)
        return 2

    if args.runs < 1:
        return fail(f"--runs={args.runs}: expected an integer >= 1")
    if args.seed < 0:
        return fail(f"--seed={args.seed}: expected an integer >= 0")
    if not (math.isfinite(args.max_time) and args.max_time > 0):
        return fail(f"--max-time={args.max_time}: expected seconds > 0")
    if args.plot and not args.plot.lower().endswith(".png"):
        return fail(f"--plot={args.plot}: expected a file name ending in .png")
    try:
        spec = ExecutorSpec.from_args(args)
        base = load_scenario(args.scenario, vehicle_type=args.vehicle)
        if args.faults:
            from firmware_sim.scenario import with_faults

            base = with_faults(base, args.faults)
        if args.runs_json:
            open(args.runs_json, "a", encoding="utf-8").close()  # writable, before the runs
    except OSError as exc:
        return fail(f"--runs-json={args.runs_json!r}: cannot write ({exc.strerror})")
    except (ExecutorError, ScenarioError, ValueError) as exc:
        return fail(str(exc))
    jobs = make_jobs(base, args.seed, args.runs, args.max_time, args.wire)
    try:
        rows = run_indexed(run_one, jobs, spec=spec, progress=not args.json, desc="sweep")
    except ExecutorError as exc:
        return fail(str(exc))
    if args.runs_json:
        with open(args.runs_json, "w", encoding="utf-8") as fh:
            for r in rows:
                fh.write(json.dumps(r) + "\n")
    stats = aggregate(rows)
    if args.plot:
        from tools.sweep_plot import plot_sweep

        plot_sweep(rows, args.plot, title=f"dockpilot sweep: {base.vehicle.type}, "
                   f"{args.runs} runs, seed {args.seed}")
    if args.json:
        print(json.dumps(stats))
    else:
        print(format_table(stats))
    return 0 if stats["docked"] == stats["runs"] else 1
