"""The dockpilot CAN wire: the DBC (bridge/dbc/dockpilot.dbc) loaded with cantools, E2E filled in.

`Wire.encode(name, signals, counter)` -> (arb_id, 8 bytes) with Counter and CRC filled in;
out-of-range, non-finite or missing values raise ValueError naming message, signal, value and
allowed range (never wrapped). `Wire.decode(arb_id, data)` -> (name, signals) raw (physical
values, no E2E check, choices as ints). `WireReceiver.receive(arb_id, data)` combines the E2E
check (bridge.e2e) and decode -> RxResult(status, name, signals or None). Cycle times come from
the DBC attribute GenMsgCycleTime. No controller import (firmware_sim uses this module).

Hot path: at start-up every message's bit layout is read once from the loaded cantools database
(bridge.fastpack), so encode/decode cost one shift/mask per signal instead of a cantools call;
values the packer declines (unusual types, anything out of range) go
through encode_checked, the range checks + cantools reference path, which accepts or raises
exactly as before. The CRC is CRC-8H2F by default (bridge.e2e); pass poly=e2e.CRC_POLY_J1850
to encode/receiver/sender at both ends for SAE J1850.

Bit layout (classic CAN, 11-bit IDs, DLC 8, Intel byte order; bit n = bit n % 8 of byte n // 8;
"s" = signed two's complement). Every frame: bits 0-7 CRC, bits 8-11 Counter (bridge.e2e).

  ID     name        cycle  dir        bits   signal         type  scale     range / unit
  0x100  DD_CMD      10 ms  ctrl->veh  12-13  Mode           u2    1         0 IDLE 1 DRIVE 2 ESTOP
                                       16-31  LeftSpeed      s16   0.001     -10..10 m/s
                                       32-47  RightSpeed     s16   0.001     -10..10 m/s
  0x101  ACK_CMD     10 ms  ctrl->veh  12-13  Mode           u2    1         0 IDLE 1 DRIVE 2 ESTOP
                                       14     LongType       u1    1         0 SPEED 1 THROTTLE
                                       16-39  Longitudinal   s24   0.001     -5000..5000 (m/s | N)
                                       40-55  SteerAngle     s16   0.0001    -1.5708..1.5708 rad
  0x110  CTRL_HB    100 ms  ctrl->veh  12-15  Phase          u4    1         0..15 (mission Phase)
                                       16-23  FaultCode      u8    1         0..255
                                       24     ClearWatchdog  u1    1         0/1
  0x200  ODOM        10 ms  veh->ctrl  12-31  VehicleTime    u20   0.0001    0..104.8575 s, wraps
                                       32-47  LeftTicks      u16   1         0..65535, wraps
                                       48-63  RightTicks     u16   1         0..65535, wraps
  0x210  IMU         10 ms  veh->ctrl  12-31  YawRate        s20   0.00001   -5..5 rad/s
                                       32-47  AccelX         s16   0.001     -32..32 m/s^2
                                       48-63  AccelY         s16   0.001     -32..32 m/s^2
  0x220  DOCK_POSE   67 ms  veh->ctrl  12-24  X              s13   0.001     -4.096..4.095 m
                                       25-37  Y              s13   0.001     -4.096..4.095 m
                                       38-51  Yaw            s14   0.0002    -1.6384..1.6382 rad
                                       52-54  Quality        u3    1         0..7
                                       55     Valid          u1    1         0/1
                                       56-63  Latency        u8    0.001     0..0.255 s
  0x230  STEER_FB    10 ms  veh->ctrl  16-31  SteerAngle     s16   0.0001    -1.5708..1.5708 rad
  0x300  VEH_STATUS 100 ms  veh->ctrl  12-13  State          u2    1         0 OK 1 WATCHDOG
                                                                             2 ESTOP 3 FAULT
                                       14     DockContact    u1    1         0/1
                                       15     Charging       u1    1         0/1
                                       16-31  BatteryVoltage u16   0.01      0..655.35 V
                                       32-39  ErrorFlags     u8    1         bits: see ErrorFlag

Unused bits are sent as 0. DOCK_POSE Yaw covers about +-93.9 deg, not +-pi (the 8 bytes are
full at 1 mm / 0.2 mrad); a dock sensor cannot see the fiducial from further round anyway and
must send Valid=0 outside that range. ACK_CMD Longitudinal is a speed [m/s] for LongType 0 (the
typed codec limits it to +-10 m/s) and a force [N] for LongType 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntFlag
from pathlib import Path
from typing import Any, NamedTuple

import cantools

from bridge import e2e
from bridge.e2e import ACCEPTED, E2EReceiver, E2ESender, E2EStatus
from bridge.fastpack import (
    FrameLayout,
    Packer,
    PackFunction,
    Unpacker,
    frame_layout,
    yields_float,
)

DEFAULT_DBC_PATH = Path(__file__).resolve().parent / "dbc" / "dockpilot.dbc"
"""The packaged DBC, the single source of truth for every frame."""

E2E_SIGNALS = ("CRC", "Counter")
"""Signals filled in by the wire, never by the caller."""

VEHICLE_TIME_RESOLUTION_S = 0.0001
"""ODOM VehicleTime LSB [s]."""
VEHICLE_TIME_PERIOD_S = 104.8576
"""ODOM VehicleTime wraps every 2**20 LSB [s]."""
TICKS_MODULO = 65536
"""ODOM LeftTicks/RightTicks wrap modulo 2**16."""

CONTROLLER_NODE = "CTRL"
"""DBC node name of the controller."""
VEHICLE_NODE = "VEH"
"""DBC node name of the vehicle ECU."""


class ErrorFlag(IntFlag):
    """VEH_STATUS ErrorFlags bits (set by the vehicle firmware)."""

    CMD_CLAMPED = 1 << 0
    """A command was outside the firmware limits and was clamped."""
    E2E_ERROR = 1 << 1
    """A command frame failed the E2E check since the last status frame."""
    BUSOFF_RECOVERED = 1 << 2
    """The CAN controller went bus-off and recovered."""
    WATCHDOG_TRIPPED = 1 << 3
    """The command watchdog tripped (commands went stale)."""
    ESTOP_LATCHED = 1 << 4
    """An e-stop is latched."""
    SENSOR_FAULT = 1 << 5
    """A sensor is frozen or implausible."""
    LOW_BATTERY = 1 << 6
    """Battery voltage below its warning threshold."""


def wrap_vehicle_time_s(t_s: float) -> float:
    """Vehicle time [s] as the ODOM VehicleTime field carries it: 0.1 ms LSB, modulo 104.8576 s."""
    if not math.isfinite(t_s) or t_s < 0:
        raise ValueError(f"t_s = {t_s!r}: expected a finite time >= 0 s")
    raw = round(t_s / VEHICLE_TIME_RESOLUTION_S) % (1 << 20)
    return raw * VEHICLE_TIME_RESOLUTION_S


def wrap_ticks(ticks: int) -> int:
    """Encoder count as the ODOM tick fields carry it: modulo 65536."""
    return int(ticks) % TICKS_MODULO


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """One DBC signal: bit position, raw type, scale/offset, physical range and unit."""

    name: str
    start_bit: int
    length_bits: int
    signed: bool
    scale: float
    offset: float
    minimum: float
    maximum: float
    unit: str
    choices: tuple[tuple[int, str], ...]
    is_integer: bool
    """True when the physical value is an integer (scale 1, offset 0)."""


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """One DBC message: ID, length [bytes], cycle time [s], senders and its signals."""

    name: str
    arb_id: int
    length: int
    cycle_time_s: float
    senders: tuple[str, ...]
    vehicle_type: str
    """"any", "diffdrive" or "ackermann" (DBC attribute DpVehicleType)."""
    signals: tuple[SignalSpec, ...]
    user_signals: tuple[SignalSpec, ...]
    """The signals the caller provides (all but CRC and Counter)."""


class RxResult(NamedTuple):
    """Result of WireReceiver.receive: E2E status, message name (None if unknown), signals."""

    status: E2EStatus
    name: str | None
    signals: dict[str, float] | None


class Wire:
    """The DBC and the E2E rules: encode/decode dockpilot frames by message name."""

    def __init__(self, dbc_path: str | Path | None = None) -> None:
        """Load the DBC (default: the packaged bridge/dbc/dockpilot.dbc) and check its layout."""
        path = Path(dbc_path) if dbc_path is not None else DEFAULT_DBC_PATH
        self.dbc_path = path
        self.db = cantools.database.load_file(str(path))
        self._cmsg = {m.name: m for m in self.db.messages}
        specs = {}
        for m in self.db.messages:
            specs[m.name] = self._spec(m)
        self.messages: dict[str, MessageSpec] = specs
        """Message specs by name, in DBC order."""
        self._by_id = {s.arb_id: s for s in specs.values()}
        # table-driven fast paths (bridge.fastpack), checked against cantools in the tests
        self._layouts: dict[str, FrameLayout | None] = {
            m.name: frame_layout(m) for m in self.db.messages}
        self._packers: dict[tuple[str, tuple[str, ...], int], PackFunction | None] = {}
        self._unpackers: dict[tuple[str, tuple[str, ...] | None], Any] = {}
        self._decode_by_id: dict[int, tuple[str, int, tuple[str, ...], Any]] = {}
        self._encode_by_name: dict[str, tuple[int, tuple[str, ...], PackFunction | None]] = {}
        for name, spec in specs.items():
            unpack = self.unpacker(name)
            self._decode_by_id[spec.arb_id] = (name, spec.length,
                                               tuple(x.name for x in spec.signals), unpack)
            order = tuple(x.name for x in spec.user_signals)
            self._encode_by_name[name] = (spec.arb_id, order, self.packer(name, order))

    @staticmethod
    def _spec(m: cantools.database.Message) -> MessageSpec:
        if m.is_extended_frame or m.length != 8:
            raise ValueError(f"DBC message {m.name}: expected an 11-bit ID and DLC 8")
        if m.cycle_time is None or m.cycle_time <= 0:
            raise ValueError(f"DBC message {m.name}: GenMsgCycleTime = {m.cycle_time!r}: "
                             "expected a cycle time > 0 ms")
        sigs = []
        for s in m.signals:
            scale, offset = float(s.scale), float(s.offset)
            sigs.append(SignalSpec(
                name=s.name, start_bit=s.start, length_bits=s.length, signed=s.is_signed,
                scale=scale, offset=offset,
                minimum=float(s.minimum) if s.minimum is not None else -math.inf,
                maximum=float(s.maximum) if s.maximum is not None else math.inf,
                unit=s.unit or "",
                choices=tuple((int(k), str(v)) for k, v in (s.choices or {}).items()),
                is_integer=scale == 1.0 and offset == 0.0,
            ))
        names = [s.name for s in sigs]
        if names[:2] != list(E2E_SIGNALS):
            raise ValueError(f"DBC message {m.name}: first signals are {names[:2]}: "
                             f"expected {list(E2E_SIGNALS)}")
        attr = m.dbc.attributes.get("DpVehicleType") if m.dbc is not None else None
        return MessageSpec(
            name=m.name, arb_id=m.frame_id, length=m.length,
            cycle_time_s=m.cycle_time / 1000.0, senders=tuple(m.senders),
            vehicle_type=str(attr.value) if attr is not None else "any",
            signals=tuple(sigs), user_signals=tuple(sigs[2:]),
        )

    # ------------------------------------------------------------------ lookup
    def message(self, name: str) -> MessageSpec:
        """Spec of message `name`; ValueError listing the known names otherwise."""
        try:
            return self.messages[name]
        except KeyError:
            raise ValueError(f"message = {name!r}: expected one of {sorted(self.messages)}") \
                from None

    def message_by_id(self, arb_id: int) -> MessageSpec:
        """Spec of the message with CAN ID `arb_id`; ValueError if the DBC has none."""
        try:
            return self._by_id[arb_id]
        except KeyError:
            raise self._unknown_id(arb_id) from None

    def _unknown_id(self, arb_id: int) -> ValueError:
        known = ", ".join(f"{i:#x}" for i in sorted(self._by_id))
        return ValueError(f"arb_id = {arb_id:#x}: not in the DBC (known: {known})")

    def cycle_time_s(self, name: str) -> float:
        """Nominal cycle time of message `name` [s] (GenMsgCycleTime)."""
        return self.message(name).cycle_time_s

    def ids_sent_by(self, node: str) -> dict[int, int]:
        """{CAN ID: length} of every message sent by DBC node `node` ("CTRL" or "VEH")."""
        out = {s.arb_id: s.length for s in self.messages.values() if node in s.senders}
        if not out:
            raise ValueError(f"node = {node!r}: sends no message; expected one of "
                             f"{sorted({n for s in self.messages.values() for n in s.senders})}")
        return out

    # ------------------------------------------------------------------ encode / decode
    def check_signals(self, name: str, signals: Mapping[str, float]) -> MessageSpec:
        """Validate `signals` for message `name` (present, finite, in range); return its spec."""
        spec = self.message(name)
        self._checked_values(spec, signals)
        return spec

    def _checked_values(self, spec: MessageSpec, signals: Mapping[str, float]) -> dict:
        name = spec.name
        out: dict[str, float | int] = {}
        for sig in spec.user_signals:
            if sig.name not in signals:
                raise ValueError(f"{name}: missing signal {sig.name!r}; expected "
                                 f"{[s.name for s in spec.user_signals]}")
            v = signals[sig.name]
            try:
                if isinstance(v, str | bytes):
                    raise TypeError
                fv = float(v)
            except (TypeError, ValueError):
                raise _signal_error(name, sig, v, "expected a number in") from None
            if not math.isfinite(fv):
                raise _signal_error(name, sig, v, "expected a finite number in")
            if fv < sig.minimum or fv > sig.maximum:
                raise _signal_error(name, sig, v, "is outside the allowed range", sep=" ")
            if sig.is_integer:
                if fv != int(fv):
                    raise _signal_error(name, sig, v, "expected an integer in")
                out[sig.name] = int(fv)
            else:
                out[sig.name] = fv
        if len(signals) != len(spec.user_signals):
            known = {s.name for s in spec.user_signals}
            extra = sorted(set(signals) - known)
            hint = " (CRC and Counter are filled in by the wire)" if set(extra) & set(
                E2E_SIGNALS) else ""
            raise ValueError(f"{name}: unknown signal(s) {extra}{hint}; expected {sorted(known)}")
        return out

    def encode(self, name: str, signals: Mapping[str, float], counter: int,
               poly: int = e2e.CRC_POLY) -> tuple[int, bytes]:
        """Encode message `name` with alive `counter` (0..15) -> (arb_id, 8 bytes incl. CRC)."""
        entry = self._encode_by_name.get(name)
        if entry is not None:
            arb_id, order, pack = entry
            if poly != e2e.CRC_POLY:
                pack = self.packer(name, order, poly)
            if pack is not None and len(signals) == len(order):
                try:
                    values = [signals[n] for n in order]
                except KeyError:
                    values = None
                if values is not None:
                    data = pack(counter, values)
                    if data is not None:
                        return arb_id, data
        return self.encode_checked(name, signals, counter, poly)

    def encode_checked(self, name: str, signals: Mapping[str, float], counter: int,
                       poly: int = e2e.CRC_POLY) -> tuple[int, bytes]:
        """Wire.encode through the full checks and cantools (the reference; no fast path)."""
        spec = self.message(name)
        values = self._checked_values(spec, signals)
        values["CRC"] = 0
        values["Counter"] = 0
        raw = self._cmsg[name].encode(values, scaling=True, padding=False, strict=False)
        return spec.arb_id, e2e.protect(spec.arb_id, raw, counter, poly)

    def decode(self, arb_id: int, data: bytes | bytearray) -> tuple[str, dict[str, float]]:
        """Decode a frame, no E2E check -> (name, {signal: physical value, incl. CRC, Counter})."""
        entry = self._decode_by_id.get(arb_id)
        if entry is None:
            raise self._unknown_id(arb_id)
        name, length, names, unpack = entry
        if len(data) != length:
            raise ValueError(f"{name}: data length = {len(data)}: expected {length}")
        return name, dict(zip(names, unpack(data), strict=True))

    def decode_checked(self, arb_id: int, data: bytes | bytearray
                       ) -> tuple[str, dict[str, float]]:
        """Wire.decode through cantools (the reference; no fast path)."""
        spec = self.message_by_id(arb_id)
        if len(data) != spec.length:
            raise ValueError(f"{spec.name}: data length = {len(data)}: expected {spec.length}")
        values = self._cmsg[spec.name].decode(bytes(data), decode_choices=False, scaling=True)
        return spec.name, dict(values)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ table-driven fast paths
    def packer(self, name: str, order: tuple[str, ...] | None = None,
               poly: int = e2e.CRC_POLY) -> PackFunction | None:
        """Encoder of `name` (bridge.fastpack.Packer.pack): f(counter, values in `order`).

        Returns 8 bytes, or None when a value needs encode_checked (which accepts it or
        raises the ValueError). None instead of a packer if the message has no layout.
        """
        order = tuple(order) if order is not None else tuple(
            s.name for s in self.message(name).user_signals)
        key = (name, order, poly)
        if key not in self._packers:
            self.message(name)
            layout = self._layouts[name]
            self._packers[key] = (Packer(layout, order, poly).pack if layout is not None
                                  else None)
        return self._packers[key]

    def unpacker(self, name: str, names: tuple[str, ...] | None = None
                 ) -> Callable[[bytes | bytearray], tuple[Any, ...]]:
        """Decoder of `name`: f(data) -> physical values of the signals `names` (default: all,
        in DBC order): bridge.fastpack.Unpacker.unpack, or cantools for a message with no
        layout."""
        key = (name, names)
        unpack = self._unpackers.get(key)
        if unpack is None:
            self.message(name)
            layout = self._layouts[name]
            if layout is not None:
                unpack = Unpacker(layout, names).unpack
            else:  # no layout (e.g. big-endian): cantools, same result
                cmsg = self._cmsg[name]
                picked = names if names is not None else tuple(s.name for s in cmsg.signals)

                def unpack(data: bytes | bytearray) -> tuple[Any, ...]:
                    d = cmsg.decode(bytes(data), decode_choices=False, scaling=True)
                    return tuple(d[n] for n in picked)  # type: ignore[index]

            self._unpackers[key] = unpack
        return unpack

    def decodes_floats(self, name: str, names: tuple[str, ...]) -> bool:
        """True if every signal `names` of message `name` decodes to a float (a float scale or
        offset in the DBC), as both Wire.unpacker and cantools return it."""
        signals = {s.name: s for s in self._cmsg[self.message(name).name].signals}
        return all(yields_float(signals[n].conversion.scale, signals[n].conversion.offset)
                   for n in names)

    # ------------------------------------------------------------------ E2E endpoints
    def receiver(self, sender: str | None = None,
                 max_delta_counter: int = e2e.MAX_DELTA_COUNTER,
                 poly: int = e2e.CRC_POLY) -> WireReceiver:
        """E2E-checking decoder for the messages sent by DBC node `sender` (None: all)."""
        return WireReceiver(self, sender, max_delta_counter, poly)

    def sender(self, poly: int = e2e.CRC_POLY) -> WireSender:
        """Encoder that keeps one alive counter per message."""
        return WireSender(self, poly)


def _signal_error(message: str, sig: SignalSpec, value: object, what: str,
                  sep: str = ": ") -> ValueError:
    """ValueError `MSG.SIGNAL = value<sep>what [min, max] unit` (built on the error path only)."""
    rng = f"[{sig.minimum:.10g}, {sig.maximum:.10g}] {sig.unit}".rstrip()
    return ValueError(f"{message}.{sig.name} = {value!r}{sep}{what} {rng}")


class WireReceiver:
    """E2EReceiver + decode: classify a frame and decode it only if its status is ACCEPTED."""

    def __init__(self, wire: Wire, sender: str | None = None,
                 max_delta_counter: int = e2e.MAX_DELTA_COUNTER,
                 poly: int = e2e.CRC_POLY) -> None:
        """Accept the messages sent by DBC node `sender` ("CTRL", "VEH"; None = every message)."""
        self.wire = wire
        lengths = (wire.ids_sent_by(sender) if sender is not None
                   else {s.arb_id: s.length for s in wire.messages.values()})
        self.e2e = E2EReceiver(lengths, max_delta_counter=max_delta_counter, poly=poly,
                               cycle_times_s={i: wire.message_by_id(i).cycle_time_s
                                              for i in lengths})
        self._names = {i: wire.message_by_id(i).name for i in lengths}

    @property
    def counts(self) -> dict[E2EStatus, int]:
        """Frames seen per E2E status."""
        return self.e2e.counts

    def receive(self, arb_id: int, data: bytes | bytearray,
                t_s: float | None = None) -> RxResult:
        """Classify one frame (received at t_s [s], optional: the time-aware E2E tolerance);
        decode it if OK / OK_SOME_LOST; never raises on bad frames."""
        status = self.e2e.check(arb_id, data, t_s)
        name = self._names.get(arb_id)
        if status not in ACCEPTED or name is None:
            return RxResult(status, name, None)
        return RxResult(status, name, self.wire.decode(arb_id, data)[1])


class WireSender:
    """Wire.encode with the alive counter kept per message (0, 1, ..., 15, 0, ...)."""

    def __init__(self, wire: Wire, poly: int = e2e.CRC_POLY) -> None:
        """Start every message's counter at 0."""
        self.wire = wire
        self._e2e = E2ESender(poly)
        self._poly = poly

    def encode(self, name: str, signals: Mapping[str, float]) -> tuple[int, bytes]:
        """Encode message `name` with its next counter -> (arb_id, 8 bytes)."""
        arb_id = self.wire.message(name).arb_id
        return self.wire.encode(name, signals, self._e2e.next_counter(arb_id), self._poly)
