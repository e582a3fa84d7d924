"""Whole control tick cost: DockingController.step replayed on recorded SIL measurements.

One lockstep SIL run (tools.sil.run_sil, default scenario, seed 1) is recorded through a
DockingController subclass that keeps every (Measurements, t_s, dt_s) it is given. The
recording is then replayed open loop into fresh controllers built the same way (same config,
same navigation prior, dock requested): the measurements do not depend on the commands, so the
replay reproduces the recorded run tick for tick (checked: same phase sequence). Printed per
tick, in the same process and run: an empty step (baseline: the call and loop overhead), the
estimator alone (process + predict_to + estimate) and the whole DockingController.step, as
p50 / p99 / max [us], at the scenario's 100 Hz and at a 1 kHz control rate (sensors still at
their scenario rates, so most 1 kHz ticks carry no sample; the figure says whether a tick fits
the 1 ms period).

    .venv/bin/python -m bench.bench_tick [--vehicle diffdrive|ackermann] [--repeat N]

Figures are per-tick wall time (time.perf_counter), so a busy machine inflates them; the p50 is
the robust one, the p99 and max include preemption by other processes.
"""

from __future__ import annotations

import argparse
import gc
import math
import time
from typing import Any

import numpy as np

from controller.angles import wrap_angle
from controller.step import ControllerConfig, DockingController, StepOutput
from controller.types import Measurements, Pose2D

Record = tuple[Measurements, float, float]


class _RecordingController(DockingController):
    """DockingController that keeps every step's inputs (for the replay)."""

    recorded: list[Record]

    def __init__(self, config: ControllerConfig | None = None) -> None:
        """Same as DockingController; starts an empty recording."""
        super().__init__(config)
        self.recorded = []
        _RECORDINGS.append(self)

    def step(self, meas: Measurements, t_s: float, dt_s: float) -> StepOutput:
        """Record (meas, t_s, dt_s), then run the normal step."""
        self.recorded.append((meas, t_s, dt_s))
        return super().step(meas, t_s, dt_s)


_RECORDINGS: list[_RecordingController] = []


def record_run(vehicle: str | None, rate_hz: float | None,
               seed: int = 1) -> tuple[list[Record], ControllerConfig, tuple[Pose2D, float, float],
                                       list[str], Any]:
    """Run one SIL run and return (inputs, config, prior (pose, std_m, std_rad), phases, result)."""
    import tools.sil as sil
    from firmware_sim.scenario import load_scenario

    scenario = load_scenario(None, vehicle_type=vehicle)
    original = sil.DockingController
    sil.DockingController = _RecordingController  # type: ignore[misc]
    _RECORDINGS.clear()
    try:
        res = sil.run_sil(scenario, seed=seed, rate_hz=rate_hz, record=True)
    finally:
        sil.DockingController = original  # type: ignore[misc]
    ctrl = _RECORDINGS[-1]
    # the same prior run_sil gives (seeded the same way)
    from tools.controller_config import nav_prior_from_scenario

    prior = nav_prior_from_scenario(scenario)
    st = scenario.start
    rng = np.random.default_rng([seed, 0xD0C])
    ex, ey = rng.normal(0.0, prior.std_m, 2)
    eyaw = math.radians(rng.normal(0.0, prior.std_deg))
    pose = Pose2D(st.x_m + ex, st.y_m + ey, wrap_angle(math.radians(st.yaw_deg) + eyaw))
    p = (pose, max(prior.std_m, 1e-3), max(math.radians(prior.std_deg), 1e-3))
    phases = [r["phase"] for r in res.ticks]
    return ctrl.recorded, ctrl.config, p, phases, res


def _fresh(cfg: ControllerConfig, prior: tuple[Pose2D, float, float]) -> DockingController:
    ctrl = DockingController(cfg)
    ctrl.initialise_pose(*prior)
    ctrl.request_dock()
    return ctrl


def _stats_us(costs: list[float]) -> tuple[float, float, float, float]:
    a = np.asarray(costs) * 1e6
    return (float(a.mean()), float(np.percentile(a, 50)), float(np.percentile(a, 99)),
            float(a.max()))


