"""The rows of the fault campaign (issue 11): one fault, its criterion, and its judge.

Each judge runs one seeded case with the fault (tools.campaign.faulted_run) and returns the
run's verdict: the common outcome fields plus

    happened   the injected fault is visible in the emulator's counters / what arrived
    reacted    the intended reaction (watchdog, stale-data stop, gate, failsafe) took place
    ok         the run's own bars hold (errors, time ratio, overshoot, ...) where it docked
    detail     the measured figures behind the three

Fault times are placed from the case's fault-free baseline: "mid-approach" is half-way to the
first FINAL_APPROACH tick, "in the final approach" is 30 % into it. A row whose reaction the
controller lacks fails here, with the missing reaction named in its detail.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

from bridge.wire import ErrorFlag
from controller.types import Phase
from tools.campaign import CaseJob, Observer, base_verdict, faulted_run, first_tick
from tools.campaign_forged import judge_mavlink_forged

LOSS_BARS = (0.005, 0.5)
"""Fault-free bars of a differential drive: final lateral error [m], heading error [deg]."""
CAR_BARS = (0.020, 1.0)
"""Bars of the Ackermann car: final lateral error [m], heading error [deg]."""
GOOD_FRAMES_TO_RECOVER = 10
"""Row 5: consecutive good frames required before motion resumes after a bus-off."""
ESTOP_STATE = 2
"""VEH_STATUS / firmware state ESTOP."""


class Row(NamedTuple):
    """One campaign row: key, fault, criterion text, vehicle, runs, docking required, judge."""

    key: str
    fault: str
    criterion: str
    vehicle: str
    full_runs: int
    reduced_runs: int
    require_docked: bool
    judge: Callable[[CaseJob], dict[str, Any]]
    wire: str = "can"


# --------------------------------------------------------------------------- helpers
def _mid_approach_s(job: CaseJob) -> float:
    """Half-way from the start to the baseline's first FINAL_APPROACH tick [s] (10 ms grid)."""
    b = job.baseline
    t_fa = b.t_final_approach_s if b is not None and b.t_final_approach_s else 8.0
    return round(0.5 * t_fa, 2)


def _in_final_approach_s(job: CaseJob) -> float:
    """30 % into the baseline's final approach [s] (10 ms grid)."""
    b = job.baseline
    if b is None or b.t_final_approach_s is None or b.time_to_dock_s is None:
        return 12.0
    return round(b.t_final_approach_s + 0.3 * (b.time_to_dock_s - b.t_final_approach_s), 2)


def _period_and_max_age(scenario: Any) -> tuple[float, float]:
    """(control period [s], odometry max age [s]) of the controller for `scenario`."""
    from tools.controller_config import controller_config_from_scenario

    cfg = controller_config_from_scenario(scenario)
    return 1.0 / cfg.rate_hz, cfg.estimator.max_age_odometry_s


def _stopped_for(r: Any, *words: str) -> bool:
    """True if a safe stop (or the final reason) names one of `words` (case-insensitive)."""
    texts = [s.lower() for s in r.safe_stops] + [r.reason.lower()]
    return any(w.lower() in t for t in texts for w in words)


def _bars(v: dict[str, Any], lateral_m: float, heading_deg: float,
          max_ratio: float | None = None) -> bool:
    """The final-error (and time-ratio) bars of a docked run; True for a run that did not dock
    (docking is counted by the row)."""
    if not v["docked"]:
        return True
    ok = v["final_lateral_error_m"] <= lateral_m and v["final_heading_error_deg"] <= heading_deg
    if max_ratio is not None and v["time_ratio"] is not None:
        ok = ok and v["time_ratio"] <= max_ratio
    return ok


def _blackout_seen(obs: Observer, t0_s: float, dur_s: float) -> bool:
    """True if valid dock poses arrived before t0_s and none inside the blackout window."""
    before = any(o.n_dock_valid for o in obs.ticks if o.t_s < t0_s)
    inside = [o for o in obs.ticks if t0_s + 0.1 <= o.t_s < t0_s + dur_s]
    return before and bool(inside) and not any(o.n_dock_valid for o in inside)


