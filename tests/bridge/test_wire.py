"""DBC content and the Wire: layout, ranges, round trip within 1 LSB, refusals, E2E receive."""

from __future__ import annotations

import math

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge import e2e
from bridge.e2e import E2EStatus
from bridge.wire import (
    DEFAULT_DBC_PATH,
    TICKS_MODULO,
    VEHICLE_TIME_PERIOD_S,
    VEHICLE_TIME_RESOLUTION_S,
    MessageSpec,
    Wire,
    wrap_ticks,
    wrap_vehicle_time_s,
)

WIRE = Wire()
PLAIN = cantools.database.load_file(str(DEFAULT_DBC_PATH))

EXPECTED = {  # name: (id, cycle ms, sender, user signals)
    "DD_CMD": (0x100, 10, "CTRL", {"Mode", "LeftSpeed", "RightSpeed"}),
    "ACK_CMD": (0x101, 10, "CTRL", {"Mode", "LongType", "Longitudinal", "SteerAngle"}),
    "CTRL_HB": (0x110, 100, "CTRL", {"Phase", "FaultCode", "ClearWatchdog"}),
    "ODOM": (0x200, 10, "VEH", {"LeftTicks", "RightTicks", "VehicleTime"}),
    "IMU": (0x210, 10, "VEH", {"YawRate", "AccelX", "AccelY"}),
    "DOCK_POSE": (0x220, 67, "VEH", {"X", "Y", "Yaw", "Quality", "Valid", "Latency"}),
    "STEER_FB": (0x230, 10, "VEH", {"SteerAngle"}),
    "VEH_STATUS": (0x300, 100, "VEH", {"State", "DockContact", "Charging", "BatteryVoltage",
                                        "ErrorFlags"}),
}


def test_dbc_has_the_fixed_messages_ids_cycles_and_signals() -> None:
    assert set(WIRE.messages) == set(EXPECTED)
    for name, (arb_id, cycle_ms, sender, sigs) in EXPECTED.items():
        m = WIRE.message(name)
        assert (m.arb_id, m.length, m.senders) == (arb_id, 8, (sender,))
        assert m.cycle_time_s == pytest.approx(cycle_ms / 1000)
        assert {s.name for s in m.user_signals} == sigs
        crc, counter = m.signals[0], m.signals[1]
        assert (crc.name, crc.start_bit, crc.length_bits) == ("CRC", 0, 8)
        assert (counter.name, counter.start_bit, counter.length_bits) == ("Counter", 8, 4)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_signals_fit_in_8_bytes_without_overlap(name: str) -> None:
    used: set[int] = set()
    for s in WIRE.message(name).signals:
        bits = set(range(s.start_bit, s.start_bit + s.length_bits))
        assert not bits & used, f"{name}.{s.name} overlaps"
        assert max(bits) < 64
        used |= bits
        # the declared physical range must be representable in the raw field
        lo_raw = -(1 << (s.length_bits - 1)) if s.signed else 0
        hi_raw = (1 << (s.length_bits - 1)) - 1 if s.signed else (1 << s.length_bits) - 1
        assert lo_raw * s.scale + s.offset <= s.minimum + 1e-9
        assert hi_raw * s.scale + s.offset >= s.maximum - 1e-9


def test_ranges_and_resolutions_cover_the_vehicle() -> None:
    def sig(m: str, s: str):  # noqa: ANN202
        return next(x for x in WIRE.message(m).signals if x.name == s)

    for s in ("LeftSpeed", "RightSpeed"):
        assert sig("DD_CMD", s).minimum <= -10 and sig("DD_CMD", s).maximum >= 10
        assert sig("DD_CMD", s).scale <= 0.001
    for s in ("X", "Y"):
        assert sig("DOCK_POSE", s).minimum <= -4 and sig("DOCK_POSE", s).maximum >= 4
        assert sig("DOCK_POSE", s).scale <= 0.001
    assert sig("DOCK_POSE", "Yaw").scale <= 0.0002
    assert sig("DOCK_POSE", "Latency").maximum == pytest.approx(0.255)
    assert sig("IMU", "YawRate").scale <= 0.0001
    assert sig("ODOM", "VehicleTime").scale <= 0.0001
    assert sig("VEH_STATUS", "BatteryVoltage").scale == 0.01
    assert sig("ACK_CMD", "SteerAngle").scale == 0.0001


def test_module_constants_match_the_dbc() -> None:
    vt = next(s for s in WIRE.message("ODOM").signals if s.name == "VehicleTime")
    assert vt.scale == VEHICLE_TIME_RESOLUTION_S
    assert (1 << vt.length_bits) * vt.scale == pytest.approx(VEHICLE_TIME_PERIOD_S)
    lt = next(s for s in WIRE.message("ODOM").signals if s.name == "LeftTicks")
    assert 1 << lt.length_bits == TICKS_MODULO


def test_choices_are_in_the_dbc() -> None:
    mode = next(s for s in WIRE.message("DD_CMD").signals if s.name == "Mode")
    assert dict(mode.choices) == {0: "IDLE", 1: "DRIVE", 2: "ESTOP"}
    state = next(s for s in WIRE.message("VEH_STATUS").signals if s.name == "State")
    assert dict(state.choices) == {0: "OK", 1: "WATCHDOG", 2: "ESTOP", 3: "FAULT"}


def _value_strategy(s):  # noqa: ANN001, ANN202
    if s.is_integer:
        return st.integers(int(s.minimum), int(s.maximum))
    return st.floats(s.minimum, s.maximum, allow_nan=False)


