"""Typed layer over bridge.wire: controller.types values <-> DBC signals (no bus import).

Controller -> vehicle: DiffDriveCommand (DD_CMD), AckermannCommand (ACK_CMD), ControllerHeartbeat
(CTRL_HB). Vehicle -> controller: WheelOdometry (ODOM), ImuSample (IMU), DockPoseSample
(DOCK_POSE), SteeringFeedback (STEER_FB), VehicleStatus (VEH_STATUS). Every type encodes and
decodes both ways (the vehicle-side direction is for tests and tools). `Codec.encode(obj,
counter)` -> (arb_id, data), the pair a can.Message takes; out-of-range or non-finite fields
raise ValueError naming the field, the signal, the value and the allowed range. Measurements
decode with the receive time t_s [s] on the controller's Clock; ODOM's wrapped VehicleTime is
unwrapped by VehicleTimeUnwrapper (the link keeps one).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, MutableSequence, Sequence
from operator import itemgetter
from typing import Any

from bridge.e2e import CRC_POLY, E2EStatus
from bridge.wire import VEHICLE_NODE, VEHICLE_TIME_PERIOD_S, ErrorFlag, Wire, wrap_vehicle_time_s
from controller.types import (
    AckermannCommand,
    ControllerHeartbeat,
    DiffDriveCommand,
    DockPoseSample,
    DriveMode,
    ImuSample,
    Phase,
    Pose2D,
    SteeringFeedback,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

_E2E_OK = E2EStatus.OK
_E2E_OK_SOME_LOST = E2EStatus.OK_SOME_LOST

SPEED_LIMIT_MPS = 10.0
"""|speed setpoint| allowed in ACK_CMD with LongType SPEED [m/s] (DBC Longitudinal is wider: N)."""

STREAM_OF_MESSAGE: dict[str, str] = {
    "ODOM": "odometry",
    "IMU": "imu",
    "DOCK_POSE": "dock_pose",
    "STEER_FB": "steering",
    "VEH_STATUS": "status",
}
"""Measurement stream (controller.types.STREAMS) fed by each vehicle -> controller message."""

MESSAGE_OF_TYPE: dict[type, str] = {
    DiffDriveCommand: "DD_CMD",
    AckermannCommand: "ACK_CMD",
    ControllerHeartbeat: "CTRL_HB",
    WheelOdometry: "ODOM",
    ImuSample: "IMU",
    DockPoseSample: "DOCK_POSE",
    SteeringFeedback: "STEER_FB",
    VehicleStatus: "VEH_STATUS",
}
"""DBC message carrying each typed value."""

# (message, signal) -> field of the typed value, for error messages
_FIELD_OF_SIGNAL: dict[str, dict[str, str]] = {
    "DD_CMD": {"Mode": "mode", "LeftSpeed": "left_mps", "RightSpeed": "right_mps"},
    "ACK_CMD": {"Mode": "mode", "LongType": "is_speed", "Longitudinal": "longitudinal",
                "SteerAngle": "steer_rad"},
    "CTRL_HB": {"Phase": "phase", "FaultCode": "fault_code", "ClearWatchdog": "clear_watchdog"},
    "ODOM": {"VehicleTime": "t_vehicle_s", "LeftTicks": "left_ticks",
             "RightTicks": "right_ticks"},
    "IMU": {"YawRate": "yaw_rate_radps", "AccelX": "accel_x_mps2", "AccelY": "accel_y_mps2"},
    "DOCK_POSE": {"X": "pose_dock.x_m", "Y": "pose_dock.y_m", "Yaw": "pose_dock.yaw_rad",
                  "Quality": "quality", "Valid": "valid", "Latency": "latency_s"},
    "STEER_FB": {"SteerAngle": "steer_rad"},
    "VEH_STATUS": {"State": "state", "DockContact": "dock_contact", "Charging": "charging",
                   "BatteryVoltage": "battery_v", "ErrorFlags": "error_flags"},
}


class VehicleTimeUnwrapper:
    """Unwraps ODOM VehicleTime (modulo 104.8576 s) into a non-decreasing vehicle time [s].

    Forward steps of less than half a period are taken as they come (gaps up to ~52 s); a
    backward step (vehicle clock reset, or an out-of-order frame) holds the time (delta 0),
    is counted in `backsteps`, and unwrapping continues from the new raw value.
    """

    def __init__(self, period_s: float = VEHICLE_TIME_PERIOD_S) -> None:
        """Start with no sample; `period_s` is the wrap period of the raw field [s]."""
        if not period_s > 0:
            raise ValueError(f"period_s = {period_s!r}: expected > 0 s")
        self.period_s = period_s
        self._half_period_s = 0.5 * period_s  # a larger forward step is a backward one
        self.backsteps = 0
        """Backward steps seen (held at delta 0)."""
        self._last_raw: float | None = None
        self._t: float | None = None

    def reset(self) -> None:
        """Forget the last raw value: the next sample holds the time, then unwrapping goes on."""
        self._last_raw = None

    def update(self, wrapped_s: float) -> float:
        """Feed one raw VehicleTime [s]; return the unwrapped vehicle time [s]."""
        if self._t is None:
            self._t = float(wrapped_s)  # first sample ever: the time base is the raw value
        elif self._last_raw is not None:
            delta = (wrapped_s - self._last_raw) % self.period_s
            if delta > self._half_period_s:
                self.backsteps += 1
            else:
                self._t += delta
        self._last_raw = wrapped_s
        return self._t


def _finite(value: float, what: str, allowed: str) -> float:
    try:
        fv = float(value)
    except (TypeError, ValueError):
        fv = math.nan
    if isinstance(value, str | bytes) or not math.isfinite(fv):
        raise ValueError(f"{what} = {value!r}: expected a finite number in {allowed}")
    return fv


class Codec:
    """controller.types <-> (arb_id, data) through a Wire (default: the packaged DBC).

    Hot path: encode() packs a typed value with the message's packer (bridge.fastpack) straight
    from its fields, and decode_values() builds a typed value from the unpacker's tuple;
    both fall back to the checked dict path for anything unusual, with the same results.
    """

    def __init__(self, wire: Wire | None = None, poly: int = CRC_POLY) -> None:
        """Use `wire` (or a Wire on the packaged DBC); `poly` = CRC-8 polynomial of encode()."""
        self.wire = wire if wire is not None else Wire()
        self.poly = poly
        # fast encode per type: (arb_id, typed value -> values tuple | None, packer)
        self._encoders: dict[type, tuple[int, Callable[[Any], Any], Any]] = {}
        self._value_getters: dict[str, Callable[[Sequence[Any]], Sequence[Any]]] = {}
        for typ, name in MESSAGE_OF_TYPE.items():
            if name in _ENC_ORDER and name in self.wire.messages:
                pack = self.wire.packer(name, _ENC_ORDER[name], poly)
                if pack is not None:
                    self._encoders[typ] = (self.wire.message(name).arb_id, _VALUES_OF[name],
                                           pack)
        for name, fields in _DEC_FIELDS.items():
            if name in self.wire.messages:
                index = {s.name: i for i, s in enumerate(self.wire.message(name).signals)}
                self._value_getters[name] = _getter(tuple(index[f] for f in fields))

    # ------------------------------------------------------------------ typed -> signals
    @staticmethod
    def message_name(obj: object) -> str:
        """DBC message name carrying `obj`; ValueError for an unsupported type."""
        try:
            return MESSAGE_OF_TYPE[type(obj)]
        except KeyError:
            raise ValueError(f"value of type {type(obj).__name__}: expected one of "
                             f"{sorted(t.__name__ for t in MESSAGE_OF_TYPE)}") from None

    def to_signals(self, obj: object) -> tuple[str, dict[str, Any]]:
        """(message name, signals) for a typed value, validated against the DBC ranges."""
        name = self.message_name(obj)
        signals = _SIGNALS_OF[name](obj)
        try:
            self.wire.check_signals(name, signals)
        except ValueError as exc:
            raise self._field_error(obj, name, exc) from None
        return name, signals

    def encode(self, obj: object, counter: int) -> tuple[int, bytes]:
        """Encode a typed value with alive `counter` (0..15) -> (arb_id, 8 bytes)."""
        try:
            arb_id, values_of, pack = self._encoders[type(obj)]
        except KeyError:  # no packer for this type (or not a codec type: the checked error)
            return self.encode_checked(obj, counter)
        values = values_of(obj)
        if values is not None:
            data = pack(counter, values)
            if data is not None:
                return arb_id, data
        return self.encode_checked(obj, counter)

    def encode_checked(self, obj: object, counter: int) -> tuple[int, bytes]:
        """Codec.encode through the signal dict, the full checks and cantools (no fast path)."""
        name = self.message_name(obj)
        signals = _SIGNALS_OF[name](obj)
        try:
            return self.wire.encode_checked(name, signals, counter, self.poly)
        except ValueError as exc:
            raise self._field_error(obj, name, exc) from None

    @staticmethod
    def _field_error(obj: object, name: str, exc: ValueError) -> ValueError:
        text = str(exc)
        for sig, fld in _FIELD_OF_SIGNAL[name].items():
            if text.startswith(f"{name}.{sig} "):
                return ValueError(f"{type(obj).__name__}.{fld}: {text}")
        return ValueError(f"{type(obj).__name__}: {text}")

    # ------------------------------------------------------------------ signals -> typed
    def decode(self, name: str, signals: Mapping[str, float], t_s: float = 0.0,
               t_vehicle_s: float | None = None) -> Any:
        """Typed value of decoded `signals` of message `name`; t_s = receive time [s].

        For ODOM, t_vehicle_s replaces the wrapped VehicleTime (pass the unwrapped time).
        """
        try:
            fn = _DECODERS[name]
        except KeyError:
            raise ValueError(f"message = {name!r}: expected one of {sorted(_DECODERS)}") \
                from None
        return fn(t_s, *_with_vehicle_time(name, [signals[f] for f in _DEC_FIELDS[name]],
                                           t_vehicle_s))

    def decode_values(self, name: str, values: Sequence[Any], t_s: float = 0.0,
                      t_vehicle_s: float | None = None) -> Any:
        """Typed value from `values`, every signal of `name` in DBC order (Wire.unpacker).

        Same result as decode(name, dict(zip(signal names, values)), t_s, t_vehicle_s).
        """
        try:
            get = self._value_getters[name]
        except KeyError:
            raise ValueError(f"message = {name!r}: expected one of {sorted(_DECODERS)}") \
                from None
        return _DECODERS[name](t_s, *_with_vehicle_time(name, list(get(values)), t_vehicle_s))

    def decode_frame(self, arb_id: int, data: bytes | bytearray, t_s: float = 0.0) -> Any:
        """Decode one frame without E2E check into its typed value (tests and tools)."""
        name, signals = self.wire.decode(arb_id, data)
        return self.decode(name, signals, t_s)


class FrameDecoder:
    """Vehicle -> controller frames in, typed values out: E2E check, unpack, build, bucket.

    The receive path of a link, laid out once per CAN ID: `deliver(arb_id, data, t_s,
    buckets)` appends the typed value of an ACCEPTED frame of a measurement message to
    buckets[stream index in `streams`] and keeps `last_t`; anything else (E2E failure,
    unknown ID, a message that is no measurement) is only counted by the E2E receiver.
    ODOM's VehicleTime is unwrapped by `unwrap`; `e2e` keeps the per-status counts.
    """

    def __init__(self, codec: Codec, streams: Sequence[str], sender: str = VEHICLE_NODE,
                 poly: int = CRC_POLY) -> None:
        """Accept the frames DBC node `sender` sends; `streams` orders the stream indices."""
        wire = codec.wire
        self.receiver = wire.receiver(sender, poly=poly)
        self.e2e = self.receiver.e2e
        self._check = self.e2e.check
        self.unwrap = VehicleTimeUnwrapper()
        self.last_t = [-math.inf] * len(streams)
        """Receive time [s] of the newest accepted frame per stream (-inf: none yet)."""
        index = {s: i for i, s in enumerate(streams)}
        # CAN ID -> (stream index, unpacker of the builder's fields, build(t_s, *fields))
        self._routes: dict[int, tuple[int, Any, Callable[..., Any]]] = {}
        for arb_id in self.e2e.known_ids:
            spec = wire.message_by_id(arb_id)
            stream = STREAM_OF_MESSAGE.get(spec.name)
            if stream is None:  # an accepted frame that is no measurement
                continue
            fields = _DEC_FIELDS[spec.name]
            build = _DECODERS[spec.name]
            if spec.name == "ODOM":
                build = self._odometry
            elif spec.name in _SAMPLE_OF_FLOATS and wire.decodes_floats(spec.name, fields):
                build = _SAMPLE_OF_FLOATS[spec.name]  # the fields need no float() (proved)
            self._routes[arb_id] = (index[stream], wire.unpacker(spec.name, fields), build)

    def deliver(self, arb_id: int, data: bytes | bytearray, t_s: float,
                buckets: Sequence[MutableSequence[Any]]) -> None:
        """E2E-check one frame received at t_s [s]; if accepted, append its typed value to
        its stream's bucket and note t_s in last_t."""
        status = self._check(arb_id, data, t_s)
        if status is not _E2E_OK and status is not _E2E_OK_SOME_LOST:
            return
        try:
            k, unpack, build = self._routes[arb_id]
        except KeyError:  # an accepted frame that is no measurement
            return
        buckets[k].append(build(t_s, *unpack(data)))
        if t_s > self.last_t[k]:
            self.last_t[k] = t_s

    def _odometry(self, t_s: float, vt: float, left: int, right: int) -> WheelOdometry:
        """WheelOdometry of an ODOM frame's fields, its VehicleTime unwrapped by `unwrap`."""
        return WheelOdometry(t_s, self.unwrap.update(vt), int(left), int(right))


