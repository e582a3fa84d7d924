"""Docking mission: transitions, timeouts, retries, abort, commands, safe stop, closed loop."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.dubins import dubins_shortest
from controller.kinematics import rear_axle_step, unicycle_step
from controller.mission import (
    ACKERMANN,
    DIFF_DRIVE,
    DockingMission,
    MissionOutput,
    MissionParams,
    ackermann_approach_path,
    dock_axis_twist,
)
from controller.types import Phase, Pose2D, VehicleState

DT = 0.01
STAGING = Pose2D(-0.7, 0.0, 0.0)


def contact(p: Pose2D) -> bool:
    """firmware_sim-like dock contact: pressed past x = -5 mm, within 10 mm and 2 deg."""
    return p.x_m >= -0.005 and abs(p.y_m) <= 0.01 and abs(p.yaw_rad) <= math.radians(2.0)


def camera_sees(p: Pose2D) -> bool:
    """Dock camera: range <= 3 m, dock within +-35 deg of the heading (always at < 5 cm)."""
    r = math.hypot(p.x_m, p.y_m)
    if r < 0.05:
        return True
    bearing = math.atan2(-p.y_m, -p.x_m) - p.yaw_rad
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    return r <= 3.0 and abs(bearing) <= math.radians(35.0)


class World:
    """A perfect plant around the mission: exact unicycle (or rear-axle car), ideal pose."""

    def __init__(
        self,
        mission: DockingMission,
        pose: Pose2D,
        deadband_mps: float = 0.01,
        with_contact: bool = True,
        wheelbase_m: float = 0.6,
    ) -> None:
        self.m = mission
        self.pose = pose
        self.t = 0.0
        self.deadband = deadband_mps
        self.with_contact = with_contact
        self.stable = 0
        self.wheelbase = wheelbase_m
        self.events: list[str] = []
        self.outputs: list[MissionOutput] = []
        self.noise: tuple[random.Random, float, float] | None = None  # (rng, std_m, std_rad)
        self.est_offset = (0.0, 0.0, 0.0)  # estimate - truth (x_m, y_m, yaw_rad)

    def step(self, move: bool = True, **override) -> MissionOutput:
        """One tick: sense, mission.update, then move the plant by the commanded twist."""
        seen = override.pop("dock_seen", camera_sees(self.pose))
        self.stable = self.stable + 1 if seen else 0
        kw = dict(
            dock_seen=seen,
            dock_stable=self.stable >= 5,
            contact_docked=self.with_contact and contact(self.pose),
        )
        kw.update(override)
        ox, oy, oyaw = self.est_offset
        est = Pose2D(self.pose.x_m + ox, self.pose.y_m + oy, self.pose.yaw_rad + oyaw)
        if self.noise is not None:
            rng, sm, sr = self.noise
            est = Pose2D(
                est.x_m + rng.gauss(0, sm),
                est.y_m + rng.gauss(0, sm),
                est.yaw_rad + rng.gauss(0, sr),
            )
        out = self.m.update(self.t, est, **kw)
        self.events.extend(out.events)
        self.outputs.append(out)
        v, w = out.twist.v_mps, out.twist.omega_radps
        if move:
            if self.m.params.vehicle == ACKERMANN:
                v = 0.0 if abs(v) < self.deadband else v
                self.pose = rear_axle_step(self.pose, v, out.steer_rad, DT, self.wheelbase)
            else:
                if abs(v) < self.deadband and abs(w) * 0.25 < self.deadband:
                    v = w = 0.0  # both wheels inside the motor deadband
                self.pose = unicycle_step(self.pose, v, w, DT)
        self.t += DT
        return out

    def run_until(self, pred, max_s: float, **override) -> MissionOutput:
        """Step until pred(out) or max_s of simulated time; return the last output."""
        out = None
        for _ in range(int(round(max_s / DT))):
            out = self.step(**dict(override))
            if pred(out):
                return out
        assert out is not None
        return out


def phase_is(*phases: Phase):
    """Predicate: the output's phase is one of phases."""
    return lambda out: out.phase in phases