def _signals_strategy(m: MessageSpec):  # noqa: ANN202
    return st.fixed_dictionaries({s.name: _value_strategy(s) for s in m.user_signals})


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_decode_encode_round_trip_within_one_lsb(name: str) -> None:
    spec = WIRE.message(name)

    @settings(max_examples=60, deadline=None)
    @given(_signals_strategy(spec), st.integers(0, 15))
    def check(signals: dict, counter: int) -> None:
        arb_id, data = WIRE.encode(name, signals, counter)
        assert arb_id == spec.arb_id and len(data) == 8
        got_name, got = WIRE.decode(arb_id, data)
        assert got_name == name and got["Counter"] == counter
        assert got["CRC"] == e2e.compute_crc(arb_id, data)
        for s in spec.user_signals:
            assert abs(got[s.name] - signals[s.name]) <= s.scale * (1 + 1e-9), s.name
        # the wire agrees with plain cantools on the same DBC
        assert PLAIN.get_message_by_name(name).decode(data, decode_choices=False) == got

    check()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 200))
def test_wire_sender_counters_wrap_and_receiver_accepts_the_stream(n: int) -> None:
    sender = WIRE.sender()
    rx = WIRE.receiver("VEH")
    for i in range(n + 1):
        arb_id, data = sender.encode("STEER_FB", {"SteerAngle": 0.001 * (i % 100)})
        assert data[1] & 0x0F == i % 16
        status, name, sig = rx.receive(arb_id, data)
        assert status is E2EStatus.OK and name == "STEER_FB" and sig is not None
    assert rx.counts[E2EStatus.OK] == n + 1


@pytest.mark.parametrize(("signals", "match"), [
    ({"Mode": 1, "LeftSpeed": 10.5, "RightSpeed": 0.0},
     r"DD_CMD\.LeftSpeed = 10\.5 is outside the allowed range \[-10, 10\] m/s"),
    ({"Mode": 3, "LeftSpeed": 0.0, "RightSpeed": 0.0},
     r"DD_CMD\.Mode = 3 is outside the allowed range \[0, 2\]"),
    ({"Mode": 1, "LeftSpeed": math.nan, "RightSpeed": 0.0}, r"DD_CMD\.LeftSpeed = nan"),
    ({"Mode": 1, "LeftSpeed": math.inf, "RightSpeed": 0.0}, r"finite"),
    ({"Mode": 1, "LeftSpeed": "1", "RightSpeed": 0.0}, r"expected a number"),
    ({"Mode": 1.5, "LeftSpeed": 0.0, "RightSpeed": 0.0}, r"expected an integer"),
    ({"Mode": 1, "LeftSpeed": 0.0}, r"missing signal 'RightSpeed'"),
    ({"Mode": 1, "LeftSpeed": 0.0, "RightSpeed": 0.0, "Counter": 1},
     r"unknown signal.*filled in by the wire"),
])
def test_encode_refuses_bad_values_naming_message_signal_value_range(signals: dict,
                                                                     match: str) -> None:
    with pytest.raises(ValueError, match=match):
        WIRE.encode("DD_CMD", signals, 0)


def test_encode_never_wraps_ticks_or_time_silently() -> None:
    with pytest.raises(ValueError, match=r"ODOM\.LeftTicks = 65536"):
        WIRE.encode("ODOM", {"VehicleTime": 0.0, "LeftTicks": 65536, "RightTicks": 0}, 0)
    with pytest.raises(ValueError, match=r"ODOM\.VehicleTime = 104\.9"):
        WIRE.encode("ODOM", {"VehicleTime": 104.9, "LeftTicks": 0, "RightTicks": 0}, 0)
    # the explicit helpers do the protocol's wrapping
    assert wrap_ticks(65536 + 7) == 7
    assert wrap_vehicle_time_s(VEHICLE_TIME_PERIOD_S + 0.0012) == pytest.approx(0.0012)
    assert wrap_vehicle_time_s(VEHICLE_TIME_PERIOD_S - 0.00001) == 0.0  # rounds up, wraps
    with pytest.raises(ValueError, match="t_s = -1"):
        wrap_vehicle_time_s(-1.0)


def test_unknown_names_ids_lengths_are_refused_clearly() -> None:
    with pytest.raises(ValueError, match="message = 'NOPE': expected one of"):
        WIRE.encode("NOPE", {}, 0)
    with pytest.raises(ValueError, match="arb_id = 0x7ff: not in the DBC"):
        WIRE.decode(0x7FF, bytes(8))
    with pytest.raises(ValueError, match="data length = 7: expected 8"):
        WIRE.decode(0x200, bytes(7))
    with pytest.raises(ValueError, match="node = 'X'"):
        WIRE.receiver("X")


def test_receiver_only_knows_the_senders_messages() -> None:
    veh = WIRE.receiver("VEH")
    ctrl = WIRE.receiver("CTRL")
    arb_id, data = WIRE.encode("DD_CMD", {"Mode": 0, "LeftSpeed": 0, "RightSpeed": 0}, 0)
    assert veh.receive(arb_id, data).status is E2EStatus.UNKNOWN_ID
    res = ctrl.receive(arb_id, data)
    assert res.status is E2EStatus.OK and res.signals is not None
    assert ctrl.receive(arb_id, data) == (E2EStatus.REPEATED, "DD_CMD", None)
