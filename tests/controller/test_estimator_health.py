"""StreamClock's staleness: the shortcut before the earliest deadline equals the exact test."""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from controller.estimator_health import StreamClock
from controller.estimator_params import EstimatorParams


def _exact(clock: StreamClock, p: EstimatorParams, t_s: float) -> tuple[str, ...]:
    """The staleness by its definition: every watched stream older than its max age."""
    watched = [*clock.required, *(s for s in StreamClock.OPTIONAL
                                   if s not in clock.required and clock.last(s) > -math.inf)]
    return tuple(s for s in watched if t_s - clock.last(s) > p.max_age_s(s))


def _required_seen_at_1s() -> tuple[StreamClock, EstimatorParams]:
    """A clock of default parameters whose required streams were last seen at 1.0 s."""
    p = EstimatorParams()
    clock = StreamClock(p)
    for s in ("odometry", "imu", "dock_pose"):
        clock.seen(s, 1.0)
    return clock, p


def test_a_stream_goes_stale_just_after_its_deadline_while_the_shortcut_holds() -> None:
    clock, p = _required_seen_at_1s()
    assert clock.stale(1.0) == ()
    assert clock.stale(1.0 + 0.999 * p.max_age_odometry_s) == ()  # answered by the shortcut
    clock.seen("dock_pose", 1.05)  # a newer sample moves a deadline later: the shortcut stays
    assert clock.stale(1.0 + 1.001 * p.max_age_odometry_s) == ("odometry", "imu")
    clock.seen("odometry", 1.2)
    clock.seen("imu", 1.2)
    assert clock.stale(1.25) == ()


def test_an_optional_stream_seen_joins_the_watched_set_at_once() -> None:
    clock, p = _required_seen_at_1s()
    assert clock.stale(1.01) == ()
    clock.seen("local_pose", 1.01)
    late = 1.01 + 1.001 * p.max_age_s("local_pose")
    assert "local_pose" in clock.stale(late)
    assert clock.stale(late) == _exact(clock, p, late)


@settings(max_examples=60, deadline=None)
@given(events=st.lists(st.tuples(st.sampled_from(["odometry", "imu", "dock_pose", "local_pose"]),
                                 st.floats(0.0, 0.3)), max_size=30),
       probes=st.lists(st.floats(0.0, 2.0), min_size=1, max_size=10))
def test_stale_equals_the_exact_test_at_any_time(events: list[tuple[str, float]],
                                                  probes: list[float]) -> None:
    """Receive times increasing in steps, probes in increasing order between them."""
    p = EstimatorParams()
    clock = StreamClock(p)
    t = 0.0
    for (stream, step), probe in zip(events, itertools.cycle(probes), strict=False):
        t += step
        clock.seen(stream, t)
        for t_probe in (t, t + probe * 0.5, t + probe):
            assert clock.stale(t_probe) == _exact(clock, p, t_probe)
