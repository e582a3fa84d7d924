"""Table-driven packers/unpackers (bridge.fastpack) against cantools, the source of truth.

Properties (hypothesis): for every DBC message, the unpacker returns exactly what
cantools decodes (same values, same int/float types) for arbitrary 8 bytes; the
encoder produces exactly the bytes of the checked cantools path for arbitrary in-range values
and counters, for both CRC polynomials; the typed Codec fast path equals its checked path.
Anything the fast path declines (wrong type, out of range, non-finite, non-integral, bad
counter) goes to the checked path, so errors and unusual-but-valid inputs behave as before.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge import e2e
from bridge.bus import FastCopyMessage, open_bus
from bridge.can_link import CanLink
from bridge.codec import STREAM_OF_MESSAGE, Codec, VehicleTimeUnwrapper
from bridge.fastpack import (
    Packer,
    Unpacker,
    _offset_adds_nothing,
    _packable_range,
    frame_layout,
    yields_float,
)
from bridge.wire import DEFAULT_DBC_PATH, MessageSpec, SignalSpec, Wire
from tests.bridge.test_codec import VALUES

WIRE = Wire()
CODEC = Codec(WIRE)
PLAIN = cantools.database.load_file(str(DEFAULT_DBC_PATH))
NAMES = sorted(WIRE.messages)


def _value(sig: SignalSpec) -> st.SearchStrategy[float | int]:
    """Any value the DBC allows for `sig` (edges included)."""
    if sig.is_integer:
        return st.integers(int(sig.minimum), int(sig.maximum))
    return st.floats(sig.minimum, sig.maximum, allow_nan=False)


def _signals(spec: MessageSpec) -> st.SearchStrategy[dict[str, float | int]]:
    return st.fixed_dictionaries({s.name: _value(s) for s in spec.user_signals})


@pytest.mark.parametrize("name", NAMES)
def test_every_packaged_message_has_a_layout(name: str) -> None:
    layout = frame_layout(PLAIN.get_message_by_name(name))
    assert layout is not None
    unpack, pack = WIRE.unpacker(name), WIRE.packer(name)  # the bound methods
    assert isinstance(getattr(unpack, "__self__", None), Unpacker)
    assert isinstance(getattr(pack, "__self__", None), Packer)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(NAMES), st.binary(min_size=8, max_size=8))
def test_unpacker_equals_cantools_decode_for_any_bytes(name: str, data: bytes) -> None:
    ref = PLAIN.get_message_by_name(name).decode(data, decode_choices=False, scaling=True)
    got = WIRE.unpacker(name)(data)
    assert got == tuple(ref.values())
    assert [type(v) for v in got] == [type(v) for v in ref.values()]
    picked = tuple(reversed(ref))[::2]  # a receiver's own selection and order of signals
    assert WIRE.unpacker(name, picked)(data) == tuple(ref[n] for n in picked)
    arb_id = WIRE.message(name).arb_id
    assert WIRE.decode(arb_id, data) == WIRE.decode_checked(arb_id, data)
    assert WIRE.decode(arb_id, bytearray(data)) == WIRE.decode_checked(arb_id, data)


@settings(max_examples=300, deadline=None)
@given(st.data(), st.sampled_from(NAMES), st.integers(0, 15),
       st.sampled_from([e2e.CRC_POLY_H2F, e2e.CRC_POLY_J1850]))
def test_packer_equals_the_checked_cantools_path_for_any_valid_values(
        data: st.DataObject, name: str, counter: int, poly: int) -> None:
    spec = WIRE.message(name)
    signals = data.draw(_signals(spec))
    ref = WIRE.encode_checked(name, signals, counter, poly)
    order = [s.name for s in spec.user_signals]
    pack = WIRE.packer(name, tuple(order), poly)
    assert pack is not None
    fast = pack(counter, [signals[n] for n in order])
    assert fast is not None  # every valid plain int/float takes the fast path
    assert (spec.arb_id, fast) == ref == WIRE.encode(name, signals, counter, poly)
    rev = WIRE.packer(name, tuple(reversed(order)), poly)  # any argument order
    assert rev is not None and rev(counter, [signals[n] for n in reversed(order)]) == fast


@settings(max_examples=200, deadline=None)
@given(VALUES, st.integers(0, 15))
def test_codec_fast_encode_equals_checked_encode(value: object, counter: int) -> None:
    assert CODEC.encode(value, counter) == CODEC.encode_checked(value, counter)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(NAMES), st.binary(min_size=8, max_size=8),
       st.floats(0, 1e6, allow_nan=False))
def test_codec_decode_values_equals_decode_of_the_signal_dict(name: str, data: bytes,
                                                              t_s: float) -> None:
    arb_id = WIRE.message(name).arb_id
    _, signals = WIRE.decode_checked(arb_id, data)
    try:
        ref = CODEC.decode(name, signals, t_s)
    except ValueError as exc:  # e.g. CTRL_HB Phase 9..15 is not a mission phase
        with pytest.raises(ValueError, match=re.escape(str(exc))):
            CODEC.decode_values(name, WIRE.unpacker(name)(data), t_s)
        return
    assert CODEC.decode_values(name, WIRE.unpacker(name)(data), t_s) == ref


@pytest.mark.parametrize("value", [
    math.nan, math.inf, -math.inf, 10.0005, -10.01, 11, "1.0", None, b"\x01", [1.0],
])
def test_invalid_values_decline_the_fast_path_and_raise_the_checked_error(value: object) -> None:
    pack = WIRE.packer("DD_CMD")
    assert pack is not None and pack(0, (1, value, 0.0)) is None
    signals = {"Mode": 1, "LeftSpeed": value, "RightSpeed": 0.0}
    with pytest.raises(ValueError) as checked:
        WIRE.encode_checked("DD_CMD", signals, 0)
    with pytest.raises(ValueError, match=re.escape(str(checked.value))):
        WIRE.encode("DD_CMD", signals, 0)
    assert "DD_CMD.LeftSpeed" in str(checked.value)


@pytest.mark.parametrize("value", [2.5, 3, -1, math.nan, "2"])
def test_integer_signal_refusals_match_the_checked_path(value: object) -> None:
    signals = {"Mode": value, "LeftSpeed": 0.0, "RightSpeed": 0.0}
    with pytest.raises(ValueError) as checked:
        WIRE.encode_checked("DD_CMD", signals, 0)
    with pytest.raises(ValueError, match=re.escape(str(checked.value))):
        WIRE.encode("DD_CMD", signals, 0)


@pytest.mark.parametrize("counter", [-1, 16, 1.0, None])
def test_bad_counter_declines_and_raises_the_e2e_error(counter: object) -> None:
    pack = WIRE.packer("DD_CMD")
    assert pack is not None and pack(counter, (1, 0.0, 0.0)) is None
    with pytest.raises(ValueError, match="counter"):
        WIRE.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.0, "RightSpeed": 0.0},
                    counter)  # type: ignore[arg-type]


def test_unusual_but_valid_values_take_the_checked_path_with_the_same_bytes() -> None:
    """numpy scalars, bools and integral floats on integer signals are still accepted."""
    ref = WIRE.encode_checked("DD_CMD", {"Mode": 1, "LeftSpeed": 0.5, "RightSpeed": -0.25}, 7)
    for signals in ({"Mode": np.int64(1), "LeftSpeed": np.float64(0.5), "RightSpeed": -0.25},
                    {"Mode": True, "LeftSpeed": 0.5, "RightSpeed": np.float32(-0.25)},
                    {"Mode": 1.0, "LeftSpeed": 0.5, "RightSpeed": -0.25}):
        assert WIRE.encode("DD_CMD", signals, 7) == ref
    assert WIRE.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.5, "RightSpeed": -0.25}, True) \
        == WIRE.encode_checked("DD_CMD", {"Mode": 1, "LeftSpeed": 0.5, "RightSpeed": -0.25}, 1)


def test_missing_and_extra_signals_raise_as_before() -> None:
    with pytest.raises(ValueError, match="missing signal 'RightSpeed'"):
        WIRE.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.0}, 0)
    with pytest.raises(ValueError, match="unknown signal"):
        WIRE.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.0, "RightSpeed": 0.0, "CRC": 3}, 0)
    with pytest.raises(ValueError, match="missing signal 'Mode'"):
        WIRE.encode("DD_CMD", {"Modus": 1, "LeftSpeed": 0.0, "RightSpeed": 0.0}, 0)


def test_packer_order_must_name_every_user_signal_once() -> None:
    with pytest.raises(ValueError, match="order"):
        WIRE.packer("DD_CMD", ("Mode", "LeftSpeed"))
    with pytest.raises(ValueError, match="order"):
        WIRE.packer("DD_CMD", ("Mode", "LeftSpeed", "LeftSpeed"))


def test_a_big_endian_message_has_no_layout_and_falls_back_to_cantools(tmp_path: Path) -> None:
    text = DEFAULT_DBC_PATH.read_text()
    text = text.replace(" SG_ RightTicks : 48|16@1+", " SG_ RightTicks : 55|16@0+")
    dbc = tmp_path / "motorola.dbc"
    dbc.write_text(text)
    wire = Wire(dbc)
    assert frame_layout(wire.db.get_message_by_name("ODOM")) is None
    assert wire.packer("ODOM") is None
    signals = {"VehicleTime": 1.5, "LeftTicks": 10, "RightTicks": 0x1234}
    arb_id, data = wire.encode("ODOM", signals, 3)
    assert data[6:8] == b"\x12\x34"  # big-endian bytes
    assert (arb_id, data) == wire.encode_checked("ODOM", signals, 3)
    assert wire.decode(arb_id, data) == wire.decode_checked(arb_id, data)
    assert wire.unpacker("ODOM")(data) == tuple(wire.decode_checked(arb_id, data)[1].values())
    rx = wire.receiver("VEH")
    assert rx.receive(arb_id, data).signals["RightTicks"] == 0x1234


def test_fast_copy_message_deepcopy_is_an_independent_equal_copy() -> None:
    m = FastCopyMessage(timestamp=1.5, arbitration_id=0x100, data=b"\x01\x02", channel="c0",
                        is_extended_id=False)
    c = copy.deepcopy(m)
    assert isinstance(c, FastCopyMessage) and c.equals(m, timestamp_delta=None)
    assert c.data == m.data and c.data is not m.data
    c.data[0] = 9
    assert m.data[0] == 1
    ch = {"name": "x"}
    m2 = FastCopyMessage(arbitration_id=1, data=b"", channel=ch)  # type: ignore[arg-type]
    assert copy.deepcopy(m2).channel == ch and copy.deepcopy(m2).channel is not ch


def test_fast_copy_message_travels_the_virtual_bus_like_a_message() -> None:
    a, b = open_bus("can:virtual:fastcopy-test"), open_bus("can:virtual:fastcopy-test")
    try:
        a.send(FastCopyMessage(arbitration_id=0x110, data=bytes(range(8)), is_extended_id=False))
        got = b.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 0x110 and bytes(got.data) == bytes(
            range(8)) and got.is_rx and got.dlc == 8
    finally:
        a.shutdown()
        b.shutdown()


class _ListBus(can.BusABC):
    """recv() pops a prepared list; send() records."""

    def __init__(self, frames: list[can.Message]) -> None:
        self.frames = list(reversed(frames))
        self.sent: list[can.Message] = []
        self.channel_info = "list"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Record."""
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None):  # noqa: ANN202
        return (self.frames.pop() if self.frames else None), False