def _hold_or_retry(r: Any, obs: Observer, t0_s: float, dur_s: float) -> bool:
    """True if the mission held (SAFE_STOP) or retried with a reason during / after a blackout."""
    window = [o for o in obs.ticks if t0_s <= o.t_s <= t0_s + dur_s + 5.0]
    return any(o.phase in (Phase.SAFE_STOP, Phase.RETRY) and o.reason for o in window)


# --------------------------------------------------------------------------- row judges
def judge_loss(job: CaseJob) -> dict[str, Any]:
    """Row 1: 20 % random frame loss in both directions."""
    r, obs, _ = faulted_run(job, "loss=0.2")
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    v["happened"] = vs["tx_lost"] > 0 and vs["rx_lost"] > 0
    v["reacted"] = vs["watchdog_trips"] == 0 and not r.safe_stops  # none expected: no spurious
    v["ok"] = _bars(v, *LOSS_BARS, max_ratio=1.5)
    v["detail"] = {"tx_lost": vs["tx_lost"], "rx_lost": vs["rx_lost"],
                   "watchdog_trips": vs["watchdog_trips"]}
    return v


def judge_outage(job: CaseJob) -> dict[str, Any]:
    """Row 2: a 300 ms total bus outage in mid-approach."""
    t0 = _mid_approach_s(job)
    dur = 0.3
    r, obs, sc = faulted_run(job, f"outage={t0}:{dur}")
    period, max_age = _period_and_max_age(sc)
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    v["happened"] = vs["tx_outage_dropped"] > 0 and vs["rx_outage_dropped"] > 0
    trip_s = vs["watchdog_trip_us"] * 1e-6 if vs["watchdog_trip_us"] >= 0 else None
    watchdog = trip_s is not None and t0 <= trip_s <= t0 + dur + period
    stale = first_tick(obs, t0, lambda o: o.fault.startswith("stale"))
    delay_ticks = None
    zero = False
    if stale is not None:
        t_last = max((o.t_s for o in obs.ticks if o.n_odometry and o.t_s < stale.t_s),
                     default=t0)
        delay_ticks = round((stale.t_s - (t_last + max_age)) / period, 3)
        stop = [o for o in obs.ticks if o.t_s >= stale.t_s and o.phase == Phase.SAFE_STOP]
        zero = stale.twist_zero and all(o.twist_zero for o in stop)
    v["reacted"] = bool(watchdog and delay_ticks is not None and delay_ticks <= 3 and zero)
    v["ok"] = True
    v["detail"] = {"outage_dropped": vs["tx_outage_dropped"] + vs["rx_outage_dropped"],
                   "watchdog_trip_s": trip_s, "stale_after_threshold_ticks": delay_ticks,
                   "zero_twist_while_stopped": zero, "t_outage_s": t0}
    return v


def judge_delay(job: CaseJob) -> dict[str, Any]:
    """Row 3: delay 40 +- 20 ms, 5 % reordering, 2 % duplication."""
    r, obs, _ = faulted_run(job, "delay=0.02,jitter=0.04,reorder=0.05,dup=0.02")
    v = base_verdict(job, r)
    vs, e2e = r.vehicle_stats, r.link_stats["e2e"]
    v["happened"] = all(vs[k] > 0 for k in ("tx_duplicated", "tx_reordered", "rx_duplicated",
                                            "rx_reordered"))
    ctrl_rejected = e2e["repeated"] + e2e["wrong_sequence"]
    fw_rejected = vs["fw_e2e_repeated"] + vs["fw_e2e_wrong_sequence"]
    # after the first measurements (before them every stream is "stale": nothing arrived yet)
    started = first_tick(obs, 0.0, lambda o: o.phase != Phase.IDLE)
    stale = started is not None and any(o.fault.startswith("stale") for o in obs.ticks
                                        if o.t_s >= started.t_s)
    # every duplicated copy was rejected, or was still in flight (delayed) when the run ended
    v["reacted"] = (ctrl_rejected + vs["tx_pending"] >= vs["tx_duplicated"]
                    and fw_rejected + vs["rx_pending"] >= vs["rx_duplicated"] and not stale)
    overshoot = max(0.0, max((o.truth_x_m for o in obs.ticks), default=0.0))
    v["overshoot_m"] = overshoot
    v["ok"] = (not v["docked"]) or (overshoot <= 0.003 and (v["time_ratio"] or 0.0) <= 1.3)
    v["detail"] = {"duplicated": vs["tx_duplicated"] + vs["rx_duplicated"],
                   "reordered": vs["tx_reordered"] + vs["rx_reordered"],
                   "rejected_by_controller": ctrl_rejected, "rejected_by_vehicle": fw_rejected,
                   "stale_seen": stale, "overshoot_m": overshoot}
    return v