def _getter(keys: tuple[Any, ...]) -> Callable[[Any], tuple[Any, ...]]:
    """itemgetter that always returns a tuple (also for a single key)."""
    if len(keys) == 1:
        k = keys[0]
        return lambda x: (x[k],)
    return itemgetter(*keys)


# ---------------------------------------------------------------------- per-message mappings
def _sig_dd(c: DiffDriveCommand) -> dict[str, Any]:
    return {"Mode": int(c.mode), "LeftSpeed": c.left_mps, "RightSpeed": c.right_mps}


_SPEED_ALLOWED = f"[{-SPEED_LIMIT_MPS:g}, {SPEED_LIMIT_MPS:g}] m/s"
"""Allowed range of an ACK_CMD speed setpoint, as error messages print it (built once)."""


def _sig_ack(c: AckermannCommand) -> dict[str, Any]:
    if c.is_speed:
        v = _finite(c.longitudinal, "AckermannCommand.longitudinal (speed)", _SPEED_ALLOWED)
        if abs(v) > SPEED_LIMIT_MPS:
            raise ValueError(f"AckermannCommand.longitudinal = {c.longitudinal!r} m/s "
                             f"(is_speed=True) is outside the allowed range {_SPEED_ALLOWED}")
    return {"Mode": int(c.mode), "LongType": 0 if c.is_speed else 1,
            "Longitudinal": c.longitudinal, "SteerAngle": c.steer_rad}