# --------------------------------------------------------------------------- closed loop
def test_closed_loop_unicycle_docks_within_5mm_and_half_degree():
    """Issue 5: perfect unicycle, 12 seeded starts 1-6 m out, bearing +-60 deg, any heading,
    1 cm/s wheel deadband: each docks (contact) with |lateral| < 5 mm and |heading| < 0.5 deg,
    at most 2 direction changes, no retry."""
    rng = random.Random(11)
    worst = (0.0, 0.0, 0.0, 0)
    for _ in range(12):
        d = rng.uniform(1.0, 6.0)
        b = rng.uniform(-math.pi / 3, math.pi / 3)
        start = Pose2D(-d * math.cos(b), d * math.sin(b), rng.uniform(-math.pi, math.pi))
        m = DockingMission()
        assert m.dock().accepted
        w = World(m, start)
        out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 90.0)
        assert out.phase == Phase.DOCKED, (start, out.reason, w.events)
        lat, head = abs(w.pose.y_m), abs(math.degrees(w.pose.yaw_rad))
        assert lat < 0.005 and head < 0.5
        assert out.direction_changes <= 2 and out.retries == 0
        worst = (
            max(worst[0], lat),
            max(worst[1], head),
            max(worst[2], w.t),
            max(worst[3], out.direction_changes),
        )
        names = [e.split(":")[0] for e in w.events]
        assert names == [
            "IDLE->NAVIGATE",
            "NAVIGATE->WAIT_DETECTION",
            "WAIT_DETECTION->FINAL_APPROACH",
            "FINAL_APPROACH->DOCKED",
        ]
    print(
        f"\nworst lateral {worst[0] * 1e3:.3f} mm, heading {worst[1]:.4f} deg, "
        f"time {worst[2]:.1f} s, direction changes {worst[3]}"
    )


def test_noisy_estimate_docks_without_retries():
    """Estimate noise 1 mm / 0.1 deg per tick: the dock-axis law of the last 20 cm does not chase
    the noise (the polar law is singular at its goal), so 5 starts dock first time, < 5 mm and
    < 0.5 deg."""
    rng = random.Random(4)
    for _ in range(5):
        d = rng.uniform(1.0, 6.0)
        b = rng.uniform(-math.pi / 3, math.pi / 3)
        start = Pose2D(-d * math.cos(b), d * math.sin(b), rng.uniform(-math.pi, math.pi))
        m = DockingMission()
        m.dock()
        w = World(m, start)
        w.noise = (random.Random(rng.random()), 0.001, math.radians(0.1))
        out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 90.0)
        assert out.phase == Phase.DOCKED and out.retries == 0, (start, w.events)
        assert abs(w.pose.y_m) < 0.005 and abs(math.degrees(w.pose.yaw_rad)) < 0.5


def test_dock_axis_twist_steers_back_to_the_axis():
    """Left of the axis (y > 0) -> turn right; nose left -> turn right; speed floor; stop."""
    appr = MissionParams().approach
    t = dock_axis_twist(Pose2D(-0.1, 0.005, 0.0), appr, 100.0, 20.0)
    assert t.v_mps == pytest.approx(0.1 * appr.gains.k_rho) and t.omega_radps < 0.0
    t = dock_axis_twist(Pose2D(-0.1, 0.0, 0.02), appr, 100.0, 20.0)
    assert t.omega_radps < 0.0
    t = dock_axis_twist(Pose2D(-0.01, 0.0, 0.0), appr, 100.0, 20.0)
    assert t.v_mps == appr.v_min_mps
    t = dock_axis_twist(Pose2D(-0.001, 0.003, 0.01), appr, 100.0, 20.0)
    assert (t.v_mps, t.omega_radps) == (0.0, 0.0)


