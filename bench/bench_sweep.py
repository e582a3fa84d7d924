"""Sweep scaling: runs per second of `dockpilot sweep` with 2 process-pool workers over 1.

Both figures come from the same run on the same jobs (the default diffdrive sweep, seed 1):
the baseline is `--workers 1` (the in-process loop, no pool overhead), the figure
`--workers 2` (a process pool of 2 through tools.executor). Target: ratio >= 1.8 on a 2-core
machine that nothing else is loading (the load average is printed with the result).

    .venv/bin/python -m bench.bench_sweep [--quick] [--runs N]
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from firmware_sim.scenario import default_scenario
from tools.executor import ExecutorSpec, run_indexed
from tools.sweep_cmd import make_jobs, run_one

TARGET_RATIO = 1.8
RUNS_QUICK, RUNS_FULL = 10, 40


def _runs_per_s(jobs: list, workers: int) -> float:
    """Runs per second [1/s] of the whole sweep of `jobs` with `workers` processes."""
    t0 = time.perf_counter()
    run_indexed(run_one, jobs, spec=ExecutorSpec(workers=workers), progress=False)
    return len(jobs) / (time.perf_counter() - t0)


def measure(runs: int) -> dict[str, Any]:
    """The sweep-scaling row for a sweep of `runs` runs (after one untimed warm-up run)."""
    jobs = make_jobs(default_scenario("diffdrive"), 1, runs, 90.0)
    run_one(jobs[0])  # imports and first-call work out of the timed part
    one = _runs_per_s(jobs, 1)
    two = _runs_per_s(jobs, 2)
    ratio = two / one
    return {"name": "sweep_scaling", "figure": two, "unit": "runs/s", "baseline": one,
            "ratio": ratio, "target": TARGET_RATIO, "meets": ratio >= TARGET_RATIO}


def results(quick: bool) -> list[dict[str, Any]]:
    """Rows for `make bench`: runs/s with 2 workers, baseline 1 worker, ratio vs target."""
    return [measure(RUNS_QUICK if quick else RUNS_FULL)]


def main(argv: list[str] | None = None) -> int:
    """Print the sweep-scaling figures; 0 when the ratio meets the target."""
    ap = argparse.ArgumentParser(prog="bench_sweep")
    ap.add_argument("--quick", action="store_true", help=f"{RUNS_QUICK} runs instead of "
                    f"{RUNS_FULL}")
    ap.add_argument("--runs", type=int, help="number of runs (overrides --quick)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()[0]
    row = measure(args.runs) if args.runs else results(args.quick)[0]
    load_after = os.getloadavg()[0]
    print(f"sweep scaling, {args.runs or (RUNS_QUICK if args.quick else RUNS_FULL)} runs; "
          f"load average {load_before:.1f} -> {load_after:.1f} on {os.cpu_count()} CPUs")
    print(f"  --workers 1: {row['baseline']:.2f} runs/s (baseline) | --workers 2: "
          f"{row['figure']:.2f} runs/s | ratio {row['ratio']:.2f} (target >= {TARGET_RATIO:g}) "
          f"| {'meets' if row['meets'] else 'misses'}")
    return 0 if row["meets"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
