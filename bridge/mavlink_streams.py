"""StreamKeeper: which telemetry streams to (re-)request from an autopilot, and when.

A stream is wanted at a rate [Hz]. It is asked for once the vehicle is found, and asked for
again whenever its messages stop arriving: no message for `quiet_periods` of its period (at
least `min_quiet_s`) since the later of its last message and its last request. The request
or its COMMAND_ACK may have been lost, the vehicle may have rebooted its telemetry port, or a
later stream-group request may have reset the interval. A stream that stays quiet after a
request waits twice as long before the next one (up to `max_wait_s`), so a vehicle that does
not have the message (no battery monitor, no wheel encoders) is not flooded; its first
message resets the wait. A request the vehicle refuses (MAV_RESULT DENIED / UNSUPPORTED /
FAILED) is not repeated.

Groups: ArduPilot sends WHEEL_DISTANCE only in the EXTRA3 stream group (REQUEST_DATA_STREAM),
and a group request resets the per-message intervals of every message of that group
(BATTERY_STATUS is in EXTRA3): `members_reset_by(name)` names the streams that must be asked
for again after a group request. The keeper only decides; the session sends.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mav

MAX_STREAM_HZ = 25.0
"""ArduPilot accepts SET_MESSAGE_INTERVAL up to 25 Hz for ATTITUDE / LOCAL_POSITION_NED."""
GROUP_STREAMS = {"WHEEL_DISTANCE": mav.MAV_DATA_STREAM_EXTRA3}
"""Messages only a stream-group request (REQUEST_DATA_STREAM) turns on, and their group."""
GROUP_MEMBERS = {mav.MAV_DATA_STREAM_EXTRA3: ("BATTERY_STATUS", "WHEEL_DISTANCE")}
"""Messages of ArduPilot Rover's stream groups that dockpilot asks for per message."""


class StreamRequest(NamedTuple):
    """One request to send: the message name, its rate [Hz], and its group (or None)."""

    name: str
    hz: float
    group: int | None


class StreamKeeper:
    """Per wanted stream: last message, last request, current wait; see the module docstring."""

    def __init__(self, streams_hz: tuple[tuple[str, float], ...], *, quiet_periods: float = 5.0,
                 min_quiet_s: float = 1.0, max_wait_s: float = 30.0) -> None:
        """streams_hz: (message name, rate [Hz]) pairs; rates are capped at 25 Hz."""
        self.hz = {name: min(hz, MAX_STREAM_HZ) for name, hz in streams_hz if hz > 0}
        self._base_wait = {n: max(quiet_periods / hz, min_quiet_s) for n, hz in self.hz.items()}
        self._wait = dict(self._base_wait)
        self._max_wait_s = max_wait_s
        self._seen = dict.fromkeys(self.hz, -math.inf)
        self._asked = dict.fromkeys(self.hz, -math.inf)
        self.refused: set[str] = set()
        self.requests = dict.fromkeys(self.hz, 0)
        """Requests made per stream (the first included)."""

    def seen(self, name: str, now: float) -> None:
        """A message of stream `name` arrived at now [s]."""
        if name in self._seen:
            self._seen[name] = now
            self._wait[name] = self._base_wait[name]

    def refuse(self, name: str) -> None:
        """The vehicle refused the request of `name`: never ask again."""
        self.refused.add(name)

    def due(self, now: float, busy: frozenset[str] = frozenset()) -> list[StreamRequest]:
        """The streams to ask for now [s] (group streams first); `busy`: requests in flight."""
        out: list[StreamRequest] = []
        for name, hz in self.hz.items():
            if name in self.refused or name in busy:
                continue
            since = max(self._seen[name], self._asked[name])
            if now - since < self._wait[name]:
                continue
            if self._asked[name] > self._seen[name] and self.requests[name]:
                self._wait[name] = min(2.0 * self._wait[name], self._max_wait_s)
            self._asked[name] = now
            self.requests[name] += 1
            out.append(StreamRequest(name, hz, GROUP_STREAMS.get(name)))
        out.sort(key=lambda r: r.group is None)
        return out

    def quiet(self, now: float) -> list[str]:
        """Streams with no message for longer than their base wait (for reports)."""
        return [n for n in self.hz if n not in self.refused
                and now - self._seen[n] > self._base_wait[n]]

    def asked_before(self, name: str, now: float) -> None:
        """Mark `name` as asked for at now [s] (a group request re-asks its members)."""
        if name in self._asked:
            self._asked[name] = now


def members_reset_by(group: int) -> tuple[str, ...]:
    """Messages whose per-message interval a request of stream group `group` resets."""
    return GROUP_MEMBERS.get(group, ())
