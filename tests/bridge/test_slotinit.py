"""bridge.slotinit: slot-built seam objects equal the dataclass constructor's, defaults filled."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.slotinit import slot_constructor
from controller.types import (
    DockPoseSample,
    ImuSample,
    LinkHealth,
    Measurements,
    Pose2D,
    SteeringFeedback,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

_f = st.floats(allow_nan=False, width=64)


@settings(max_examples=30, deadline=None)
@given(t=_f, a=_f, b=_f, c=_f, i=st.integers(0, 65535), j=st.integers(0, 65535),
       flag=st.booleans())
def test_slot_built_seam_objects_equal_the_constructor(t: float, a: float, b: float, c: float,
                                                       i: int, j: int, flag: bool) -> None:
    """Every seam type the link builds: equal, same type, same hash (if any), frozen."""
    cases = [
        (WheelOdometry, (t, a, i, j)),
        (ImuSample, (t, a, b, c)),
        (Pose2D, (a, b, c)),
        (DockPoseSample, (t, a, Pose2D(a, b, c), i % 8, flag)),
        (SteeringFeedback, (t, a)),
        (VehicleStatus, (t, VehicleState.OK, flag, not flag, a, i % 256)),
        (LinkHealth, (flag, i, j, i + j, 3, "x")),
        (Measurements, (t, (), (), (), (), (), {"odometry": math.inf}, LinkHealth())),
    ]
    for cls, args in cases:
        made = slot_constructor(cls)(*args)
        ref = cls(*args)
        assert type(made) is cls
        assert made == ref
        if cls is not Measurements:  # ages_s is a dict: Measurements is not hashable
            assert hash(made) == hash(ref)
        assert dataclasses.astuple(made) == dataclasses.astuple(ref)
        with pytest.raises(dataclasses.FrozenInstanceError):
            made.__setattr__(dataclasses.fields(cls)[0].name, 1)  # type: ignore[misc]


def test_missing_fields_get_their_defaults_and_bad_n_is_refused() -> None:
    """Fields after the n given take their default / default_factory; n is range-checked."""
    assert slot_constructor(LinkHealth, 2)(False, 7) == LinkHealth(False, 7)
    m = slot_constructor(Measurements, 1)(1.5)
    assert m == Measurements(1.5) and m.ages_s == {} and m.health == LinkHealth()
    assert m.ages_s is not slot_constructor(Measurements, 1)(1.5).ages_s  # a fresh dict each
    with pytest.raises(ValueError, match="n = 9: expected 0..8"):
        slot_constructor(Measurements, 9)
    with pytest.raises(ValueError, match=r"WheelOdometry.left_ticks: no default"):
        slot_constructor(WheelOdometry, 2)


def test_classes_it_cannot_build_come_back_unchanged() -> None:
    """Not a slotted dataclass, or one with __post_init__: the class itself is returned."""

    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        x: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        x: int

        def __post_init__(self) -> None:
            if self.x < 0:
                raise ValueError("x")

    assert slot_constructor(NoSlots) is NoSlots
    assert slot_constructor(Checked) is Checked
    assert slot_constructor(int) is int