def _sig_hb(h: ControllerHeartbeat) -> dict[str, Any]:
    return {"Phase": int(h.phase), "FaultCode": h.fault_code,
            "ClearWatchdog": 1 if h.clear_watchdog else 0}


def _sig_odom(o: WheelOdometry) -> dict[str, Any]:
    tv = _finite(o.t_vehicle_s, "WheelOdometry.t_vehicle_s", "[0, inf) s")
    if tv < 0:
        raise ValueError(f"WheelOdometry.t_vehicle_s = {tv!r}: expected a time >= 0 s")
    return {"VehicleTime": wrap_vehicle_time_s(tv), "LeftTicks": o.left_ticks,
            "RightTicks": o.right_ticks}


def _sig_imu(m: ImuSample) -> dict[str, Any]:
    return {"YawRate": m.yaw_rate_radps, "AccelX": m.accel_x_mps2, "AccelY": m.accel_y_mps2}


def _sig_dock(d: DockPoseSample) -> dict[str, Any]:
    return {"X": d.pose_dock.x_m, "Y": d.pose_dock.y_m, "Yaw": d.pose_dock.yaw_rad,
            "Quality": d.quality, "Valid": 1 if d.valid else 0, "Latency": d.latency_s}


def _sig_steer(s: SteeringFeedback) -> dict[str, Any]:
    return {"SteerAngle": s.steer_rad}


