"""Cost of one 10 ms lockstep step of the SIL vehicle (VehicleSim.step(0.01)), p50/p99/mean.

A scripted controller on a second bus end (python-can's virtual bus; also bridge.bus's
lockstep bus when bridge offers `can:lockstep`) sends a DD_CMD / ACK_CMD every 10 ms (a slow
S-curve) and a CTRL_HB every 100 ms, and drains the vehicle's frames; only vehicle.step(0.01)
is timed (drain commands, firmware ticks, plant, sensors, encode and bus.send of its frames).
Baselines measured in the same run:

- the old setting: the same scenario with sim.substep_s = 0.001 (ten 1 ms substeps per step,
  virtual bus);
- the plant alone: plant.begin_substep() + plant.advance() for one 10 ms substep (the floor of
  any vehicle step: no firmware, sensors or bus).

Run: .venv/bin/python -m bench.bench_emulator  (or `make bench` for every benchmark).
"""

from __future__ import annotations

import dataclasses
import gc
import itertools
import math
import os
import time

import can

from bridge.bus import open_bus
from bridge.wire import Wire
from firmware_sim.scenario import Scenario, SimParams, default_scenario
from firmware_sim.vehicle import VehicleSim

STEPS = 3000
"""Timed steps per configuration (30 s of sim time)."""
TARGET_P50_US = 30.0
"""Brief H4b target for the default step(0.01) median [us]."""

_CHANNELS = itertools.count()


def _pct(sorted_ns: list[int], q: float) -> float:
    """Percentile q (0..1) of sorted nanosecond samples, in microseconds."""
    return sorted_ns[min(len(sorted_ns) - 1, int(q * len(sorted_ns)))] / 1e3


class StepRig:
    """A VehicleSim with a scripted controller on a second bus end; `run(n)` times n steps."""

    def __init__(self, scenario: Scenario, interface: str = "virtual", seed: int = 1) -> None:
        self.wire = Wire()
        link = f"can:{interface}:bench-emulator-{next(_CHANNELS)}"
        self.bus_v = open_bus(link)
        self.bus_c = open_bus(link)
        self.sim = VehicleSim(scenario, self.bus_v, seed, wire=self.wire)
        self.sender = self.wire.sender()
        self.car = scenario.vehicle.type == "ackermann"
        self.i = 0
        self.samples: list[int] = []
        self.frames = 0

    def run(self, steps: int) -> None:
        """Send this step's commands, time vehicle.step(0.01), drain its frames; `steps` times."""
        perf = time.perf_counter_ns
        sender, bus_c, sim = self.sender, self.bus_c, self.sim
        for _ in range(steps):
            i = self.i
            t = 0.01 * i
            if self.car:
                sig = {"Mode": 1, "LongType": 0, "Longitudinal": 0.4,
                       "SteerAngle": 0.2 * math.sin(0.5 * t)}
                arb, data = sender.encode("ACK_CMD", sig)
            else:
                v, w = 0.25 + 0.1 * math.sin(0.3 * t), 0.3 * math.sin(0.5 * t)
                arb, data = sender.encode("DD_CMD", {"Mode": 1, "LeftSpeed": v - 0.25 * w,
                                                     "RightSpeed": v + 0.25 * w})
            bus_c.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            if i % 10 == 0:
                arb, data = sender.encode("CTRL_HB", {"Phase": 1, "FaultCode": 0,
                                                      "ClearWatchdog": 0})
                bus_c.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            t0 = perf()
            sim.step(0.01)
            self.samples.append(perf() - t0)
            while bus_c.recv(timeout=0) is not None:
                self.frames += 1
            self.i += 1

    def close(self) -> None:
        """Shut both bus ends down."""
        self.bus_v.shutdown()
        self.bus_c.shutdown()

    def figures(self) -> dict[str, float]:
        """p50/p99/mean [us] of the timed steps, frames sent per step."""
        s = sorted(self.samples)
        return {"p50_us": _pct(s, 0.5), "p99_us": _pct(s, 0.99),
                "mean_us": sum(s) / len(s) / 1e3, "frames_per_step": self.frames / len(s)}


