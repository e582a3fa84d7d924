"""Table-driven pack/unpack of dockpilot frames, laid out once per message from the loaded DBC.

cantools stays the source of truth: bridge.wire loads the DBC with cantools, and this module
reads each cantools Message once into a tuple of per-signal layouts (start bit, mask, sign bit,
scale, offset, range). Packing and unpacking are then one `to_bytes` / struct unpack and a
loop of shift/mask per signal, no dicts, no code generation; tests/bridge/test_fastpack.py
checks them bit-exact against cantools' own encode/decode with hypothesis:

  Unpacker.unpack(data) -> tuple
                                physical values of every signal in DBC order (CRC and Counter
                                included), exactly what cantools' decode(scaling=True,
                                decode_choices=False) returns: raw * scale + offset with the
                                conversion's own scale and offset (ints for identity signals);
                                or of just the signals a receiver named, in its order.
  Packer.pack(counter, values) -> bytes | None
                                the 8 bytes with the alive counter (0..15) and the CRC-8 of
                                bridge.e2e filled in, for the user signals in the packer's
                                order; raw = round((value - offset) / scale) as in cantools.
                                Returns None -- never raises -- when a value is not a plain
                                int/float, not finite, outside its DBC range (narrowed, once at
                                layout time, to the values whose raw value fits the bit field:
                                no raw-range check per value), not an integer for an integer
                                signal, or the counter is not an int 0..15: the
                                caller then takes the checked slow path (bridge.wire), which
                                either accepts the value (e.g. a numpy float) or raises the
                                ValueError naming message, signal, value and range.

Why a packer at all: in one run `python -m bench` measures this packer + E2E against cantools
Message.encode + e2e.protect of the same frame (row "can encode+E2E"); cantools' path costs
more than the 1.5x-of-a-cantools-decode budget of a frame, this one well under it.

Only classic 8-byte frames whose signals are all little-endian (Intel), non-float and not
multiplexed, with CRC at bits 0-7 and Counter at bits 8-11, get a layout; `frame_layout`
returns None for anything else and the wire keeps using cantools for it. No controller import.
"""

from __future__ import annotations

import math
import struct
import sys
from collections.abc import Callable, Sequence
from operator import add
from typing import Any, NamedTuple

import cantools
from cantools.database.conversion import BaseConversion, IdentityConversion

from bridge import e2e


class SignalLayout(NamedTuple):
    """Where one signal sits in the frame and how raw <-> physical converts (read once)."""

    name: str
    start: int
    """Least significant bit in the little-endian 64-bit frame word."""
    mask: int
    """(1 << length) - 1."""
    sign_bit: int
    """1 << (length - 1) for a signed (two's complement) signal, 0 for an unsigned one."""
    scale: Any
    """cantools' own scale object (int for integer conversions, so decode types match)."""
    offset: Any
    """cantools' own offset object."""
    minimum: float
    """Physical minimum; the most negative finite float if the DBC gives none."""
    maximum: float
    """Physical maximum; the largest finite float if the DBC gives none."""
    is_integer: bool
    """Identity conversion: the physical value is the raw integer."""
    raw_min: int
    """Smallest raw value of the bit field."""
    raw_max: int
    """Largest raw value of the bit field."""
    pack_min: float
    """Smallest value the packer accepts: `minimum`, raised (if needed) to the smallest value
    whose raw value fits the bit field (_packable_range)."""
    pack_max: float
    """Largest value the packer accepts: `maximum`, lowered likewise."""


class FrameLayout(NamedTuple):
    """Layout of one supported DBC message: every signal in DBC order (CRC, Counter first)."""

    name: str
    frame_id: int
    signals: tuple[SignalLayout, ...]


def _signal_layout(s: Any) -> SignalLayout | None:
    """Layout of cantools signal `s`, or None if it is big-endian or a float signal."""
    conv = s.conversion  # the numeric conversion under any choice (VAL_) decoration
    conv = BaseConversion.factory(scale=conv.scale, offset=conv.offset, choices=None,
                                  is_float=conv.is_float)
    if s.byte_order != "little_endian" or conv.is_float:
        return None
    # finite bounds: an infinite value then fails the range check and goes the checked way
    lo = float(s.minimum) if s.minimum is not None else -sys.float_info.max
    hi = float(s.maximum) if s.maximum is not None else sys.float_info.max
    half = 1 << (s.length - 1)
    raw_lo, raw_hi = (-half, half - 1) if s.is_signed else (0, (1 << s.length) - 1)
    is_integer = isinstance(conv, IdentityConversion)
    pack_lo, pack_hi = _packable_range(lo, hi, raw_lo, raw_hi, conv.scale, conv.offset,
                                       is_integer)
    return SignalLayout(s.name, s.start, (1 << s.length) - 1, half if s.is_signed else 0,
                        conv.scale, conv.offset, lo, hi, is_integer, raw_lo, raw_hi,
                        pack_lo, pack_hi)