VEH_SPECS = [m for m in WIRE.messages.values() if "VEH" in m.senders]


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_link_read_equals_the_checked_reference_pipeline(data: st.DataObject) -> None:
    """CanLink's table-driven receive path == WireReceiver + cantools decode + Codec.decode."""
    frames = []
    counters = {m.arb_id: 0 for m in VEH_SPECS}
    for _ in range(data.draw(st.integers(1, 25))):
        spec = data.draw(st.sampled_from(VEH_SPECS))
        arb_id, raw = WIRE.encode_checked(spec.name, data.draw(_signals(spec)),
                                          counters[spec.arb_id])
        counters[spec.arb_id] = (counters[spec.arb_id] + data.draw(st.sampled_from(
            [1, 1, 1, 0, 2, 5]))) % 16
        if data.draw(st.integers(0, 9)) == 0:
            buf = bytearray(raw)
            buf[data.draw(st.integers(0, 7))] ^= 1 << data.draw(st.integers(0, 7))
            raw = bytes(buf)
        frames.append(can.Message(arbitration_id=arb_id, data=raw, is_extended_id=False))
    link = CanLink(_ListBus(frames), clock_now=lambda: 4.0, wire=WIRE, mode="poll",
                   own_bus=False)
    m = link.read()
    rx = WIRE.receiver("VEH")
    unwrap = VehicleTimeUnwrapper()
    ref: dict[str, list[object]] = {s: [] for s in STREAM_OF_MESSAGE.values()}
    for f in frames:
        status = rx.e2e.check(f.arbitration_id, f.data)
        if status not in e2e.ACCEPTED:
            continue
        name, sig = WIRE.decode_checked(f.arbitration_id, f.data)
        tv = unwrap.update(sig["VehicleTime"]) if name == "ODOM" else None
        ref[STREAM_OF_MESSAGE[name]].append(CODEC.decode(name, sig, 4.0, tv))
    for stream, values in ref.items():
        assert list(getattr(m, stream)) == values
        assert m.ages_s[stream] == (0.0 if values else math.inf)
    assert link.e2e_counts == {s.name.lower(): n for s, n in rx.counts.items()}
    link.close()