def _dock_noise(scenario: Any) -> Any:
    from tools.campaign import replace_section

    return replace_section(scenario, "sensors", "dock", outlier_prob=0.05, outlier_min_m=0.020,
                           outlier_max_m=0.030)


def judge_dock_sensor(job: CaseJob) -> dict[str, Any]:
    """Row 4: 5 % dock-sensor outliers of 20-30 mm and a 2 s blackout in the final approach."""
    t0 = _in_final_approach_s(job)
    dur = 2.0
    r, obs, _ = faulted_run(job, f"dock_blackout={t0}:{dur}", _dock_noise)
    v = base_verdict(job, r)
    blackout = _blackout_seen(obs, t0, dur)
    v["happened"] = r.outliers_injected > 0 and blackout
    hold = _hold_or_retry(r, obs, t0, dur)
    v["reacted"] = r.outliers_rejected > 0 and hold
    v["ok"] = _bars(v, *LOSS_BARS)
    v["detail"] = {"outliers_injected": r.outliers_injected,
                   "outliers_rejected": r.outliers_rejected, "blackout_seen": blackout,
                   "hold_or_retry": hold, "t_blackout_s": t0}
    return v


def judge_busoff(job: CaseJob) -> dict[str, Any]:
    """Row 5: bus-off (sends raise, error frames arrive) for 0.5 s in mid-approach."""
    t0 = _mid_approach_s(job)
    dur = 0.5
    r, obs, sc = faulted_run(job, f"busoff={t0}:{dur}")
    period, _ = _period_and_max_age(sc)
    v = base_verdict(job, r)
    ls, vs = r.link_stats, r.vehicle_stats
    v["happened"] = (ls.get("busoff_send_errors", 0) > 0 and ls.get("busoff_error_frames", 0) > 0
                     and vs["tx_busoff_dropped"] > 0)
    stop = first_tick(obs, t0, lambda o: o.phase == Phase.SAFE_STOP)
    stop_ticks = None if stop is None else round((stop.t_s - t0) / period)
    t_end = t0 + dur
    # the last tick inside the bus-off (its read held the last error frame): count from there
    back = next((o for o in reversed(obs.ticks) if o.t_s < t_end - 1e-9), None)
    resume = first_tick(obs, t0, lambda o: o.phase != Phase.SAFE_STOP and stop is not None
                        and o.t_s > stop.t_s)
    good = link_good = None
    if resume is not None and back is not None:
        good = resume.rx_ok - back.rx_ok if resume.t_s >= t_end else -1
    up = first_tick(obs, t_end, lambda o: o.link_up)
    if up is not None and back is not None:
        # good frames the link had received since the bus returned when it reported up again
        link_good = up.rx_ok - back.rx_ok
    down_inside = all(not o.link_up for o in obs.ticks if t0 <= o.t_s < t_end)
    v["reacted"] = (stop_ticks is not None and stop_ticks <= 1 and good is not None
                    and good >= GOOD_FRAMES_TO_RECOVER and down_inside
                    and link_good is not None and link_good >= GOOD_FRAMES_TO_RECOVER)
    v["ok"] = True
    v["detail"] = {"send_errors": ls.get("busoff_send_errors", 0),
                   "error_frames": ls.get("busoff_error_frames", 0),
                   "safe_stop_after_ticks": stop_ticks, "link_down_throughout": down_inside,
                   "good_frames_before_link_up": link_good, "good_frames_before_resume": good,
                   "t_busoff_s": t0}
    return v