def test_docked_by_pose_needs_n_ticks_without_contact():
    """No contact switch: DOCKED only after the pose is within tolerance (position AND heading)
    for docked_ticks consecutive ticks; one tick outside restarts the count."""
    params = MissionParams(docked_ticks=10)
    m = DockingMission(params)
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0), with_contact=False)
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    inside = Pose2D(-0.002, 0.001, math.radians(0.2))
    off_heading = Pose2D(-0.002, 0.001, math.radians(1.0))  # position fine, heading not
    w.pose = inside
    for _ in range(params.docked_ticks - 1):
        assert w.step(move=False).phase == Phase.FINAL_APPROACH
    w.pose = off_heading
    assert w.step(move=False).phase == Phase.FINAL_APPROACH
    w.pose = inside
    for _ in range(params.docked_ticks - 1):
        assert w.step(move=False).phase == Phase.FINAL_APPROACH
    out = w.step(move=False)
    assert out.phase == Phase.DOCKED and "pose within tolerance for 10 ticks" in w.events[-1]


def test_closed_loop_docks_by_pose_without_contact_and_holds_zero():
    """Closed loop without a contact switch: docked by the pose check, then zero is held."""
    params = MissionParams()
    m = DockingMission(params)
    m.dock()
    w = World(m, Pose2D(-2.0, 0.4, -0.5), with_contact=False)
    out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 60.0)
    assert out.phase == Phase.DOCKED and "pose within tolerance" in w.events[-1]
    assert math.hypot(w.pose.x_m, w.pose.y_m) <= params.docked_position_tolerance_m
    assert abs(w.pose.yaw_rad) <= params.docked_heading_tolerance_rad
    for _ in range(20):
        out = w.step()
        assert out.phase == Phase.DOCKED and out.twist.v_mps == 0.0 and out.twist.omega_radps == 0.0