def replay(rec: list[Record], cfg: ControllerConfig, prior: tuple[Pose2D, float, float],
           phases: list[str], repeat: int) -> dict[str, list[float]]:
    """Per-tick costs [s] of empty / estimator / whole step over `repeat` replays of rec."""
    pc = time.perf_counter
    costs: dict[str, list[float]] = {"empty step (baseline)": [], "estimator only": [],
                                     "DockingController.step": []}

    def empty(meas: Measurements, t_s: float, dt_s: float) -> None:
        return None

    for _ in range(repeat):
        gc.collect()
        c = costs["empty step (baseline)"]
        for meas, t_s, dt_s in rec:
            t0 = pc()
            empty(meas, t_s, dt_s)
            c.append(pc() - t0)
        est = _fresh(cfg, prior).estimator
        c = costs["estimator only"]
        for meas, t_s, _dt in rec:
            t0 = pc()
            est.process(meas)
            est.predict_to(t_s)
            est.estimate(t_s)
            c.append(pc() - t0)
        ctrl = _fresh(cfg, prior)
        c = costs["DockingController.step"]
        got: list[str] = []
        for meas, t_s, dt_s in rec:
            t0 = pc()
            out = ctrl.step(meas, t_s, dt_s)
            c.append(pc() - t0)
            got.append(out.telemetry.phase.name)
        if got != phases:
            diff = next(i for i, (a, b) in enumerate(zip(got, phases, strict=False)) if a != b)
            raise RuntimeError(f"replay diverged from the recorded run at tick {diff}: "
                               f"{got[diff]} vs {phases[diff]}")
    return costs


def bench(vehicle: str | None, rate_hz: float | None, repeat: int) -> None:
    """Record one SIL run at rate_hz (None: the scenario's) and print the replayed tick costs."""
    rec, cfg, prior, phases, res = record_run(vehicle, rate_hz)
    period_us = 1e6 / cfg.rate_hz
    print(f"  {cfg.vehicle} at {cfg.rate_hz:.0f} Hz: {len(rec)} ticks recorded "
          f"({res.sim_time_s:.2f} s simulated, docked={res.docked}; the SIL run itself: "
          f"{res.speedup:.0f}x real time), replayed {repeat}x")
    costs = replay(rec, cfg, prior, phases, repeat)
    base = _stats_us(costs["empty step (baseline)"])
    for name, c in costs.items():
        mean, p50, p99, mx = _stats_us(c)
        extra = "" if name.startswith("empty") else \
            f"  (p50 - baseline {p50 - base[1]:6.1f} us)"
        print(f"    {name:24s} mean {mean:6.1f}  p50 {p50:6.1f}  p99 {p99:6.1f}  "
              f"max {mx:7.1f} us{extra}")
    mean, p50, p99, mx = _stats_us(costs["DockingController.step"])
    fits = "fits" if p99 < period_us else "does NOT fit"
    print(f"    -> whole step p99 {p99:.1f} us = {p99 / period_us * 100:.1f}% of the "
          f"{period_us:.0f} us period: {fits}")


def main(argv: list[str] | None = None) -> int:
    """Print the tick costs at 100 Hz and 1 kHz (default diff drive; see module docstring)."""
    ap = argparse.ArgumentParser(prog="bench_tick", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=("diffdrive", "ackermann"), default=None,
                    help="only this vehicle (default: diff drive at 100 Hz and 1 kHz, "
                         "Ackermann at 100 Hz)")
    ap.add_argument("--repeat", type=int, default=3, help="replays at 100 Hz (default 3)")
    args = ap.parse_args(argv if argv is not None else [])
    print("DockingController.step per tick, replayed SIL measurements, vs an empty step:")
    if args.vehicle is None:
        bench("diffdrive", None, args.repeat)
        bench("ackermann", None, args.repeat)
        bench("diffdrive", 1000.0, 1)
    else:
        bench(args.vehicle, None, args.repeat)
        bench(args.vehicle, 1000.0, 1)
    return 0


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[1:]))