@pytest.mark.parametrize("name", NAMES)
def test_every_packaged_dbc_range_maps_inside_its_bit_field(name: str) -> None:
    """The layout-time proof: the packer's range is the DBC range for every packaged signal,
    so no raw-range check per value is needed."""
    layout = frame_layout(PLAIN.get_message_by_name(name))
    assert layout is not None
    for s in layout.signals:
        assert (s.pack_min, s.pack_max) == (s.minimum, s.maximum), s.name


def _raw(x: float, scale: float, offset: float) -> int:
    return round((x - offset) / scale)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4), st.floats(0, 2e4), st.sampled_from([0.001, 0.1, -0.01, 2.5]),
       st.floats(-100, 100), st.integers(2, 16), st.booleans(), st.data())
def test_packable_range_is_exactly_the_values_whose_raw_value_fits(
        lo: float, width: float, scale: float, offset: float, bits: int, signed: bool,
        data: st.DataObject) -> None:
    hi = lo + width
    raw_lo, raw_hi = (-(1 << bits - 1), (1 << bits - 1) - 1) if signed else (0, (1 << bits) - 1)
    p_lo, p_hi = _packable_range(lo, hi, raw_lo, raw_hi, scale, offset, False)

    def fits(x: float) -> bool:
        return lo <= x <= hi and raw_lo <= _raw(x, scale, offset) <= raw_hi

    probes = [data.draw(st.floats(lo, hi)) for _ in range(20)]
    if p_lo <= p_hi:
        probes += [p_lo, p_hi, math.nextafter(p_lo, -math.inf), math.nextafter(p_hi, math.inf)]
    for x in probes:
        assert (p_lo <= x <= p_hi) == fits(x), (x, p_lo, p_hi)