def test_undock_backs_out_to_staging_then_idle():
    """undock() from DOCKED drives backwards to the staging pose, then IDLE."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    assert w.run_until(phase_is(Phase.DOCKED), 30.0).phase == Phase.DOCKED
    res = m.undock()
    assert res.accepted and m.phase == Phase.UNDOCK
    out = w.run_until(phase_is(Phase.IDLE, Phase.ABORTED), 30.0)
    assert out.phase == Phase.IDLE and "undocked" in w.events[-1]
    undock_v = [o.twist.v_mps for o in w.outputs if o.phase == Phase.UNDOCK]
    assert min(undock_v) < 0.0 and max(undock_v) <= 1e-9
    assert math.hypot(w.pose.x_m - STAGING.x_m, w.pose.y_m) <= 0.02


# --------------------------------------------------------------------------- commands
def test_dock_when_docked_is_a_noop_and_undock_when_not_docked_is_refused():
    """dock() in DOCKED changes nothing; undock() outside DOCKED returns a clear refusal."""
    m = DockingMission()
    res = m.undock()
    assert not res.accepted and "not docked" in res.reason and "IDLE" in res.reason
    m.dock()
    res = m.dock()
    assert res.accepted and "no-op" in res.reason and m.phase == Phase.NAVIGATE
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.FINAL_APPROACH), 10.0)
    res = m.undock()
    assert not res.accepted and "FINAL_APPROACH" in res.reason
    w.run_until(phase_is(Phase.DOCKED), 30.0)
    n = len(w.events)
    res = m.dock()
    assert res.accepted and "already docked" in res.reason and m.phase == Phase.DOCKED
    out = w.step()
    assert out.phase == Phase.DOCKED and len(w.events) == n  # no transition
    assert m.cancel().accepted and m.phase == Phase.IDLE


# --------------------------------------------------------------------------- timeouts, retries
def test_wait_detection_timeouts_retry_three_times_then_abort():
    """No stable detection ever: each wait times out -> RETRY; the 4th failure aborts."""
    params = MissionParams(wait_detection_timeout_s=1.0)
    m = DockingMission(params)
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    out = w.run_until(phase_is(Phase.ABORTED), 60.0, dock_stable=False)
    assert out.phase == Phase.ABORTED and out.retries == 3
    assert "no stable dock detection" in out.reason and "aborted after 3 retries" in out.reason
    assert sum("->RETRY" in e for e in w.events) == 3
    assert out.twist.v_mps == 0.0 and out.twist.omega_radps == 0.0
    for _ in range(10):  # stays aborted and still
        out = w.step(dock_stable=True)
        assert out.phase == Phase.ABORTED and out.twist.v_mps == 0.0
    assert m.dock().reason == "docking started" and m.retries == 0  # restart allowed


def test_navigate_timeout_counts_as_failure():
    """Vehicle that never moves: NAVIGATE times out -> RETRY with the reason."""
    m = DockingMission(MissionParams(navigate_timeout_s=2.0))
    m.dock()
    w = World(m, Pose2D(-3.0, 1.0, 2.0))
    out = w.run_until(phase_is(Phase.RETRY), 5.0, move=False)
    assert out.phase == Phase.RETRY and out.retries == 1
    assert "staging pose not reached within 2 s" in out.reason
    assert 2.0 < w.t <= 2.0 + 3 * DT


def test_final_approach_timeout_and_phase_timeouts_everywhere():
    """A stalled final approach times out -> RETRY; a stalled RETRY / UNDOCK time out too."""
    m = DockingMission(
        MissionParams(final_approach_timeout_s=1.0, retry_timeout_s=1.0, max_retries=1)
    )
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    w.pose = Pose2D(-0.3, 0.0, 0.0)  # stalled halfway in
    out = w.run_until(phase_is(Phase.RETRY), 3.0, move=False)
    assert "final approach not done within 1 s" in out.reason and out.retries == 1
    out = w.run_until(phase_is(Phase.ABORTED), 3.0, move=False)
    assert out.phase == Phase.ABORTED and "staging pose not regained" in out.reason
    # undock timeout -> ABORTED
    m2 = DockingMission(MissionParams(undock_timeout_s=1.0))
    m2.dock()
    w2 = World(m2, Pose2D(-0.7, 0.0, 0.0))
    w2.run_until(phase_is(Phase.DOCKED), 30.0)
    m2.undock()
    out = w2.run_until(phase_is(Phase.ABORTED), 3.0, move=False)
    assert out.phase == Phase.ABORTED and "undock" in out.reason


def test_lateral_error_at_dock_entry_fails_the_approach():
    """Past the entry line with 3 cm lateral error: failed approach -> RETRY, reason says why."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    w.pose = Pose2D(-0.1, 0.03, 0.0)  # e.g. the estimate jumped after a better detection
    out = w.step()
    assert out.phase == Phase.RETRY and "lateral error +0.030 m" in out.reason
    assert out.twist.v_mps == 0.0
    # RETRY backs out to staging then waits for detection again
    out = w.run_until(phase_is(Phase.WAIT_DETECTION), 20.0)
    assert out.phase == Phase.WAIT_DETECTION and out.retries == 1
    assert w.run_until(phase_is(Phase.DOCKED), 30.0).phase == Phase.DOCKED