def _packable_range(lo: float, hi: float, raw_lo: int, raw_hi: int, scale: Any, offset: Any,
                    is_integer: bool) -> tuple[float, float]:
    """[pack_lo, pack_hi]: the values of [lo, hi] whose raw value fits [raw_lo, raw_hi].

    The packer's raw value is the value itself (identity) or round((value - offset) / scale),
    a monotonic function of the value, so the values whose raw value fits the bit field form
    one interval: checking each value against it replaces a raw-range check per value. For a
    DBC range that maps inside the bit field (every packaged signal) it is [lo, hi] itself.
    (inf, -inf) if no value fits.
    """
    if is_integer:
        return max(lo, raw_lo), min(hi, raw_hi)
    sign = 1 if scale > 0 else -1

    def side(x: float) -> int:
        """-1 below the bit field, 0 inside, 1 above it, in the order of x (monotonic)."""
        q = (x - offset) / scale
        raw = q if math.isinf(q) else round(q)
        return sign * ((raw > raw_hi) - (raw < raw_lo))

    new_lo = _first_float(lambda x: side(x) >= 0, lo, hi)
    new_hi = -_first_float(lambda y: side(-y) <= 0, -hi, -lo)
    return (new_lo, new_hi) if new_lo <= new_hi else (math.inf, -math.inf)


def _float_key(x: float) -> int:
    """An int that orders like the float x (-0.0 as 0.0): bisection over floats."""
    bits = struct.unpack("<q", struct.pack("<d", x))[0]
    return bits if bits >= 0 else -(bits & 0x7FFF_FFFF_FFFF_FFFF)


def _key_float(key: int) -> float:
    """The float of _float_key value `key`."""
    bits = key if key >= 0 else -key | 1 << 63
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


def _first_float(pred: Callable[[float], bool], lo: float, hi: float) -> float:
    """Smallest float x in [lo, hi] with pred(x) for a pred that is False, then True; inf if
    pred(hi) is False."""
    if pred(lo):
        return lo
    if not pred(hi):
        return math.inf
    a, b = _float_key(lo), _float_key(hi)  # pred False at a, True at b
    while b - a > 1:
        m = (a + b) // 2
        if pred(_key_float(m)):
            b = m
        else:
            a = m
    return _key_float(b)


def frame_layout(m: cantools.database.Message) -> FrameLayout | None:
    """Layout of message `m`, or None if it is not a supported classic frame (module doc)."""
    if m.length != 8 or m.is_multiplexed() or getattr(m, "is_container", False):
        return None
    sigs = []
    for s in m.signals:
        lay = _signal_layout(s)
        if lay is None:
            return None
        sigs.append(lay)
    if len(sigs) < 2 or (sigs[0].name, sigs[0].start, sigs[0].mask) != ("CRC", 0, 0xFF) or \
            (sigs[1].name, sigs[1].start, sigs[1].mask) != ("Counter", 8, 0x0F):
        return None
    return FrameLayout(m.name, m.frame_id, tuple(sigs))


_PLAIN_NUMBERS = (float, int)
"""The value classes a scaled signal packs directly (no subclass: bool, numpy scalars)."""
_U64 = struct.Struct("<Q")
"""The 8 frame bytes as one little-endian 64-bit word."""


class Unpacker:
    """unpack(data) -> physical values of the signals `names` of one message (default: all).

    With no `names`, every signal in DBC order (CRC and Counter first), as cantools decodes
    them; with `names`, just those signals in that order (a receiver picks what it uses once,
    at start-up, instead of unpacking everything and picking per frame). Receivers hold the
    bound method `unpack` (bridge.wire.Wire.unpacker returns it): calling a bound method
    costs less than calling an object's __call__.
    """

    __slots__ = ("name", "names", "_fields", "_offsets", "_sign_bits")

    def __init__(self, layout: FrameLayout, names: Sequence[str] | None = None) -> None:
        """Keep (start, mask, sign bit, scale) and the offsets of the selected signals."""
        by_name = {s.name: s for s in layout.signals}
        picked = tuple(names) if names is not None else tuple(by_name)
        unknown = [n for n in picked if n not in by_name]
        if unknown:
            raise ValueError(f"{layout.name}: names = {unknown!r}: expected signals of "
                             f"{list(by_name)}")
        self.name = layout.name
        self.names = picked
        fields = [by_name[n] for n in picked]
        self._fields = tuple((s.start, s.mask, s.sign_bit, s.scale) for s in fields)
        # the offsets are added (one pass, in C) unless adding each changes nothing
        self._offsets = None if all(_offset_adds_nothing(s.scale, s.offset)
                                    for s in fields) else tuple(s.offset for s in fields)
        self._sign_bits = sum(s.sign_bit << s.start for s in fields)
        """The sign bit of every selected signed signal, at its place in the frame word."""

    def unpack(self, data: bytes | bytearray) -> tuple[Any, ...]:
        """Physical values of the 8 bytes `data` (no E2E check; struct.error if not 8 bytes)."""
        # two's complement, once per frame: with its sign bit flipped, a signed field's raw
        # bits minus its sign bit are its value; an unsigned field has neither (sign_bit 0)
        v = _U64.unpack(data)[0] ^ self._sign_bits
        out = []
        for start, mask, sign_bit, scale in self._fields:
            out.append(((v >> start & mask) - sign_bit) * scale)
        if self._offsets is not None:
            return tuple(map(add, out, self._offsets))
        return tuple(out)