def _sig_status(s: VehicleStatus) -> dict[str, Any]:
    return {"State": int(s.state), "DockContact": 1 if s.dock_contact else 0,
            "Charging": 1 if s.charging else 0, "BatteryVoltage": s.battery_v,
            "ErrorFlags": s.error_flags}


_SIGNALS_OF = {
    "DD_CMD": _sig_dd, "ACK_CMD": _sig_ack, "CTRL_HB": _sig_hb, "ODOM": _sig_odom,
    "IMU": _sig_imu, "DOCK_POSE": _sig_dock, "STEER_FB": _sig_steer, "VEH_STATUS": _sig_status,
}

# Fast encode: the same values as _SIGNALS_OF, as a tuple in _ENC_ORDER; None sends the value
# down the checked path (which raises the precise error or handles the unusual case).
_ENC_ORDER: dict[str, tuple[str, ...]] = {
    "DD_CMD": ("Mode", "LeftSpeed", "RightSpeed"),
    "ACK_CMD": ("Mode", "LongType", "Longitudinal", "SteerAngle"),
    "CTRL_HB": ("Phase", "FaultCode", "ClearWatchdog"),
    "IMU": ("YawRate", "AccelX", "AccelY"),
    "DOCK_POSE": ("X", "Y", "Yaw", "Quality", "Valid", "Latency"),
    "STEER_FB": ("SteerAngle",),
    "VEH_STATUS": ("State", "DockContact", "Charging", "BatteryVoltage", "ErrorFlags"),
}  # ODOM (vehicle time wrapping) always takes the checked path