def test_overshoot_without_contact_fails():
    """x past the dock by more than overshoot_m with no contact -> failed approach."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0), with_contact=False)
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    w.pose = Pose2D(0.05, 0.0, 0.0)
    out = w.step()
    assert out.phase == Phase.RETRY and "overshoot" in out.reason


def test_dock_lost_in_final_approach_safe_stops_then_retries_when_seen():
    """Dock unseen > dock_lost_timeout_s: SAFE_STOP (zero, reason); seen again -> RETRY."""
    p = MissionParams(dock_lost_timeout_s=0.5, fault_clear_s=0.2)
    m = DockingMission(p)
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    out = w.run_until(phase_is(Phase.SAFE_STOP), 2.0, dock_seen=False)
    assert out.phase == Phase.SAFE_STOP and "dock lost" in out.reason and out.retries == 1
    for _ in range(30):  # still blind: stays stopped
        out = w.step(dock_seen=False)
        assert out.phase == Phase.SAFE_STOP and out.twist.v_mps == 0.0
    out = w.run_until(phase_is(Phase.RETRY), 1.0)
    assert out.phase == Phase.RETRY and "dock seen again" in w.events[-1]
    assert "resumed after: dock lost" in out.reason
    assert w.run_until(phase_is(Phase.DOCKED), 40.0).phase == Phase.DOCKED
    assert m.retries == 1


@pytest.mark.parametrize(
    ("kw", "text"),
    [
        ({"fault_reason": "stale measurements: odometry"}, "stale measurements: odometry"),
        ({"fault_reason": "estimator fault: dock pose rejected 10x"}, "estimator fault"),
        ({"fault_reason": "link down: bus-off"}, "link down"),
        ({"vehicle_state": VehicleState.WATCHDOG}, "WATCHDOG"),
        ({"vehicle_state": VehicleState.ESTOP}, "ESTOP"),
        ({"vehicle_state": VehicleState.FAULT}, "FAULT"),
    ],
    ids=["stale", "estimator", "link", "watchdog", "estop", "vehicle-fault"],
)
def test_safe_stop_on_each_fault_kind(kw, text):
    """Each fault: SAFE_STOP with zero twist and the reason; cleared -> back to staging/retry."""
    m = DockingMission(MissionParams(fault_clear_s=0.2))
    m.dock()
    w = World(m, Pose2D(-3.0, 0.5, 0.3))
    w.run_until(lambda o: o.twist.v_mps > 0.1, 5.0)
    out = w.step(**kw)
    assert out.phase == Phase.SAFE_STOP and text in out.reason
    assert (out.twist.v_mps, out.twist.omega_radps) == (0.0, 0.0)
    assert out.clear_watchdog == (kw.get("vehicle_state") == VehicleState.WATCHDOG)
    for _ in range(50):
        out = w.step(**kw)
        assert out.phase == Phase.SAFE_STOP and out.twist.v_mps == 0.0
    out = w.step()  # cleared, but must stay clear for fault_clear_s
    assert out.phase == Phase.SAFE_STOP
    out = w.run_until(lambda o: o.phase != Phase.SAFE_STOP, 1.0)
    assert out.phase == Phase.NAVIGATE and out.retries == 0  # NAVIGATE resumes, no retry used
    # a fault in the final approach resumes through RETRY (back to staging), counted
    w.run_until(phase_is(Phase.FINAL_APPROACH), 60.0)
    out = w.step(**kw)
    assert out.phase == Phase.SAFE_STOP and out.retries == 1
    out = w.run_until(lambda o: o.phase != Phase.SAFE_STOP, 1.0)
    assert out.phase == Phase.RETRY
    assert w.run_until(phase_is(Phase.DOCKED), 60.0).phase == Phase.DOCKED


def test_clear_watchdog_only_when_watchdog_is_the_only_fault():
    """clear_watchdog asks the vehicle to clear its WATCHDOG only when nothing else is wrong."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-2.0, 0.0, 0.0))
    out = w.step(vehicle_state=VehicleState.WATCHDOG, fault_reason="link down")
    assert out.phase == Phase.SAFE_STOP and not out.clear_watchdog
    assert "link down" in out.reason and "WATCHDOG" in out.reason
    out = w.step(vehicle_state=VehicleState.WATCHDOG)
    assert out.clear_watchdog and out.twist.v_mps == 0.0


def test_dock_during_undock_safe_stop_resumes_docking():
    """A safe stop while undocking resumes the undock, unless dock() asked to dock again."""
    m = DockingMission(MissionParams(fault_clear_s=0.0))
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.DOCKED), 30.0)
    m.undock()
    w.step()
    assert w.step(fault_reason="link down").phase == Phase.SAFE_STOP
    assert m.dock().accepted and m.phase == Phase.SAFE_STOP
    out = w.step()
    assert out.phase == Phase.NAVIGATE