def judge_frozen_encoder(job: CaseJob) -> dict[str, Any]:
    """Row 6a: a frozen wheel encoder (3 s, mid-approach)."""
    t0 = _mid_approach_s(job)
    r, obs, _ = faulted_run(job, f"freeze=encoder@{t0}:3")
    v = base_verdict(job, r)
    window = [o.odometry_ticks for o in obs.ticks if t0 + 0.02 <= o.t_s <= t0 + 0.3
              and o.odometry_ticks is not None]
    moving = any(abs(o.truth_v_mps) > 0.05 for o in obs.ticks if t0 - 0.05 <= o.t_s <= t0)
    v["happened"] = bool(window) and len(set(window)) == 1 and moving
    v["reacted"] = _stopped_for(r, "encoder frozen")
    v["ok"] = True
    v["detail"] = {"frozen_samples": len(window), "moving_at_freeze": moving, "t_freeze_s": t0}
    return v


def judge_frozen_gyro(job: CaseJob) -> dict[str, Any]:
    """Row 6b: a frozen gyro (3 s, mid-approach)."""
    t0 = _mid_approach_s(job)
    r, obs, _ = faulted_run(job, f"freeze=imu@{t0}:3")
    v = base_verdict(job, r)
    rates = [x for o in obs.ticks if t0 + 0.02 <= o.t_s <= t0 + 2.9 for x in o.imu_rates]
    v["happened"] = len(rates) > 10 and len(set(rates)) == 1
    v["reacted"] = _stopped_for(r, "gyro", "imu")
    v["ok"] = True
    v["detail"] = {"frozen_samples": len(rates), "t_freeze_s": t0}
    return v


def _low_battery(scenario: Any) -> Any:
    from tools.campaign import replace_section

    b = scenario.battery
    return replace_section(scenario, "battery", start_v=b.empty_v + 0.05 * (b.full_v - b.empty_v))


def judge_battery_low(job: CaseJob) -> dict[str, Any]:
    """Row 6c: the vehicle's status reports LOW_BATTERY from the start."""
    r, obs, _ = faulted_run(job, "", _low_battery)
    v = base_verdict(job, r)
    flagged = sum(1 for o in obs.ticks if o.status_flags is not None
                  and o.status_flags & ErrorFlag.LOW_BATTERY)
    v["happened"] = flagged > 0
    v["reacted"] = _stopped_for(r, "battery")
    v["ok"] = True
    v["detail"] = {"low_battery_status_frames": flagged,
                   "missing": "" if v["reacted"] else
                   "controller ignores VEH_STATUS ErrorFlags.LOW_BATTERY (no safe stop)"}
    return v


def judge_estop(job: CaseJob) -> dict[str, Any]:
    """Row 6d: the vehicle's e-stop is pressed mid-approach (latches until cleared)."""
    t0 = _mid_approach_s(job)
    r, obs, _ = faulted_run(job, f"estop={t0}", max_time_s=min(job.max_time_s, 60.0))
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    seen = any(o.status_state == ESTOP_STATE for o in obs.ticks)
    v["happened"] = vs["estop_presses"] >= 1 and seen
    last = obs.ticks[-1] if obs.ticks else None
    latched = (last is not None and last.firmware_state == ESTOP_STATE
               and all(o.firmware_state == ESTOP_STATE for o in obs.ticks if o.t_s > t0 + 0.02))
    standing = last is not None and abs(last.truth_v_mps) < 0.01
    v["reacted"] = _stopped_for(r, "ESTOP") and latched and standing and not r.docked
    v["ok"] = True
    v["detail"] = {"estop_presses": vs["estop_presses"], "latched_to_end": latched,
                   "standing_at_end": standing, "t_estop_s": t0}
    return v


