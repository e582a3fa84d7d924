"""DockingMission.adopt_docked(): a vehicle found on the dock is taken as DOCKED (IDLE -> DOCKED,
a declared transition) only with dock contact and a measured pose within the docked
tolerances, and undock() then backs it out to the staging pose."""

from __future__ import annotations

import math

import pytest

from controller.mission import ACKERMANN, DIFF_DRIVE, TRANSITIONS, DockingMission, MissionParams
from controller.types import Phase, Pose2D
from tests.controller.test_mission import STAGING, World, phase_is

DOCKED = Pose2D(0.0, 0.0, 0.0)


def test_idle_to_docked_is_declared_for_adoption_only() -> None:
    assert Phase.DOCKED in TRANSITIONS[Phase.IDLE]
    assert Phase.UNDOCK not in TRANSITIONS[Phase.IDLE]


@pytest.mark.parametrize("vehicle", [DIFF_DRIVE, ACKERMANN])
def test_adopted_vehicle_undocks_to_staging(vehicle: str) -> None:
    """Adopted in IDLE (contact, pose 1 mm / 0.1 deg off), then undock() reaches staging."""
    m = DockingMission(MissionParams(vehicle=vehicle))
    res = m.adopt_docked(Pose2D(-0.001, 0.0005, math.radians(0.1)), contact_docked=True)
    assert res.accepted and m.phase == Phase.DOCKED, res.reason
    w = World(m, Pose2D(-0.001, 0.0005, math.radians(0.1)))
    out = w.step()
    assert out.phase == Phase.DOCKED and out.docked and out.twist.v_mps == 0.0
    assert out.events == ("IDLE->DOCKED: adopted: dock contact, estimate within the docked "
                          "tolerance",)
    assert m.undock().accepted and m.phase == Phase.UNDOCK
    out = w.run_until(phase_is(Phase.IDLE, Phase.ABORTED), 40.0)
    assert out.phase == Phase.IDLE and "undocked: staging reached" in w.events[-1], w.events
    assert math.hypot(w.pose.x_m - STAGING.x_m, w.pose.y_m - STAGING.y_m) <= 0.03
    assert max(o.twist.v_mps for o in w.outputs if o.phase == Phase.UNDOCK) <= 1e-9


@pytest.mark.parametrize(("pose", "contact", "missing", "expect"), [
    (DOCKED, True, "status", "streams missing: status"),
    (DOCKED, False, "", "no dock contact"),
    (None, True, "", "no measured pose"),
    (Pose2D(-0.006, 0.0, 0.0), True, "", "-6.0 mm"),
    (Pose2D(0.003, -0.003, 0.0), True, "", "-3.0 mm"),  # 4.2 mm from the docked pose
    (Pose2D(0.0, 0.0, math.radians(1.5)), True, "", "+1.50 deg"),
])
def test_adoption_is_refused_with_the_reason(pose: Pose2D | None, contact: bool, missing: str,
                                             expect: str) -> None:
    m = DockingMission()
    res = m.adopt_docked(pose, contact_docked=contact, missing=missing)
    assert not res.accepted and m.phase == Phase.IDLE
    assert res.reason.startswith("adopt refused: ") and expect in res.reason, res.reason
    if pose is not None and ("mm" in expect or "deg" in expect):
        assert "outside the docked tolerance (4 mm, 0.4 deg)" in res.reason
    assert m.undock().reason == "undock refused: not docked (phase IDLE)"


def test_adoption_only_from_idle_and_a_noop_when_docked() -> None:
    m = DockingMission()
    m.dock()
    res = m.adopt_docked(DOCKED, contact_docked=True)
    assert not res.accepted and "not idle (phase NAVIGATE)" in res.reason
    m.cancel()
    assert m.adopt_docked(DOCKED, contact_docked=True).accepted
    res = m.adopt_docked(DOCKED, contact_docked=True)
    assert res.accepted and "no-op" in res.reason and m.phase == Phase.DOCKED