def _val_ack(c: AckermannCommand) -> tuple[Any, ...] | None:
    if c.is_speed:
        v = c.longitudinal
        if v.__class__ is not float or not -SPEED_LIMIT_MPS <= v <= SPEED_LIMIT_MPS:
            return None
        return int(c.mode), 0, v, c.steer_rad
    return int(c.mode), 1, c.longitudinal, c.steer_rad


def _val_dock(d: DockPoseSample) -> tuple[Any, ...]:
    p = d.pose_dock
    return p.x_m, p.y_m, p.yaw_rad, d.quality, 1 if d.valid else 0, d.latency_s


def _val_status(s: VehicleStatus) -> tuple[Any, ...]:
    return (int(s.state), 1 if s.dock_contact else 0, 1 if s.charging else 0, s.battery_v,
            s.error_flags)


_VALUES_OF: dict[str, Callable[[Any], tuple[Any, ...] | None]] = {
    "DD_CMD": lambda c: (int(c.mode), c.left_mps, c.right_mps),
    "ACK_CMD": _val_ack,
    "CTRL_HB": lambda h: (int(h.phase), h.fault_code, 1 if h.clear_watchdog else 0),
    "IMU": lambda m: (m.yaw_rate_radps, m.accel_x_mps2, m.accel_y_mps2),
    "DOCK_POSE": _val_dock,
    "STEER_FB": lambda s: (s.steer_rad,),
    "VEH_STATUS": _val_status,
}


def _enum(cls: type, value: float, where: str) -> Any:
    try:
        return cls(int(value))
    except ValueError:
        raise ValueError(f"{where} = {value!r}: expected one of "
                         f"{[(int(m), m.name) for m in cls]}") from None