def test_packable_range_of_integer_signals_and_of_an_empty_fit() -> None:
    assert _packable_range(-1000.0, 1000.0, -128, 127, 1, 0, True) == (-128, 127)
    assert _packable_range(0.0, 10.0, 0, 255, 1, 0, True) == (0.0, 10.0)
    assert _packable_range(100.0, 200.0, 0, 15, 1.0, 0.0, False) == (math.inf, -math.inf)


def test_a_dbc_range_wider_than_its_bit_field_declines_only_values_that_do_not_fit(
        tmp_path: Path) -> None:
    """LeftSpeed [-40, 40] m/s in 16 bits of 1 mm/s (+-32.768): the packer takes what fits,
    bit-exact with cantools, and declines the rest to the checked path."""
    sig = " SG_ LeftSpeed : 16|16@1- (0.001,0) "
    text = DEFAULT_DBC_PATH.read_text().replace(sig + "[-10|10]", sig + "[-40|40]")
    dbc = tmp_path / "wide.dbc"
    dbc.write_text(text)
    wire = Wire(dbc)
    pack = wire.packer("DD_CMD")
    assert pack is not None
    cmsg = wire.db.get_message_by_name("DD_CMD")
    for v in (-40.0, -32.7685, -32.768, -32.7675, 0.0, 32.767, 32.7674, 32.7675, 32.768, 40.0):
        fast = pack(2, (1, v, 0.0))
        fits = -32768 <= round(v / 0.001) <= 32767
        assert (fast is not None) == fits, v
        if fast is not None:
            raw = cmsg.encode({"CRC": 0, "Counter": 0, "Mode": 1, "LeftSpeed": v,
                               "RightSpeed": 0.0}, scaling=True, padding=False, strict=False)
            assert fast == e2e.protect(cmsg.frame_id, raw, 2)


