"""Estimator cost per tick and fixed-rate runner jitter, each against a baseline of the same run.

1. Estimator predict+update per control tick (DockEstimator.step on prepared Measurements: a
   vehicle on a slow arc, encoders and gyro at 100 Hz, dock pose at 15 Hz) at a 100 Hz and a
   1 kHz loop rate, against an empty tick function called the same way.
2. FixedRateRunner on the MonotonicClock at 100 Hz and 1 kHz for 1.5 s each: wake-up lateness
   and tick compute p50/p99/max, with an empty tick (baseline) and with the estimator tick;
   also with --realtime (SCHED_FIFO + GC frozen) when the system permits it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from controller.clock import MonotonicClock
from controller.estimator import DockEstimator, EstimatorParams
from controller.realtime import request_sched_fifo, restore_scheduler
from controller.runner import FixedRateRunner
from controller.types import DockPoseSample, ImuSample, Measurements, Pose2D, WheelOdometry

R_M, TRACK_M, TPR = 0.1, 0.5, 4096


def _arc_pose(t: float, v: float, w: float) -> tuple[float, float, float]:
    """Exact unicycle pose at t [s] from (-2.5, 0.3, 0) with constant v [m/s], w [rad/s]."""
    return (-2.5 + v / w * math.sin(w * t), 0.3 + v / w * (1.0 - math.cos(w * t)), w * t)


def make_measurements(rate_hz: float, n_ticks: int, seed: int = 0) -> list[Measurements]:
    """Measurements of a vehicle on an arc (0.3 m/s, 0.1 rad/s) as a loop would read them."""
    rng = np.random.default_rng(seed)
    period = 1.0 / rate_hz
    mpt = 2 * math.pi * R_M / TPR
    v, w = 0.3, 0.1
    out: list[Measurements] = []
    next_odo, next_dock = 0.0, 0.05
    for k in range(n_ticks):
        t = k * period
        odo: tuple[WheelOdometry, ...] = ()
        imu: tuple[ImuSample, ...] = ()
        dock: tuple[DockPoseSample, ...] = ()
        if t >= next_odo - 1e-9:
            next_odo += 0.01
            left = (v - 0.5 * w * TRACK_M) * t / mpt
            right = (v + 0.5 * w * TRACK_M) * t / mpt
            odo = (WheelOdometry(t, t, int(left) % 65536, int(right) % 65536),)
            imu = (ImuSample(t, w + 0.01 + float(rng.normal(0, 0.003)), 0.0, 0.0),)
        if t >= next_dock - 1e-9:
            next_dock += 1.0 / 15.0
            x, y, yaw = _arc_pose(t - 0.05, v, w)
            dock = (DockPoseSample(t, 0.05, Pose2D(x + float(rng.normal(0, 0.003)),
                                                   y + float(rng.normal(0, 0.003)), yaw),
                                   7, True),)
        out.append(Measurements(t_s=t, odometry=odo, imu=imu, dock_pose=dock))
    return out


def _percentiles_us(samples: list[float]) -> tuple[float, float, float, float]:
    a = np.asarray(samples) * 1e6
    return float(a.mean()), float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def bench_estimator(rate_hz: float, n_ticks: int) -> None:
    """Print the per-tick cost of DockEstimator.step vs an empty tick at rate_hz."""
    meas = make_measurements(rate_hz, n_ticks)
    est = DockEstimator(EstimatorParams(wheel_radius_m=R_M, track_width_m=TRACK_M,
                                        ticks_per_rev=TPR))

    def empty(m: Measurements, t: float) -> None:
        return None

    pc = time.perf_counter
    for name, fn in (("empty tick (baseline)", empty), ("estimator.step", est.step)):
        costs = []
        for m in meas:
            t0 = pc()
            fn(m, m.t_s)
            costs.append(pc() - t0)
        mean, p50, p99, mx = _percentiles_us(costs)
        print(f"  {rate_hz:6.0f} Hz  {name:24s} mean {mean:7.1f}  p50 {p50:7.1f}  "
              f"p99 {p99:7.1f}  max {mx:8.1f} us  ({mean / (1e6 / rate_hz) * 100:5.2f}% of "
              f"the period)")
    e = est.estimate()
    print(f"           estimate after {n_ticks} ticks: initialised={e.initialised} "
          f"dock updates={e.dock_updates} outliers={e.outliers_rejected}")


class _Tick:
    """tick_fn replaying prepared Measurements into an estimator (None = empty tick)."""

    def __init__(self, est: DockEstimator | None, meas: list[Measurements]) -> None:
        self.est = est
        self.meas = meas
        self.i = 0

    def __call__(self, t_s: float, dt_s: float) -> None:
        i = self.i
        self.i = i + 1
        if self.est is not None and i < len(self.meas):
            m = self.meas[i]
            self.est.step(m, m.t_s)


def bench_runner(rate_hz: float, duration_s: float, realtime: bool) -> None:
    """Print runner lateness / compute statistics for an empty and an estimator tick."""
    n = int(rate_hz * duration_s) + 2
    meas = make_measurements(rate_hz, n)
    for name in ("empty tick (baseline)", "estimator tick"):
        est = DockEstimator(EstimatorParams(wheel_radius_m=R_M, track_width_m=TRACK_M,
                                            ticks_per_rev=TPR))
        tick = _Tick(est if name == "estimator tick" else None, meas)

        runner = FixedRateRunner(MonotonicClock(), rate_hz, tick, realtime=realtime)
        s = runner.run(duration_s=duration_s).summary()
        print(f"  {rate_hz:6.0f} Hz rt={'on ' if realtime else 'off'} {name:22s} "
              f"lateness p50/p99/max {s['lateness_p50_us']:6.1f}/{s['lateness_p99_us']:6.1f}/"
              f"{s['lateness_max_us']:7.1f} us | compute p50/p99/max "
              f"{s['tick_compute_p50_us']:6.1f}/{s['tick_compute_p99_us']:6.1f}/"
              f"{s['tick_compute_max_us']:7.1f} us | ticks {s['ticks']} overruns "
              f"{s['overruns']} skipped {s['skipped']}")


def main() -> int:
    """Run the estimator and runner benchmarks and print their figures."""
    print("estimator cost per tick (DockEstimator.step), vs an empty tick:")
    bench_estimator(100.0, 3000)
    bench_estimator(1000.0, 10000)
    probe = request_sched_fifo(10)
    restore_scheduler(probe)
    print(f"runner jitter on MonotonicClock (busy tail 0.3 ms), 1.5 s per line "
          f"[SCHED_FIFO: {probe.message}]:")
    for rate in (100.0, 1000.0):
        bench_runner(rate, 1.5, realtime=False)
        if probe.ok:
            bench_runner(rate, 1.5, realtime=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