def yields_float(scale: Any, offset: Any) -> bool:
    """True if raw * scale + offset is a float for every int raw: a float scale or offset
    (cantools' own scale and offset objects: ints for integer conversions)."""
    return isinstance(scale, float) or isinstance(offset, float)


def _offset_adds_nothing(scale: Any, offset: Any) -> bool:
    """True if raw * scale + offset is raw * scale itself (value and type) for every int raw.

    A zero offset changes nothing, except that -0.0 + 0 is 0.0 (raw 0 times a negative
    scale) and that a float 0.0 turns an int product into a float.
    """
    return offset == 0 and scale > 0 and (isinstance(scale, float)
                                          or not isinstance(offset, float))


PackFunction = Callable[[int, Sequence[Any]], "bytes | None"]
"""Packer.pack bound to its packer: pack(counter, values) -> frame or None."""


class Packer:
    """pack(counter, values in `order`) -> 8 bytes with counter and CRC, or None (module doc).

    Senders hold the bound method `pack` (bridge.wire.Wire.packer returns it).
    """

    __slots__ = ("name", "order", "_fields", "_count", "_crc", "_crc_id")

    def __init__(self, layout: FrameLayout, order: Sequence[str] | None = None,
                 poly: int = e2e.CRC_POLY) -> None:
        """Pack the user signals of `layout` (all but CRC, Counter) in `order` (default: DBC)."""
        user = {s.name: s for s in layout.signals[2:]}
        names = tuple(order) if order is not None else tuple(user)
        if sorted(names) != sorted(user):
            raise ValueError(f"{layout.name}: order = {list(names)!r}: expected each of "
                             f"{sorted(user)} once")
        self.name = layout.name
        self.order = names
        # the range checked is pack_min..pack_max: a value in it has a raw value that fits
        # the bit field (proved once in _packable_range), so no raw-range check per value
        self._fields = tuple(
            (s.start, s.mask, s.pack_min, s.pack_max, s.scale, s.offset, s.is_integer)
            for s in (user[n] for n in names))
        self._count = len(names)
        self._crc = e2e.crc_function(poly)
        self._crc_id = e2e.crc_of_data_id(layout.frame_id, poly)

    def pack(self, counter: int, values: Sequence[Any]) -> bytes | None:
        """The frame of `values` (one per signal of `order`) with alive `counter`; None if the
        checked path must decide.

        TypeError if the number of values is not len(order) (a caller bug).
        """
        if len(values) != self._count:
            raise TypeError(f"{self.name} packer: {len(values)} values given: expected "
                            f"{self._count} ({', '.join(self.order)})")
        if counter.__class__ is not int or counter >> 4:  # counter >> 4 == 0 iff 0..15
            return None
        word = counter << 8
        i = 0  # values[i] belongs to field i (indexing costs less than a zip per frame)
        for start, mask, lo, hi, scale, offset, is_integer in self._fields:
            value = values[i]
            i += 1
            if is_integer:  # an int, or an integral float (inf and nan are not integral)
                cls = value.__class__
                if cls is int:
                    raw = value
                elif cls is float and value.is_integer():
                    raw = int(value)
                else:
                    return None
                if not lo <= raw <= hi:
                    return None
            elif value.__class__ in _PLAIN_NUMBERS:
                if not lo <= value <= hi:  # also refuses nan and +-inf (finite bounds)
                    return None
                # raw = round((value - offset) / scale) as in cantools (value - 0 is value)
                raw = round((value - offset) / scale if offset else value / scale)
            else:
                return None
            word |= (raw & mask) << start
        # CRC byte (bits 0-7, still 0) over the data ID and frame bytes 1..7 (bridge.e2e)
        return (word | self._crc((word >> 8).to_bytes(7, "little"), self._crc_id)).to_bytes(
            8, "little")