@pytest.fixture(scope="module")
def offset_wire(tmp_path_factory: pytest.TempPathFactory) -> Wire:
    """The packaged DBC with an offset, a negative scale and an integer offset."""
    text = (DEFAULT_DBC_PATH.read_text()
            .replace(" SG_ AccelX : 32|16@1- (0.001,0) ", " SG_ AccelX : 32|16@1- (0.001,0.5) ")
            .replace(" SG_ AccelY : 48|16@1- (0.001,0) ", " SG_ AccelY : 48|16@1- (-0.001,0) ")
            .replace(" SG_ LeftTicks : 32|16@1+ (1,0) ", " SG_ LeftTicks : 32|16@1+ (1,2) "))
    dbc = tmp_path_factory.mktemp("offsets") / "offsets.dbc"
    dbc.write_text(text)
    return Wire(dbc)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=8, max_size=8))
def test_unpacker_adds_offsets_exactly_as_cantools(offset_wire: Wire, data: bytes) -> None:
    """Offsets, negative scales (0 * -s + 0 is 0.0, not -0.0) and an integer offset keep
    cantools' values and types bit for bit."""
    for name in ("IMU", "ODOM"):
        ref = offset_wire.db.get_message_by_name(name).decode(data, decode_choices=False,
                                                              scaling=True)
        got = offset_wire.unpacker(name)(data)
        assert [repr(v) for v in got] == [repr(v) for v in ref.values()]  # -0.0 vs 0.0 too
    zero = bytes(8)  # raw 0 of AccelY: 0 * -0.001 + 0 is 0.0 in cantools
    assert repr(offset_wire.unpacker("IMU", ("AccelY",))(zero)[0]) == "0.0"


def test_a_zero_offset_is_skipped_only_where_adding_it_changes_nothing() -> None:
    assert _offset_adds_nothing(0.001, 0) and _offset_adds_nothing(1, 0)
    assert _offset_adds_nothing(0.5, 0.0)
    assert not _offset_adds_nothing(-0.001, 0)  # 0 * -0.001 is -0.0; + 0 makes it 0.0
    assert not _offset_adds_nothing(2, 0.0)  # an int product + 0.0 is a float
    assert not _offset_adds_nothing(0.001, 0.5)


def test_yields_float_and_decodes_floats_follow_the_dbc_conversions(tmp_path: Path) -> None:
    assert yields_float(0.001, 0) and yields_float(1, 0.5) and not yields_float(1, 0)
    assert WIRE.decodes_floats("IMU", ("YawRate", "AccelX", "AccelY"))
    assert not WIRE.decodes_floats("ODOM", ("VehicleTime", "LeftTicks"))
    dbc = tmp_path / "int_steer.dbc"
    dbc.write_text(DEFAULT_DBC_PATH.read_text().replace(
        " SG_ SteerAngle : 16|16@1- (0.0001,0) [-1.5708|1.5708]",
        " SG_ SteerAngle : 16|16@1- (1,0) [-1|1]"))
    wire = Wire(dbc)
    assert not wire.decodes_floats("STEER_FB", ("SteerAngle",))
    # the link then builds SteeringFeedback through the codec's float() conversion
    bus = _ListBus([can.Message(arbitration_id=wire.message("STEER_FB").arb_id,
                                data=wire.encode("STEER_FB", {"SteerAngle": 1}, 0)[1],
                                is_extended_id=False)])
    link = CanLink(bus, clock_now=lambda: 2.0, wire=wire, mode="poll", own_bus=False)
    (sample,) = link.read().steering
    assert sample.steer_rad == 1.0 and type(sample.steer_rad) is float
    link.close()
    bus.shutdown()
