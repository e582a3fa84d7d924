"""Telemetry streams of the emulated Rover: per-message intervals, stream groups, the 25 Hz cap.

As ArduPilot Rover does it (the subset this emulator sends):

- HEARTBEAT at 1 Hz from boot; every other stream is off until a ground station asks
  (MAV_CMD_SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM).
- MAV_CMD_SET_MESSAGE_INTERVAL (param1 message id, param2 interval [us]: -1 off, 0 the
  default): accepted up to MAX_RATE_HZ (25 Hz), DENIED above; a message this vehicle does
  not send gets UNSUPPORTED, and so does WHEEL_DISTANCE, which comes only with a stream
  group request.
- REQUEST_DATA_STREAM (stream id, rate [Hz], start/stop): every message of the group (all
  groups for MAV_DATA_STREAM_ALL) gets interval 1/rate (off for stop or rate 0), rate capped
  at 25 Hz; this resets any per-message interval set before for those messages.

Groups (ArduPilot's SRx_ groups, reduced to what is emulated): RAW_SENSORS: RAW_IMU,
SCALED_IMU; EXTENDED_STATUS: SYS_STATUS; POSITION: LOCAL_POSITION_NED; EXTRA1: ATTITUDE;
EXTRA2: VFR_HUD; EXTRA3: BATTERY_STATUS, WHEEL_DISTANCE (when the vehicle has encoders).

Due times are kept in integer microseconds on the autopilot's substep grid: a stream with
interval P sends at the first grid time >= its due time, then due += P; a stream just set
sends at the next grid time and is timed from there (as is one a whole interval behind).
"""

from __future__ import annotations

MAX_RATE_HZ = 25.0
"""Highest message rate SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM grant [Hz]."""
MIN_INTERVAL_US = round(1e6 / MAX_RATE_HZ)

MESSAGE_IDS: dict[str, int] = {
    "HEARTBEAT": 0,
    "SYS_STATUS": 1,
    "RAW_IMU": 27,
    "ATTITUDE": 30,
    "LOCAL_POSITION_NED": 32,
    "VFR_HUD": 74,
    "BATTERY_STATUS": 147,
    "SCALED_IMU": 26,
    "WHEEL_DISTANCE": 9000,
}
"""Streamed messages and their MAVLink ids (send order within a grid time: this order)."""

STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    1: ("RAW_IMU", "SCALED_IMU"),           # MAV_DATA_STREAM_RAW_SENSORS
    2: ("SYS_STATUS",),                     # MAV_DATA_STREAM_EXTENDED_STATUS
    6: ("LOCAL_POSITION_NED",),             # MAV_DATA_STREAM_POSITION
    10: ("ATTITUDE",),                      # MAV_DATA_STREAM_EXTRA1
    11: ("VFR_HUD",),                       # MAV_DATA_STREAM_EXTRA2
    12: ("BATTERY_STATUS", "WHEEL_DISTANCE"),  # MAV_DATA_STREAM_EXTRA3
}
"""REQUEST_DATA_STREAM stream id -> messages (0 = MAV_DATA_STREAM_ALL: every group)."""

GROUP_ONLY = frozenset({"WHEEL_DISTANCE"})
"""Messages SET_MESSAGE_INTERVAL cannot turn on (only a stream group request does)."""

DEFAULT_INTERVAL_US: dict[str, int | None] = {name: None for name in MESSAGE_IDS}
DEFAULT_INTERVAL_US["HEARTBEAT"] = 1_000_000

_RESULT_ACCEPTED, _RESULT_DENIED, _RESULT_UNSUPPORTED = 0, 2, 3


class StreamScheduler:
    """Interval [us] (None = off) and next due time of every streamed message."""

    def __init__(self, wheel_encoders: bool = True) -> None:
        self._names = tuple(n for n in MESSAGE_IDS if wheel_encoders or n != "WHEEL_DISTANCE")
        self._by_id = {MESSAGE_IDS[n]: n for n in self._names}
        self.interval_us: dict[str, int | None] = {n: DEFAULT_INTERVAL_US[n] for n in self._names}
        self._due_us: dict[str, int] = {n: 0 for n in self._names}
        self.next_us = 0
        """Earliest due time of any active stream [us] (no stream due before it)."""

    def _set(self, name: str, interval_us: int | None, now_us: int) -> None:
        """New interval: the stream sends at the next grid time and is timed from there."""
        self.interval_us[name] = interval_us
        self._due_us[name] = -1
        self.next_us = min(self.next_us, now_us)

    def set_message_interval(self, msg_id: int, interval_us: float, now_us: int) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: returns the MAV_RESULT."""
        name = self._by_id.get(int(msg_id))
        if name is None or name in GROUP_ONLY:
            return _RESULT_UNSUPPORTED
        if interval_us == -1:
            self._set(name, None, now_us)
            return _RESULT_ACCEPTED
        if interval_us == 0:
            self._set(name, DEFAULT_INTERVAL_US[name], now_us)
            return _RESULT_ACCEPTED
        if not interval_us > 0:
            return _RESULT_DENIED
        if interval_us < MIN_INTERVAL_US:
            return _RESULT_DENIED
        self._set(name, round(interval_us), now_us)
        return _RESULT_ACCEPTED

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, now_us: int) -> bool:
        """REQUEST_DATA_STREAM: set a group's rate (capped at 25 Hz); False for an unknown id."""
        if stream_id == 0:
            names = [n for g in STREAM_GROUPS.values() for n in g]
        elif stream_id in STREAM_GROUPS:
            names = list(STREAM_GROUPS[stream_id])
        else:
            return False
        interval = None
        if start and rate_hz > 0:
            interval = max(round(1e6 / rate_hz), MIN_INTERVAL_US)
        for name in names:
            if name in self.interval_us:
                self._set(name, interval, now_us)
        return True

    def due(self, t_us: int) -> list[str]:
        """Messages due at grid time t_us [us] (their next due time advanced)."""
        out: list[str] = []
        if t_us < self.next_us:
            return out
        nxt = None
        for name in self._names:
            interval = self.interval_us[name]
            if interval is None:
                continue
            d = self._due_us[name]
            if t_us >= d:
                out.append(name)
                d += interval
                if d <= t_us:  # a new stream (due -1) or one a whole interval behind
                    d = t_us + interval
                self._due_us[name] = d
            if nxt is None or d < nxt:
                nxt = d
        self.next_us = nxt if nxt is not None else 1 << 62
        return out

    def rate_hz(self, name: str) -> float:
        """Current rate of a message [Hz] (0 when off)."""
        interval = self.interval_us.get(name)
        return 0.0 if interval is None else 1e6 / interval