def test_persistent_fault_aborts_after_safe_stop_timeout():
    """A fault that never clears aborts after safe_stop_timeout_s, with the fault in the reason."""
    m = DockingMission(MissionParams(safe_stop_timeout_s=2.0))
    m.dock()
    w = World(m, Pose2D(-2.0, 0.0, 0.0))
    out = w.run_until(phase_is(Phase.ABORTED), 5.0, vehicle_state=VehicleState.ESTOP)
    assert out.phase == Phase.ABORTED and "ESTOP" in out.reason and "not cleared" in out.reason


def test_faults_outside_active_phases_do_not_change_phase():
    """IDLE and DOCKED already hold zero: a fault there is not a SAFE_STOP."""
    m = DockingMission()
    out = m.update(0.0, None, dock_seen=False, dock_stable=False, fault_reason="link down")
    assert out.phase == Phase.IDLE and out.twist.v_mps == 0.0


def test_no_pose_estimate_holds_still_with_reason():
    """Before the estimator is initialised the mission waits (zero), reason says so."""
    m = DockingMission()
    m.dock()
    out = m.update(0.0, None, dock_seen=False, dock_stable=False)
    assert out.phase == Phase.NAVIGATE and out.twist.v_mps == 0.0
    assert "waiting for a pose estimate" in out.reason


def test_bad_inputs_and_params_are_refused():
    """Time going backwards, NaN pose and bad params give ValueError naming the field."""
    m = DockingMission()
    m.update(1.0, None, dock_seen=False, dock_stable=False)
    with pytest.raises(ValueError, match="t_s=0.5"):
        m.update(0.5, None, dock_seen=False, dock_stable=False)
    with pytest.raises(ValueError, match="pose_dock"):
        m.update(2.0, Pose2D(float("nan"), 0, 0), dock_seen=False, dock_stable=False)
    with pytest.raises(ValueError, match="vehicle='tank'"):
        MissionParams(vehicle="tank")
    with pytest.raises(ValueError, match="max_retries=-1"):
        MissionParams(max_retries=-1)
    with pytest.raises(ValueError, match="navigate_timeout_s=0.0"):
        MissionParams(navigate_timeout_s=0.0)
    with pytest.raises(ValueError, match="docked_position_tolerance_m"):
        MissionParams(docked_position_tolerance_m=0.001)


