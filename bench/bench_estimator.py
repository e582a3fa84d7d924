"""Estimator cost per tick vs one bare filterpy ExtendedKalmanFilter predict + update.

Replays the measurements of one recorded lockstep SIL run (bench.bench_tick.record_run) into a
fresh DockEstimator (process + predict_to + estimate per tick) and times, interleaved in the same
process, one bare filterpy EKF predict + update (8 states, 3 measurement rows) and the same
predict + 3-row update on the estimator's own arrays (controller.ekf.GatedEkf). Prints p50/p99
of each and the ratios to the filterpy baseline.

    .venv/bin/python -m bench.bench_estimator [--vehicle diffdrive|ackermann] [--repeat N]
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from bench.bench_tick import _fresh, record_run
from controller.ekf import NX, GatedEkf


def _filterpy_tick_s(n: int) -> list[float]:
    """Per-call cost [s] of one bare filterpy EKF predict + update (8 states, 3 rows)."""
    kf = ExtendedKalmanFilter(dim_x=8, dim_z=3)
    kf.F = np.eye(8)
    kf.Q = np.eye(8) * 1e-4
    kf.R = np.eye(3) * 1e-3
    H = np.zeros((3, 8))
    H[0, 0] = H[1, 1] = H[2, 2] = 1.0
    z = np.array([[0.01], [0.02], [0.03]])
    hj = lambda _x: H  # noqa: E731
    hx = lambda x: H @ x  # noqa: E731
    pc = time.perf_counter
    out = []
    for _ in range(n):
        t0 = pc()
        kf.predict()
        kf.update(z, hj, hx)
        out.append(pc() - t0)
    return out


def _gated_ekf_tick_s(n: int) -> list[float]:
    """Per-call cost [s] of the same predict + 3-row update on controller.ekf.GatedEkf."""
    ekf = GatedEkf(np.full(NX, 1e-2))
    ekf.P[...] = np.eye(NX)
    H = np.zeros((3, NX))
    H[0, 0] = H[1, 1] = H[2, 2] = 1.0
    r = (1e-3, 1e-3, 1e-3)
    pc = time.perf_counter
    out = []
    for _ in range(n):
        t0 = pc()
        ekf.predict(0.01)
        x = ekf.x
        ekf.gated_update(H, (0.01 - x.item(0), 0.02 - x.item(1), 0.03 - x.item(2)), r, 1e300)
        out.append(pc() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    """Print estimator-per-tick and filterpy baseline p50 / p99 [us] and their ratios."""
    ap = argparse.ArgumentParser(prog="bench_estimator", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=("diffdrive", "ackermann"), default="diffdrive")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    rec, cfg, prior, _phases, _res = record_run(args.vehicle, None)
    pc = time.perf_counter
    est_costs: list[float] = []
    base_costs: list[float] = []
    own_costs: list[float] = []
    for _ in range(args.repeat):
        gc.collect()
        base_costs += _filterpy_tick_s(len(rec))
        own_costs += _gated_ekf_tick_s(len(rec))
        est = _fresh(cfg, prior).estimator
        for meas, t_s, _dt in rec:
            t0 = pc()
            est.process(meas)
            est.predict_to(t_s)
            est.estimate(t_s)
            est_costs.append(pc() - t0)
    e = np.asarray(est_costs) * 1e6
    b = np.asarray(base_costs) * 1e6
    e50, e99 = np.percentile(e, [50, 99])
    b50, b99 = np.percentile(b, [50, 99])
    o50, o99 = np.percentile(np.asarray(own_costs) * 1e6, [50, 99])
    print(f"{args.vehicle}: {len(rec)} ticks x {args.repeat}")
    print(f"  filterpy EKF predict+update   p50 {b50:6.1f} us  p99 {b99:6.1f} us")
    print(f"  GatedEkf predict+update       p50 {o50:6.1f} us  p99 {o99:6.1f} us  "
          f"(ratio p50 {o50 / b50:.2f})")
    print(f"  estimator per tick            p50 {e50:6.1f} us  p99 {e99:6.1f} us")
    print(f"  ratio estimator / filterpy    p50 {e50 / b50:5.2f}     p99 {e99 / b50:5.2f} "
          "(p99 over the baseline's p50)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