def judge_car(job: CaseJob) -> dict[str, Any]:
    """Row 8: Ackermann, 20 % frame loss and a 2 s dock blackout in the final approach."""
    t0 = _in_final_approach_s(job)
    dur = 2.0
    r, obs, _ = faulted_run(job, f"loss=0.2,dock_blackout={t0}:{dur}")
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    blackout = _blackout_seen(obs, t0, dur)
    v["happened"] = vs["tx_lost"] > 0 and vs["rx_lost"] > 0 and blackout
    v["reacted"] = _hold_or_retry(r, obs, t0, dur) or r.docked
    v["ok"] = _bars(v, *CAR_BARS)
    v["detail"] = {"tx_lost": vs["tx_lost"], "rx_lost": vs["rx_lost"],
                   "blackout_seen": blackout, "t_blackout_s": t0}
    return v


def judge_mavlink_loss(job: CaseJob) -> dict[str, Any]:
    """Row 7c: MAVLink, 20 % random packet loss in both directions."""
    r, obs, _ = faulted_run(job, "loss=0.2")
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    v["happened"] = vs["tx_lost"] > 0 and vs["rx_lost"] > 0
    v["reacted"] = vs["guided_timeouts"] == 0  # no spurious guided-timeout stop
    v["ok"] = True
    v["detail"] = {"tx_lost": vs["tx_lost"], "rx_lost": vs["rx_lost"],
                   "guided_timeouts": vs["guided_timeouts"],
                   "safe_stops": len(r.safe_stops)}
    return v


def judge_mavlink_vehicle_heartbeat(job: CaseJob) -> dict[str, Any]:
    """Row 7a: the vehicle's HEARTBEAT stops for 8 s mid-approach (all other packets go on)."""
    t0 = _mid_approach_s(job)
    dur = 8.0
    r, obs, _ = faulted_run(job, f"heartbeat_loss={t0}:{dur}")
    v = base_verdict(job, r)
    inside = [o for o in obs.ticks if t0 <= o.t_s < t0 + dur]
    # the fault: only the heartbeat stopped; the vehicle's other packets kept arriving
    v["happened"] = bool(inside) and inside[-1].rx_ok > inside[0].rx_ok
    down = first_tick(obs, t0, lambda o: not o.link_up)
    delay = None if down is None else round(down.t_s - t0, 3)
    stopped = down is not None and all(o.twist_zero for o in obs.ticks
                                       if down.t_s <= o.t_s < t0 + dur)
    suppressed = r.link_stats.get("tx_suppressed", 0)  # whole run (start-up included)
    v["reacted"] = delay is not None and delay <= 3.5 and stopped
    v["ok"] = True
    v["detail"] = {"commanding_stopped_after_s": delay, "zero_twist_while_lost": stopped,
                   "commands_suppressed": suppressed, "t_heartbeat_loss_s": t0}
    return v


GUIDED_TIMEOUT_S = 3.0
"""ArduPilot Rover's GUIDED target timeout (firmware_sim.autopilot)."""


def judge_mavlink_controller_silent(job: CaseJob) -> dict[str, Any]:
    """Row 7b: the controller falls silent for 6 s mid-approach (no HEARTBEAT, no targets
    reach the vehicle: a cut link); the emulated autopilot must stop on its guided timeout."""
    t0 = _mid_approach_s(job)
    dur = 6.0
    r, obs, _ = faulted_run(job, f"outage={t0}:{dur}")
    v = base_verdict(job, r)
    vs = r.vehicle_stats
    inside = [o for o in obs.ticks if t0 + 0.05 <= o.t_s < t0 + dur]
    v["happened"] = bool(inside) and inside[-1].rx_ok == inside[0].rx_ok  # nothing got through
    moving = any(abs(o.truth_v_mps) > 0.02 for o in obs.ticks if t0 - 0.1 <= o.t_s <= t0)
    stop = first_tick(obs, t0 + 0.05, lambda o: abs(o.truth_v_mps) < 0.005)
    t_stop = None if stop is None else round(stop.t_s - t0, 3)
    v["reacted"] = (vs["guided_timeouts"] >= 1 and t_stop is not None
                    and t_stop <= GUIDED_TIMEOUT_S + 0.5)
    v["ok"] = True
    v["detail"] = {"guided_timeouts": vs["guided_timeouts"], "moving_at_cut": moving,
                   "standing_after_s": t_stop, "t_cut_s": t0}
    return v