def time_interleaved(rigs: list[StepRig], steps: int = STEPS, rounds: int = 5) -> None:
    """Run every rig `steps` steps in total, in interleaved rounds (same machine conditions)."""
    gc.collect()
    gc.disable()  # the figure is the step's own cost, not the collector's
    try:
        for _ in range(rounds):
            for rig in rigs:
                rig.run(steps // rounds)
    finally:
        gc.enable()


def time_plant(scenario: Scenario, steps: int = STEPS) -> dict[str, float]:
    """Time the plant alone over one 10 ms substep (begin_substep + advance); p50/p99 [us]."""
    bus_v = open_bus(f"can:virtual:bench-emulator-{next(_CHANNELS)}")
    try:
        plant = VehicleSim(scenario, bus_v, 1).plant
    finally:
        bus_v.shutdown()
    car = scenario.vehicle.type == "ackermann"
    samples: list[int] = []
    perf = time.perf_counter_ns
    gc.disable()
    try:
        for i in range(steps):
            t = 0.01 * i
            t0 = perf()
            plant.begin_substep()
            if car:
                plant.advance(40.0, 0.2 * math.sin(0.5 * t), 0.0, 0.01)  # type: ignore[call-arg]
            else:
                plant.advance(0.3, 0.3 + 0.05 * math.sin(0.5 * t), 0.01)  # type: ignore[call-arg]
            samples.append(perf() - t0)
    finally:
        gc.enable()
    samples.sort()
    return {"p50_us": _pct(samples, 0.5), "p99_us": _pct(samples, 0.99),
            "mean_us": sum(samples) / len(samples) / 1e3}


def lockstep_available() -> bool:
    """True if bridge.bus opens `can:lockstep:` links."""
    try:
        open_bus("can:lockstep:bench-probe").shutdown()
    except (ValueError, can.CanError, ImportError):
        return False
    return True


def main() -> int:
    """Print the step cost per 10 ms (p50/p99/mean) for both vehicles vs the baselines."""
    print(f"VehicleSim.step(0.01) cost, {STEPS} steps each in 5 interleaved rounds (scripted "
          f"controller, GC off while timing); target p50 <= {TARGET_P50_US:g} us; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'vehicle':<10} {'setting':<28} {'p50 us':>8} {'p99 us':>8} {'mean us':>8} "
          f"{'frames/step':>11}")
    status = 0
    lockstep = lockstep_available()
    for vehicle in ("diffdrive", "ackermann"):
        sc = default_scenario(vehicle)
        old = dataclasses.replace(sc, sim=SimParams(substep_s=0.001))
        configs = [("default, virtual bus", sc, "virtual")]
        if lockstep:
            configs.append(("default, lockstep bus", sc, "lockstep"))
        configs.append(("baseline: 1 ms substeps", old, "virtual"))
        rigs = [StepRig(scenario, interface) for _, scenario, interface in configs]
        try:
            time_interleaved(rigs)
        finally:
            for rig in rigs:
                rig.close()
        rows = [(label, rig.figures()) for (label, _, _), rig in zip(configs, rigs, strict=True)]
        rows.append(("baseline: plant alone 10 ms", time_plant(sc)))
        default = rows[0][1]
        for label, r in rows:
            fps = f"{r['frames_per_step']:11.2f}" if "frames_per_step" in r else f"{'-':>11}"
            print(f"{vehicle:<10} {label:<28} {r['p50_us']:8.1f} {r['p99_us']:8.1f} "
                  f"{r['mean_us']:8.1f} {fps}")
        speedup = rows[-2][1]["p50_us"] / default["p50_us"]
        verdicts = ", ".join(
            f"{label.split(', ')[1]} {'met' if r['p50_us'] <= TARGET_P50_US else 'MISSED'}"
            for label, r in rows if label.startswith("default"))
        print(f"{vehicle:<10} default vs 1 ms substeps (virtual bus): {speedup:.1f}x cheaper; "
              f"p50 target: {verdicts}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
