"""The fault campaign's machinery: seeded cases, the fault-free baseline, per-tick observation.

A campaign row (tools.campaign_rows) is one fault with its criterion. Run i of every row uses
the same randomised scenario (tools.sweep_cmd.randomise on SeedSequence(root).spawn(n)[i]:
start pose, slope, wheel radii, noise seed), so each faulted run has a fault-free twin: the
baseline, run first (phase 1), gives the fault-free docking time and the times of the phases
the faults are placed in (e.g. "mid final approach"). Phase 2 runs every (row, i) case with the
fault and an `Observer` that keeps a small record per tick; the row's judge then checks twice,
from the emulator's counters and the controller's telemetry: that the fault happened, and that
the intended reaction (watchdog, stale-data stop, gate, failsafe) happened.

Both phases go through tools.executor.run_indexed (in-process, process pool or Dask): a case
carries everything it needs, so every path gives the same rows.
"""

from __future__ import annotations

import dataclasses
import math
import traceback
from typing import Any, NamedTuple

import numpy as np

from controller.types import Phase

DEFAULT_ROOT_SEED = 2026
"""Root of the campaign's seeds (SeedSequence(root).spawn(n)[i] is run i of every row)."""


class Baseline(NamedTuple):
    """The fault-free run of one seeded case: its outcome and phase times [s]."""

    index: int
    vehicle: str
    sim_seed: int
    docked: bool
    time_to_dock_s: float | None
    t_final_approach_s: float | None
    final_lateral_error_m: float
    final_heading_error_deg: float
    max_x_m: float


class CaseJob(NamedTuple):
    """One run of the campaign (picklable): row key, run index, seeds, baseline (phase 2)."""

    row: str
    index: int
    vehicle: str
    root_seed: int
    max_time_s: float
    baseline: Baseline | None = None
    scenario_path: str | None = None
    wire: str = "can"


class TickObs(NamedTuple):
    """What the campaign keeps of one tick (controller side and ground truth)."""

    t_s: float
    phase: Phase
    fault: str
    reason: str
    twist_zero: bool
    n_odometry: int
    odometry_ticks: tuple[int, int] | None
    imu_rates: tuple[float, ...]
    n_dock_valid: int
    rx_ok: int
    link_up: bool
    status_flags: int | None
    status_state: int | None
    truth_x_m: float
    truth_v_mps: float
    firmware_state: int


class Observer:
    """run_sil probe: one TickObs per tick."""

    def __init__(self) -> None:
        self.ticks: list[TickObs] = []

    def __call__(self, t_s: float, meas: Any, out: Any, truth: Any) -> None:
        """Record tick t_s [s] (measurements, step output, ground truth)."""
        tel = out.telemetry
        m = tel.mission
        odo = meas.odometry
        status = meas.status[-1] if meas.status else None
        self.ticks.append(TickObs(
            t_s, m.phase, tel.fault_reason, m.reason,
            m.twist.v_mps == 0.0 and m.twist.omega_radps == 0.0,
            len(odo), (odo[-1].left_ticks, odo[-1].right_ticks) if odo else None,
            tuple(s.yaw_rate_radps for s in meas.imu),
            sum(1 for d in meas.dock_pose if d.valid), meas.health.rx_ok, meas.health.up,
            None if status is None else int(status.error_flags),
            None if status is None else int(status.state),
            truth.x_m, truth.v_mps, int(truth.state)))


def case_scenario(vehicle: str, root_seed: int, index: int,
                  scenario_path: str | None = None) -> tuple[Any, int]:
    """(randomised scenario, emulator seed) of run `index`: the same for every row."""
    from firmware_sim.scenario import load_scenario
    from tools.sweep_cmd import randomise

    seed_seq = np.random.SeedSequence(root_seed, spawn_key=(index,))
    base = load_scenario(scenario_path, vehicle_type=vehicle)
    scenario, sim_seed, _ = randomise(base, seed_seq)
    return scenario, sim_seed