ROWS: dict[str, Row] = {r.key: r for r in (
    Row("1", "20 % frame loss, both directions",
        ">= 99 % dock; time <= 1.5x fault-free; lateral <= 5 mm, heading <= 0.5 deg; "
        "no watchdog trip, no safe stop", "diffdrive", 100, 2, True, judge_loss),
    Row("2", "300 ms total bus outage, mid-approach",
        "vehicle watchdog trips; controller stale within 3 ticks of its threshold; zero twist; "
        "docks after the bus returns", "diffdrive", 20, 2, True, judge_outage),
    Row("3", "delay 40 +- 20 ms, 5 % reorder, 2 % duplication",
        "every duplicate / out-of-order frame rejected (counted), no stale data; "
        "overshoot <= 3 mm; time <= 1.3x", "diffdrive", 20, 2, True, judge_delay),
    Row("4", "dock sensor: 5 % outliers 20-30 mm + 2 s blackout in the final approach",
        "gate rejects outliers (counted); hold or retry with a reason; docks, lateral <= 5 mm, "
        "heading <= 0.5 deg", "diffdrive", 20, 2, True, judge_dock_sensor),
    Row("5", "bus-off 0.5 s (sends raise, error frames)",
        "safe stop within 1 tick; no unhandled exception; resumes only after "
        f"{GOOD_FRAMES_TO_RECOVER} good frames", "diffdrive", 20, 2, True, judge_busoff),
    Row("6a", "frozen wheel encoder (3 s)", "safe stop naming the encoder", "diffdrive", 20, 2,
        False, judge_frozen_encoder),
    Row("6b", "frozen gyro (3 s)", "safe stop naming the gyro / IMU", "diffdrive", 20, 2, False,
        judge_frozen_gyro),
    Row("6c", "battery-low status", "safe stop naming the battery", "diffdrive", 20, 2, False,
        judge_battery_low),
    Row("6d", "ESTOP status (vehicle e-stop pressed)",
        "safe stop naming ESTOP; latched until cleared; vehicle standing", "diffdrive", 20, 2,
        False, judge_estop),
    Row("7a", "MAVLink: vehicle HEARTBEAT lost for 8 s, mid-approach",
        "commanding stops within 3.5 s (link down, commands suppressed, zero twist)",
        "diffdrive", 20, 2, False, judge_mavlink_vehicle_heartbeat, wire="mavlink"),
    Row("7b", "MAVLink: controller silent for 6 s (no HEARTBEAT, no targets), mid-approach",
        "the emulated autopilot's guided timeout (3 s) stops the vehicle (within 3.5 s)",
        "diffdrive", 20, 2, False, judge_mavlink_controller_silent, wire="mavlink"),
    Row("7c", "MAVLink: 20 % packet loss, both directions", ">= 99 % dock; no guided timeout",
        "diffdrive", 100, 2, True, judge_mavlink_loss, wire="mavlink"),
    Row("7d", "MAVLink: forged (unsigned, wrong key) and replayed packets both ways, "
        "signing on", "none acted on (counted refused by vehicle and controller; no mode, "
        "arming, target or measurement changed); docks, lateral <= 5 mm, heading <= 0.5 deg",
        "diffdrive", 20, 2, True, judge_mavlink_forged, wire="mavlink"),
    Row("8", "Ackermann: 20 % frame loss + 2 s dock blackout in the final approach",
        ">= 99 % dock; lateral <= 20 mm, heading <= 1 deg", "ackermann", 100, 2, True,
        judge_car),
)}
"""The campaign rows by key."""

PENDING_ROWS: tuple[tuple[str, str, str], ...] = ()
"""Rows not run yet: (key, fault, criterion); reported as NOT RUN (a failing campaign row)."""


def required_docked(row: Row, runs: int) -> int:
    """Runs that must dock: all but 1 % (rounded down) where the row requires docking."""
    if not row.require_docked:
        return 0
    return runs - runs // 100


def finite_or_none(x: Any) -> Any:
    """JSON-safe float (None for inf/nan), anything else unchanged."""
    return None if isinstance(x, float) and not math.isfinite(x) else x
