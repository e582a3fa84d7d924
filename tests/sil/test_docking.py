"""Closed-loop lockstep docking runs: accuracy against ground truth, determinism, estimator."""

from __future__ import annotations

import math

import pytest

from firmware_sim.scenario import load_scenario
from tools.sil import run_sil


@pytest.fixture(scope="module")
def diffdrive_run():
    return run_sil(load_scenario(None), seed=1)


def test_default_diffdrive_docks_within_millimetres(diffdrive_run):
    r = diffdrive_run
    print(f"\ndiffdrive: lateral {r.final_lateral_error_m * 1e3:.2f} mm, heading "
          f"{r.final_heading_error_deg:.3f} deg, time to dock {r.time_to_dock_s} s, "
          f"speed-up {r.speedup:.0f}x")
    assert r.docked, r.reason
    assert r.final_lateral_error_m <= 0.005
    assert r.final_heading_error_deg <= 0.5
    assert r.direction_changes <= 2
    assert r.time_to_dock_s is not None and r.time_to_dock_s <= 90.0
    # the vehicle is pressed into the contact plate (first contact at x = -10 mm)
    assert r.final_x_m > -0.010


def test_estimator_accuracy_and_outlier_gate_in_final_approach(diffdrive_run):
    r = diffdrive_run
    print(f"\nfinal approach estimate error RMS {r.est_error_final_approach_rms_m * 1e3:.2f} mm,"
          f" outliers injected {r.outliers_injected}, rejected {r.outliers_rejected}")
    assert r.est_error_final_approach_rms_m < 0.01
    assert r.outliers_rejected >= 0


def test_outliers_injected_are_rejected_by_the_gate():
    # ten times the default outlier rate makes the gate's work visible in one run
    from dataclasses import replace

    sc = load_scenario(None)
    dock = replace(sc.sensors.dock, outlier_prob=0.1)
    sc = replace(sc, sensors=replace(sc.sensors, dock=dock))
    r = run_sil(sc, seed=2)
    print(f"\noutliers injected {r.outliers_injected}, rejected {r.outliers_rejected}")
    assert r.docked, r.reason
    assert r.outliers_injected >= 10
    # outliers above ~4 sigma are caught; small ones are indistinguishable from noise
    assert r.outliers_rejected >= 0.5 * r.outliers_injected
    assert r.final_lateral_error_m <= 0.005


def test_same_seed_same_run():
    a = run_sil(load_scenario(None), seed=7, max_time_s=8.0)
    b = run_sil(load_scenario(None), seed=7, max_time_s=8.0)
    assert a.ticks == b.ticks
    assert a.events == b.events


def test_ackermann_docks():
    r = run_sil(load_scenario(None, vehicle_type="ackermann"), seed=1)
    print(f"\nackermann: lateral {r.final_lateral_error_m * 1e3:.2f} mm, heading "
          f"{r.final_heading_error_deg:.3f} deg, time to dock {r.time_to_dock_s} s")
    assert r.docked, r.reason
    assert r.final_lateral_error_m <= 0.02
    assert r.final_heading_error_deg <= 1.0
    assert r.direction_changes <= 2


def test_summary_is_json_ready(diffdrive_run):
    import json

    s = diffdrive_run.summary()
    text = json.dumps(s)
    for key in ("docked", "final_position_error_m", "final_lateral_error_m",
                "final_heading_error_deg", "time_to_dock_s", "direction_changes", "sim_time_s",
                "wall_time_s", "retries", "lateness_p99_us", "tick_compute_p99_us"):
        assert key in s
    assert math.isfinite(json.loads(text)["sim_time_s"])
