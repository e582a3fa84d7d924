"""Sweep scaling: runs per second of `dockpilot sweep` with 2 process-pool workers over 1.

Both figures come from the same run on the same jobs (the default diffdrive sweep, seed 1),
in alternating rounds (median reported): the baseline is `--workers 1` (the in-process loop,
no pool overhead), the figure `--workers 2` (a process pool of 2 through tools.executor).
Wall time, as a user waits for it. Target: ratio >= 1.8 on a 2-core machine that nothing else
is loading (the load average is printed with the result). Under load from other login sessions
the ratio says little: with Linux's scheduler autogroups (/proc/sys/kernel/sched_autogroup_enabled)
all processes of one session share one CPU slice, so a second worker gains only idle time.
A second row (informative) compares the CPU seconds per run on the pool with in-process: the
pool's own cost, the part of the scaling that load does not blur.

    .venv/bin/python -m bench.bench_sweep [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from firmware_sim.scenario import default_scenario
from tools.executor import ExecutorSpec, run_indexed
from tools.sweep_cmd import make_jobs, run_one

TARGET_RATIO = 1.8
QUICK, FULL = (1, 8), (3, 32)  # (rounds, runs per sweep)


def _cpu_s() -> float:
    """CPU time [s] of this process plus its reaped children (the pool's workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _sweep(jobs: list, workers: int) -> tuple[float, float]:
    """(runs per second [1/s] of wall time, CPU seconds per run [s]) of one sweep of `jobs`."""
    t0, c0 = time.perf_counter(), _cpu_s()
    run_indexed(run_one, jobs, spec=ExecutorSpec(workers=workers), progress=False)
    return len(jobs) / (time.perf_counter() - t0), (_cpu_s() - c0) / len(jobs)


def measure(rounds: int, runs: int) -> list[dict[str, Any]]:
    """The sweep-scaling rows: medians over `rounds` alternating 1-worker / 2-worker sweeps.

    The two sweeps of a round run back to back on the same jobs, so a change of the machine's
    load hits both; each round's ratio is 2-worker runs/s over 1-worker runs/s. A second,
    informative row compares CPU seconds per run (what the pool costs on top of the runs),
    which is what the wall-time ratio comes to on an idle machine: about 2 / that ratio.
    """
    jobs = make_jobs(default_scenario("diffdrive"), 1, runs, 90.0)
    run_one(jobs[0])  # imports and first-call work out of the timed part (forked workers share it)
    one, two = [], []
    for _ in range(rounds):
        one.append(_sweep(jobs, 1))
        two.append(_sweep(jobs, 2))
    ratio = statistics.median(b[0] / a[0] for a, b in zip(one, two, strict=True))
    cpu_one = statistics.median(a[1] for a in one)
    cpu_two = statistics.median(b[1] for b in two)
    return [
        {"name": "sweep runs/s, --workers 2 vs 1", "unit": "runs/s",
         "figure": statistics.median(b[0] for b in two),
         "baseline": statistics.median(a[0] for a in one), "ratio": ratio,
         "target": f"ratio >= {TARGET_RATIO:g}", "meets": ratio >= TARGET_RATIO},
        {"name": "sweep CPU per run, --workers 2 vs 1", "unit": "s", "figure": cpu_two,
         "baseline": cpu_one, "ratio": cpu_two / cpu_one, "target": None, "meets": None},
    ]


def results(quick: bool) -> list[dict[str, Any]]:
    """Rows for `make bench`: runs/s with 2 workers over 1 (target), CPU per run (info).

    Measured in a fresh interpreter, as a user's `dockpilot sweep` runs: inside the suite's
    process the benchmarks before it leave a heap that every forked worker inherits (the
    pool's runs then cost 1.2x the in-process ones; docs/performance.md).
    """
    cmd = [sys.executable, "-m", "bench.bench_sweep", "--json"] + (["--quick"] if quick else [])
    done = subprocess.run(cmd, capture_output=True, text=True, check=False,
                          cwd=Path(__file__).resolve().parent.parent)
    if done.returncode not in (0, 1):
        raise RuntimeError(f"bench.bench_sweep failed ({done.returncode}): {done.stderr[-500:]}")
    rows: list[dict[str, Any]] = json.loads(done.stdout)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Print the sweep-scaling figures; 0 when the ratio meets the target."""
    ap = argparse.ArgumentParser(prog="bench_sweep")
    ap.add_argument("--quick", action="store_true",
                    help=f"{QUICK[0]} round of {QUICK[1]} runs instead of {FULL[0]} of {FULL[1]}")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON list")
    args = ap.parse_args(argv)
    rounds, runs = QUICK if args.quick else FULL
    load_before = os.getloadavg()[0]
    row, cpu = measure(rounds, runs)
    if args.json:
        print(json.dumps([row, cpu]))
        return 0 if row["meets"] else 1
    load_after = os.getloadavg()[0]
    print(f"sweep scaling, {rounds} rounds of {runs} runs; load average {load_before:.1f} -> "
          f"{load_after:.1f} on {os.cpu_count()} CPUs")
    print(f"  --workers 1: {row['baseline']:.2f} runs/s (baseline) | --workers 2: "
          f"{row['figure']:.2f} runs/s | ratio {row['ratio']:.2f} ({row['target']}) "
          f"| {'meets' if row['meets'] else 'misses'}")
    print(f"  CPU per run: {cpu['baseline']:.3f} s in-process, {cpu['figure']:.3f} s on the "
          f"pool (ratio {cpu['ratio']:.2f}; an idle 2-core machine would give a runs/s ratio "
          f"of about {2 / cpu['ratio']:.2f} before the last runs' imbalance)")
    return 0 if row["meets"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