def test_direction_changes_are_counted():
    """Dock forward then undock backwards: one sign change of v counted during the undock."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    out = w.run_until(phase_is(Phase.DOCKED), 30.0)
    assert out.direction_changes == 0
    m.undock()  # resets the count for the new manoeuvre
    w.step()
    w.run_until(phase_is(Phase.IDLE), 30.0)
    assert m.direction_changes == 0  # only reverse motion in the undock
    m.dock()
    out = w.run_until(phase_is(Phase.DOCKED), 40.0)
    assert out.phase == Phase.DOCKED and out.direction_changes <= 1


# --------------------------------------------------------------------------- car
@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 6.0), st.floats(-math.pi / 3, math.pi / 3), st.floats(-math.pi, math.pi))
def test_ackermann_approach_path_ends_aligned_at_staging(d, b, h):
    """The car path starts at the vehicle and ends at staging heading along the dock axis."""
    start = Pose2D(-d * math.cos(b), d * math.sin(b), h)
    path = ackermann_approach_path(start, STAGING, 1.3, lead_in_m=1.0)
    assert path.vertex(0) == pytest.approx((start.x_m, start.y_m), abs=1e-9)
    assert path.vertex(path.n_vertices - 1) == pytest.approx((-0.7, 0.0), abs=1e-6)
    assert abs(path.heading_at(path.length_m)) < 0.05 / 1.3 + 1e-9  # one step of arc at most


def test_ackermann_approach_path_prefers_an_s_curve_to_a_loop():
    """Start 2.5 m short of the nominal lead-in and 2.2 m off the axis: the nominal lead-in
    needs an 11 m loop (RSL infeasible at R = 1.3 m); a shorter lead-in gives an S-curve."""
    start = Pose2D(-4.232, 2.214, math.radians(8.3))
    lead = Pose2D(-1.7, 0.0, 0.0)
    assert dubins_shortest(start, lead, 1.3).length_m > 10.0
    path = ackermann_approach_path(start, STAGING, 1.3, lead_in_m=1.0)
    assert path.length_m < 6.0
    steps = [abs(path.curvature_at(s_)) for s_ in np.linspace(0, path.length_m, 200)]
    assert max(steps) <= 1 / 1.3 * 1.05


def test_closed_loop_ackermann_docks():
    """Rear-axle car (L = 0.6 m, 30 deg): 3 starts dock within 2 cm and 1 deg, no reversing."""
    rng = random.Random(2)
    for _ in range(3):
        d = rng.uniform(1.0, 6.0)
        b = rng.uniform(-math.pi / 3, math.pi / 3)
        start = Pose2D(-d * math.cos(b), d * math.sin(b), rng.uniform(-math.pi, math.pi))
        m = DockingMission(MissionParams(vehicle=ACKERMANN))
        m.dock()
        w = World(m, start)
        out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 90.0)
        assert out.phase == Phase.DOCKED, (start, out.reason, w.events)
        assert abs(w.pose.y_m) < 0.02 and abs(math.degrees(w.pose.yaw_rad)) < 1.0
        assert out.direction_changes == 0 and out.steer_rad is not None
        assert m.path is None  # the pursuit is dropped once docked
        print(
            f"car from {start}: lateral {w.pose.y_m * 1e3:+.2f} mm, "
            f"heading {math.degrees(w.pose.yaw_rad):+.3f} deg, {w.t:.1f} s"
        )
    m.undock()
    out = w.run_until(phase_is(Phase.IDLE, Phase.ABORTED), 30.0)
    assert out.phase == Phase.IDLE
    assert min(o.twist.v_mps for o in w.outputs if o.phase == Phase.UNDOCK) < 0.0


def test_car_replans_when_the_estimate_jumps_and_pursuit_final_law_docks():
    """A 25 cm estimate correction mid-navigation re-plans the path from the corrected pose at
    once; the alternative final law (pure pursuit on the axis) docks too."""
    m = DockingMission(MissionParams(vehicle=ACKERMANN, car_final_law="pursuit"))
    m.dock()
    w = World(m, Pose2D(-4.0, 2.0, 0.5))
    w.run_until(lambda o: w.t > 3.0, 5.0)
    before = m.path
    assert before is not None and m.phase == Phase.NAVIGATE
    w.step()
    assert m.path is before  # no jump, no re-plan
    w.est_offset = (0.25, -0.1, 0.0)  # the first dock sighting corrects the estimate
    w.step()
    after = m.path
    assert after is not before
    assert after.vertex(0) == pytest.approx((w.pose.x_m + 0.25, w.pose.y_m - 0.1), abs=0.02)
    w.est_offset = (0.0, 0.0, 0.0)  # and back (the next correction): re-planned again
    out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 90.0)
    assert out.phase == Phase.DOCKED, (out.reason, w.events)
    assert abs(w.pose.y_m) < 0.02 and abs(math.degrees(w.pose.yaw_rad)) < 2.0


def test_restage_when_the_detection_moves_the_estimate():
    """At staging the first stable detection shows the vehicle 10 cm off: NAVIGATE again
    (re-staging, not a retry), then approach and dock."""
    m = DockingMission()
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.est_offset = (0.0, 0.1, 0.0)  # odometry drift: the vehicle believes it is at staging
    w.pose = Pose2D(-0.7, -0.1, 0.0)
    out = w.run_until(phase_is(Phase.WAIT_DETECTION), 5.0)
    w.est_offset = (0.0, 0.0, 0.0)  # the detection corrects the estimate
    out = w.run_until(lambda o: o.phase != Phase.WAIT_DETECTION, 5.0)
    assert out.phase == Phase.NAVIGATE and "re-staging 1" in w.events[-1]
    assert out.retries == 0
    out = w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 40.0)
    assert out.phase == Phase.DOCKED and out.retries == 0
    assert abs(w.pose.y_m) < 0.005


def test_scan_in_place_when_the_dock_is_not_seen_at_staging():
    """No detection at staging: the diff drive turns in place (v = 0) within +-40 deg of the
    staging heading; once the dock is seen it stops turning."""
    p = MissionParams()
    m = DockingMission(p)
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.WAIT_DETECTION), 5.0)
    outs = [w.step(dock_seen=False) for _ in range(1000)]
    assert all(o.phase == Phase.WAIT_DETECTION and o.twist.v_mps == 0.0 for o in outs)
    turning = [o for o in outs if o.twist.omega_radps != 0.0]
    assert turning and {math.copysign(1, o.twist.omega_radps) for o in turning} == {1.0, -1.0}
    assert abs(w.pose.yaw_rad) <= p.scan_amplitude_rad + 0.01
    out = w.step(dock_seen=True)
    assert out.twist.omega_radps == 0.0


def test_dock_still_lost_backs_out_to_look_again():
    """Dock lost in the final approach and not seen again: after dock_lost_resume_s the mission
    goes to RETRY anyway (back to staging, where the dock should be in view)."""
    p = MissionParams(dock_lost_resume_s=1.0)
    m = DockingMission(p)
    m.dock()
    w = World(m, Pose2D(-0.7, 0.0, 0.0))
    w.run_until(phase_is(Phase.FINAL_APPROACH), 5.0)
    w.run_until(phase_is(Phase.SAFE_STOP), 2.0, dock_seen=False)
    t0 = w.t
    out = w.run_until(lambda o: o.phase != Phase.SAFE_STOP, 3.0, dock_seen=False)
    assert out.phase == Phase.RETRY and "still not seen" in w.events[-1]
    assert 1.0 <= w.t - t0 <= 1.1


def test_mission_output_is_an_immutable_named_tuple() -> None:
    """The per-tick output is a typing.NamedTuple (cheap to build, immutable)."""
    m = DockingMission()
    m.dock()
    out = m.update(0.0, STAGING, dock_seen=False, dock_stable=False)
    assert isinstance(out, MissionOutput) and isinstance(out, tuple)
    assert out == MissionOutput(*out) and out.steer_rad is None
    with pytest.raises(AttributeError):
        out.phase = Phase.IDLE  # type: ignore[misc]


def test_every_transition_made_is_declared_and_others_are_refused() -> None:
    """Closed-loop runs (dock, undock, a retry, a safe stop) only make declared transitions,
    every phase has a handler, and an undeclared transition fails the assertion."""
    from controller.mission import TRANSITIONS

    assert set(TRANSITIONS) == set(Phase)
    for vehicle in (DIFF_DRIVE, ACKERMANN):
        m = DockingMission(MissionParams(vehicle=vehicle, wait_detection_timeout_s=1.0))
        m.dock()
        w = World(m, Pose2D(-2.0, 0.5, 0.2))
        w.run_until(phase_is(Phase.WAIT_DETECTION), 40.0)
        w.run_until(phase_is(Phase.RETRY), 3.0, dock_seen=False)
        w.run_until(phase_is(Phase.FINAL_APPROACH), 60.0)
        w.step(fault_reason="stale measurements: odometry")
        w.run_until(phase_is(Phase.DOCKED, Phase.ABORTED), 90.0)
        m.undock()
        w.run_until(phase_is(Phase.IDLE, Phase.ABORTED), 30.0)
        names = {p.name: p for p in Phase}
        made = {tuple(names[n] for n in e.split(":")[0].split("->")) for e in w.events}
        assert (Phase.FINAL_APPROACH, Phase.SAFE_STOP) in made and (
            Phase.WAIT_DETECTION, Phase.RETRY) in made, w.events
        assert all(b in TRANSITIONS[a] for a, b in made)
        assert w.outputs[-1].phase == Phase.IDLE, w.events
    m = DockingMission()
    with pytest.raises(AssertionError, match="IDLE->UNDOCK"):
        m._enter(Phase.UNDOCK, "not allowed")
