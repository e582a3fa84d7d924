"""Lockstep SIL over MAVLink: the emulator as an ArduPilot Rover and the controller's twist
output on a byte pipe. Docking accuracy, determinism, and acceptance 6 of issue 9 (the
vehicle's heartbeat stops -> commanding stops within 3.5 s with the reason; resumes)."""

from __future__ import annotations

import math

import pytest

from bridge.byte_pipe import BytePipe
from bridge.links import open_link
from bridge.mavlink_signing import Signer, key_from_passphrase
from controller.clock import SimClock
from controller.step import DockingController
from controller.types import Phase, Pose2D
from firmware_sim.mavlink_vehicle import SIGNING_EPOCH_UNIX_S, MavlinkVehicle
from firmware_sim.scenario import load_scenario
from tools.controller_config import controller_config_from_scenario, dock_ned_from_scenario
from tools.sil import run_sil


class _Loop:
    """Emulator + MAVLink link + twist controller in lockstep, one tick per step()."""

    def __init__(self, seed: int, signing_key: bytes | None = None, **link_kw) -> None:
        scenario = load_scenario(None)
        self.cfg = controller_config_from_scenario(scenario, output="twist")
        pipe = BytePipe()
        self.clock = SimClock()
        self.vehicle = MavlinkVehicle(scenario, seed, pipe.a, signing_key=signing_key)
        if signing_key is not None:  # our signing clock follows the emulator's (sim time)
            link_kw["signer"] = Signer(signing_key, unix_time_s=lambda: SIGNING_EPOCH_UNIX_S
                                       + self.clock.now())
        self.link = open_link("mavlink:pipe", clock_now=self.clock.now, pipe=pipe.b,
                              fiducial_dock=Pose2D(scenario.dock.fiducial_x_m, 0.0, 0.0),
                              **link_kw)
        self.ctrl = DockingController(self.cfg)
        self.ctrl.estimator.set_dock_ned(dock_ned_from_scenario(scenario))
        st = scenario.start
        self.ctrl.initialise_pose(Pose2D(st.x_m, st.y_m, math.radians(st.yaw_deg)), 0.05, 0.03)
        self.ctrl.request_dock()
        self.period = 1.0 / self.cfg.rate_hz

    def step(self) -> tuple[object, bool]:
        """One tick: (controller output, whether the twist command went out)."""
        self.clock.advance(self.period)
        self.vehicle.step(self.period)
        out = self.ctrl.step(self.link.read(), self.clock.now(), self.period)
        sent = [self.link.write(c) for c in out.commands]
        return out, sent[0]

    def run_to_dock(self, max_s: float) -> bool:
        """Tick until DOCKED (True) or max_s [s] of sim time (False)."""
        for _ in range(round(max_s / self.period)):
            if self.step()[0].telemetry.phase == Phase.DOCKED:
                return True
        return False


@pytest.fixture(scope="module")
def mavlink_run():
    return run_sil(load_scenario(None), seed=1, wire="mavlink")


def test_docks_over_mavlink_within_millimetres(mavlink_run) -> None:
    r = mavlink_run
    print(f"\nmavlink: lateral {r.final_lateral_error_m * 1e3:.2f} mm, heading "
          f"{r.final_heading_error_deg:.3f} deg, time to dock {r.time_to_dock_s} s, "
          f"speed-up {r.speedup:.0f}x")
    assert r.docked, r.reason
    assert r.final_lateral_error_m <= 0.005
    assert r.final_heading_error_deg <= 0.5


def test_mavlink_run_is_deterministic(mavlink_run) -> None:
    again = run_sil(load_scenario(None), seed=1, wire="mavlink")
    assert again.final_x_m == mavlink_run.final_x_m
    assert again.final_lateral_error_m == mavlink_run.final_lateral_error_m
    assert again.time_to_dock_s == mavlink_run.time_to_dock_s


def test_heartbeat_loss_stops_commanding_within_3_5_s_and_resumes() -> None:
    loop = _Loop(5)
    vehicle, link, clock = loop.vehicle, loop.link, loop.clock
    t_lost = t_stopped = t_back = t_resumed = None
    docked = False
    for _ in range(round(80.0 / loop.period)):
        out, sent = loop.step()
        t = clock.now()
        if t_lost is None and out.telemetry.phase == Phase.NAVIGATE and t > 6.0:
            vehicle.heartbeat_enabled = False
            t_lost = t
        if t_lost is not None and t_stopped is None and not sent:
            t_stopped = t
        if t_stopped is not None and t_back is None and t - t_stopped > 2.0:
            vehicle.heartbeat_enabled = True
            t_back = t
        if t_back is not None and t_resumed is None and sent:
            t_resumed = t
        if out.telemetry.phase == Phase.DOCKED:
            docked = True
            break
    events = " | ".join(link.events)
    print(f"\nheartbeat stopped at {t_lost:.2f} s, commanding stopped after "
          f"{t_stopped - t_lost:.2f} s, heartbeat back at {t_back:.2f} s, commanding resumed "
          f"after {t_resumed - t_back:.2f} s; docked {docked}; events: {events}")
    assert t_stopped - t_lost <= 3.5
    assert "vehicle lost: no HEARTBEAT" in events
    assert any("vehicle lost" in s for s in loop.ctrl.summary()["safe_stops"])
    assert t_resumed is not None and "resuming" in events
    assert docked


def test_docks_with_signing_on_both_ends() -> None:
    """Emulator and controller sign everything and refuse what is not signed with the key."""
    loop = _Loop(2, signing_key=key_from_passphrase("dock-secret"))
    docked = loop.run_to_dock(60.0)
    link, vehicle = loop.link, loop.vehicle
    stats = link.stats()
    print(f"\nsigned run: docked {docked}; signing checks {stats['signing']}; emulator "
          f"{ {k: v for k, v in vehicle.stats().items() if 'sig' in k or k == 'unsigned'} }")
    assert docked
    assert stats["signing"]["ok"] > 100 and stats["signing"]["bad_signature"] == 0
    assert vehicle.stats()["bad_signature"] == 0 and vehicle.stats()["unsigned"] == 0


def test_docks_with_set_attitude_target() -> None:
    """The SET_ATTITUDE_TARGET option (thrust x CRUISE_SPEED, body yaw rate) docks too."""
    scenario = load_scenario(None)
    loop = _Loop(3, command="attitude", cruise_speed_mps=scenario.autopilot.cruise_speed_mps)
    docked = loop.run_to_dock(60.0)
    truth = loop.vehicle.truth
    print(f"\nattitude target: docked {docked}, lateral {abs(truth.y_m) * 1e3:.2f} mm, "
          f"heading {abs(math.degrees(truth.yaw_rad)):.3f} deg, targets accepted "
          f"{loop.vehicle.stats()['targets_accepted']}")
    assert docked and abs(truth.y_m) <= 0.005
    assert loop.vehicle.stats()["targets_accepted"] > 100
