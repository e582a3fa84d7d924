"""Lockstep SIL speed: sim_time / wall_time of the default `dockpilot sim` run (target >= 100x).

Each vehicle's default run is timed `--repeat` times (median and best reported), against two
baselines measured in the same process: the emulator stepped alone over the same simulated time
with zero commands (what the controller and the link add on top of it), and the same SIL run
with the per-tick record list off (what recording the plot's data costs).

    .venv/bin/python -m bench.bench_sil [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import uuid

from bridge.bus import open_bus
from firmware_sim.scenario import default_scenario
from firmware_sim.vehicle import VehicleSim
from tools.sil import run_sil

TARGET_SPEEDUP = 100.0


def _emulator_alone(scenario, sim_time_s: float) -> float:
    """Wall time [s] of stepping the vehicle alone for sim_time_s [s] at 10 ms."""
    bus = open_bus(f"can:virtual:bench-{uuid.uuid4().hex[:8]}")
    try:
        vehicle = VehicleSim(scenario, bus, seed=1)
        n = round(sim_time_s / 0.01)
        t0 = time.perf_counter()
        for _ in range(n):
            vehicle.step(0.01)
        return time.perf_counter() - t0
    finally:
        bus.shutdown()


def main(argv: list[str] | None = None) -> int:
    """Print the SIL speed-up per vehicle and its breakdown; 0 if the default run reaches 100x."""
    ap = argparse.ArgumentParser(prog="bench_sil")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"lockstep SIL speed (sim time / wall time), {args.repeat} runs each; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; target >= {TARGET_SPEEDUP:g}x")
    status = 0
    for vehicle in ("diffdrive", "ackermann"):
        sc = default_scenario(vehicle)
        full, lean = [], []
        sim_time = 0.0
        for _ in range(args.repeat):
            r = run_sil(sc, seed=1)
            full.append(r.speedup)
            sim_time = r.sim_time_s
            lean.append(run_sil(sc, seed=1, record=False).speedup)
        emu_wall = _emulator_alone(sc, sim_time)
        med = statistics.median(full)
        print(f"{vehicle:<10} sim {sim_time:6.2f} s | SIL median {med:6.1f}x best {max(full):6.1f}x"
              f" | without tick records {statistics.median(lean):6.1f}x | baseline: emulator "
              f"alone {sim_time / emu_wall:6.1f}x")
        if vehicle == "diffdrive" and med < TARGET_SPEEDUP:
            status = 1
    print("verdict: " + ("meets" if status == 0 else "misses") + f" the {TARGET_SPEEDUP:g}x target"
          " for the default (diffdrive) run")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