# Decoders take the receive time t_s [s] and then the signal values in _DEC_FIELDS order
# (ODOM's VehicleTime: the wrapped field, or the unwrapped vehicle time in its place).
_DEC_FIELDS: dict[str, tuple[str, ...]] = {
    "DD_CMD": ("Mode", "LeftSpeed", "RightSpeed"),
    "ACK_CMD": ("Mode", "Longitudinal", "SteerAngle", "LongType"),
    "CTRL_HB": ("Phase", "FaultCode", "ClearWatchdog"),
    "ODOM": ("VehicleTime", "LeftTicks", "RightTicks"),
    "IMU": ("YawRate", "AccelX", "AccelY"),
    "DOCK_POSE": ("Latency", "X", "Y", "Yaw", "Quality", "Valid"),
    "STEER_FB": ("SteerAngle",),
    "VEH_STATUS": ("State", "DockContact", "Charging", "BatteryVoltage", "ErrorFlags"),
}

_DRIVE_MODES = {int(m): m for m in DriveMode}
_VEHICLE_STATES = {int(m): m for m in VehicleState}
_LOW_BATTERY = int(ErrorFlag.LOW_BATTERY)
"""The flag as a plain int: int & int, no IntFlag operator per status frame."""


def _with_vehicle_time(name: str, fields: list[Any], t_vehicle_s: float | None) -> list[Any]:
    """`fields` of message `name` (_DEC_FIELDS order), with ODOM's VehicleTime replaced by
    t_vehicle_s if given."""
    if t_vehicle_s is not None and name == "ODOM":
        fields[0] = t_vehicle_s
    return fields


def _member(table: dict[int, Any], cls: type, value: Any, where: str) -> Any:
    m = table.get(value)
    return m if m is not None else _enum(cls, value, where)


def _dec_dd(t_s: float, mode: int, left: float, right: float) -> DiffDriveCommand:
    return DiffDriveCommand(_member(_DRIVE_MODES, DriveMode, mode, "DD_CMD.Mode"),
                            float(left), float(right))


def _dec_ack(t_s: float, mode: int, lon: float, steer: float,
             long_type: int) -> AckermannCommand:
    return AckermannCommand(_member(_DRIVE_MODES, DriveMode, mode, "ACK_CMD.Mode"),
                            float(lon), float(steer), is_speed=int(long_type) == 0)


def _dec_hb(t_s: float, phase: int, fault: int, clear: int) -> ControllerHeartbeat:
    return ControllerHeartbeat(_enum(Phase, phase, "CTRL_HB.Phase"), int(fault), bool(clear))


def _dec_odom(t_s: float, vt: float, left: int, right: int) -> WheelOdometry:
    return WheelOdometry(t_s, float(vt), int(left), int(right))


def _dec_imu(t_s: float, yaw_rate: float, ax: float, ay: float) -> ImuSample:
    return ImuSample(t_s, float(yaw_rate), float(ax), float(ay))


def _dec_dock(t_s: float, latency: float, x: float, y: float, yaw: float, quality: int,
              valid: int) -> DockPoseSample:
    return DockPoseSample(t_s, float(latency), Pose2D(float(x), float(y), float(yaw)),
                          int(quality), bool(valid))


def _dec_steer(t_s: float, steer: float) -> SteeringFeedback:
    return SteeringFeedback(t_s, float(steer))


def _dec_status(t_s: float, state: int, contact: int, charging: int, battery: float,
                flags: int) -> VehicleStatus:
    st = _member(_VEHICLE_STATES, VehicleState, state, "VEH_STATUS.State")
    flags = int(flags)
    return VehicleStatus(t_s, st, bool(contact), bool(charging), float(battery), flags,
                         bool(flags & _LOW_BATTERY))


_DECODERS: dict[str, Callable[..., Any]] = {
    "DD_CMD": _dec_dd, "ACK_CMD": _dec_ack, "CTRL_HB": _dec_hb, "ODOM": _dec_odom,
    "IMU": _dec_imu, "DOCK_POSE": _dec_dock, "STEER_FB": _dec_steer, "VEH_STATUS": _dec_status,
}

_SAMPLE_OF_FLOATS: dict[str, Callable[..., Any]] = {
    "IMU": ImuSample,
    "STEER_FB": SteeringFeedback,
}
"""Messages whose typed value is (t_s, *the _DEC_FIELDS values as floats): when the DBC
proves every field decodes to a float, FrameDecoder builds the value with the class itself
(the decoder's float() calls would change nothing)."""