def run_baseline(job: CaseJob) -> Baseline:
    """Phase 1: the fault-free run of a case (executor job)."""
    from tools.sil import run_sil

    scenario, sim_seed = case_scenario(job.vehicle, job.root_seed, job.index, job.scenario_path)
    obs = Observer()
    r = run_sil(scenario, seed=sim_seed, max_time_s=job.max_time_s, record=False, probe=obs,
                wire=job.wire)
    t_fa = next((o.t_s for o in obs.ticks if o.phase == Phase.FINAL_APPROACH), None)
    return Baseline(job.index, job.vehicle, sim_seed, r.docked, r.time_to_dock_s, t_fa,
                    r.final_lateral_error_m, r.final_heading_error_deg,
                    max((o.truth_x_m for o in obs.ticks), default=math.nan))


def run_case(job: CaseJob) -> dict[str, Any]:
    """Phase 2: one faulted run of a row, judged (executor job; never raises)."""
    from tools.campaign_rows import ROWS

    row = ROWS[job.row]
    try:
        return row.judge(job)
    except Exception as exc:  # an unhandled exception anywhere in the loop fails the run
        return {"row": job.row, "index": job.index, "docked": False, "passed": False,
                "happened": False, "reacted": False, "safe_stops": [],
                "reason": f"unhandled exception: {type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=6)}


def faulted_run(job: CaseJob, spec: str, scenario_edit: Any = None,
                max_time_s: float | None = None, *, mavlink: Any = None,
                on_open: Any = None, probe: Any = None) -> tuple[Any, Observer, Any]:
    """Run case `job` with fault SPEC (and an optional scenario edit): (result, obs, scenario).
    mavlink: tools.sil.MavlinkOptions (signing, a byte-pipe attacker); on_open(vehicle, link)
    and probe(t_s, meas, out, truth) as run_sil's (probe called after the Observer)."""
    from firmware_sim.scenario import with_faults
    from tools.sil import run_sil

    scenario, sim_seed = case_scenario(job.vehicle, job.root_seed, job.index, job.scenario_path)
    if scenario_edit is not None:
        scenario = scenario_edit(scenario)
    if spec:
        scenario = with_faults(scenario, spec)
    obs = Observer()

    def both(t_s: float, meas: Any, out: Any, truth: Any) -> None:
        obs(t_s, meas, out, truth)
        probe(t_s, meas, out, truth)

    r = run_sil(scenario, seed=sim_seed, max_time_s=max_time_s or job.max_time_s, record=False,
                probe=obs if probe is None else both, wire=job.wire, on_open=on_open,
                mavlink=mavlink)
    return r, obs, scenario


def replace_section(scenario: Any, section: str, sub: str | None = None, **values: Any) -> Any:
    """scenario with scenario.SECTION[.SUB] fields replaced (validated by the schema types)."""
    table = getattr(scenario, section)
    if sub is not None:
        inner = dataclasses.replace(getattr(table, sub), **values)
        return dataclasses.replace(scenario, **{section: dataclasses.replace(table,
                                                                              **{sub: inner})})
    return dataclasses.replace(scenario, **{section: dataclasses.replace(table, **values)})


def base_verdict(job: CaseJob, r: Any) -> dict[str, Any]:
    """The fields every judged run reports (outcome, errors, time relative to its baseline)."""
    b = job.baseline
    ratio = None
    if b is not None and b.docked and r.docked and r.time_to_dock_s and b.time_to_dock_s:
        ratio = r.time_to_dock_s / b.time_to_dock_s
    return {"row": job.row, "index": job.index, "sim_seed": r.seed, "docked": r.docked,
            "reason": r.reason, "safe_stops": list(r.safe_stops),
            "final_lateral_error_m": r.final_lateral_error_m,
            "final_heading_error_deg": r.final_heading_error_deg,
            "time_to_dock_s": r.time_to_dock_s,
            "baseline_time_to_dock_s": b.time_to_dock_s if b else None,
            "time_ratio": ratio, "retries": r.retries}


def first_tick(obs: Observer, t_from_s: float, cond: Any) -> TickObs | None:
    """The first observed tick at or after t_from_s [s] satisfying cond(tick), or None."""
    return next((o for o in obs.ticks if o.t_s >= t_from_s - 1e-9 and cond(o)), None)
