"""Compiled per-message packers/unpackers for the lockstep hot path, built from the loaded DBC.

cantools stays the source of truth: bridge.wire loads the DBC with cantools and this module turns
each cantools Message into two small generated Python functions (one `int.from_bytes` and a
shift/mask per signal, no dicts), which tests/bridge/test_fastpack.py checks bit-exact against
cantools' own encode/decode with hypothesis:

  unpack(data) -> tuple        physical values of every signal in DBC order (CRC and Counter
                               included), exactly what cantools' decode(scaling=True,
                               decode_choices=False) returns: raw * scale + offset, ints for
                               identity signals.
  pack(counter, *values) -> bytes | None
                               the 8 bytes with the alive counter (0..15) and the CRC-8 of
                               bridge.e2e filled in, for the user signals in the requested
                               order; raw = round((value - offset) / scale) as in cantools.
                               Returns None -- never raises -- when a value is not a plain
                               int/float, not finite, outside its DBC range, not an integer
                               for an integer signal, or the counter is not an int 0..15: the
                               caller then takes the checked slow path (bridge.wire), which
                               either accepts the value (e.g. a numpy float) or raises the
                               ValueError naming message, signal, value and range.

Only classic 8-byte frames whose signals are all little-endian (Intel), non-float and not
multiplexed, with CRC at bits 0-7 and Counter at bits 8-11, are compiled; `compile_message`
returns None for anything else and the wire keeps using cantools for it. No controller import.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cantools
from cantools.database.conversion import (
    BaseConversion,
    IdentityConversion,
    LinearConversion,
)

from bridge import e2e

Packer = Callable[..., bytes | None]
"""pack(counter, *values) -> 8 bytes, or None when the checked slow path must decide."""
Unpacker = Callable[[bytes | bytearray], tuple[Any, ...]]
"""unpack(data) -> physical values of every signal of the message, in DBC order."""


@dataclass(frozen=True, slots=True)
class _Sig:
    name: str
    start: int
    length: int
    signed: bool
    conversion: BaseConversion  # without choices
    minimum: float
    maximum: float


def _base_conversion(conv: BaseConversion) -> BaseConversion:
    """The numeric conversion under a signal's (possibly choice-decorated) conversion."""
    return BaseConversion.factory(scale=conv.scale, offset=conv.offset, choices=None,
                                  is_float=conv.is_float)


def _signals(m: cantools.database.Message) -> list[_Sig] | None:
    if m.length != 8 or m.is_multiplexed() or getattr(m, "is_container", False):
        return None
    out = []
    for s in m.signals:
        if s.byte_order != "little_endian" or s.conversion.is_float:
            return None
        out.append(_Sig(s.name, s.start, s.length, s.is_signed, _base_conversion(s.conversion),
                        float(s.minimum) if s.minimum is not None else -math.inf,
                        float(s.maximum) if s.maximum is not None else math.inf))
    if len(out) < 2 or (out[0].name, out[0].start, out[0].length) != ("CRC", 0, 8) or \
            (out[1].name, out[1].start, out[1].length) != ("Counter", 8, 4):
        return None
    return out


def _raw_bounds(sig: _Sig) -> tuple[int, int]:
    if sig.signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def compile_unpacker(m: cantools.database.Message) -> Unpacker | None:
    """Generated decoder of message `m` (see module docstring); None if `m` is not supported."""
    sigs = _signals(m)
    if sigs is None:
        return None
    ns: dict[str, Any] = {}
    items = []
    for i, s in enumerate(sigs):
        mask = (1 << s.length) - 1
        raw = f"(v >> {s.start} & {mask:#x})" if s.start else f"(v & {mask:#x})"
        if s.signed:
            half = 1 << (s.length - 1)
            raw = f"(({raw} ^ {half:#x}) - {half:#x})"
        conv = s.conversion
        if isinstance(conv, IdentityConversion):
            items.append(raw)
            continue
        ns[f"s{i}"], ns[f"o{i}"] = conv.scale, conv.offset
        # cantools: raw * scale + offset; "+ 0" is exact to drop when scale > 0 (no -0.0)
        if conv.offset == 0 and conv.scale > 0:
            items.append(f"{raw} * s{i}")
        else:
            items.append(f"{raw} * s{i} + o{i}")
    src = ("def unpack(data):\n"
           "    v = int.from_bytes(data, 'little')\n"
           f"    return ({', '.join(items)},)\n")
    exec(compile(src, f"<unpack {m.name}>", "exec"), ns)  # noqa: S102 - generated from the DBC
    return ns["unpack"]


def compile_packer(m: cantools.database.Message, order: Sequence[str] | None = None,
                   poly: int = e2e.CRC_POLY) -> Packer | None:
    """Generated encoder of message `m`: pack(counter, *values in `order`) -> bytes | None.

    `order` lists every user signal (all but CRC and Counter) once; default DBC order.
    None if `m` is not supported (the caller keeps cantools for it).
    """
    sigs = _signals(m)
    if sigs is None:
        return None
    user = {s.name: s for s in sigs[2:]}
    names = list(order) if order is not None else list(user)
    if sorted(names) != sorted(user):
        raise ValueError(f"{m.name}: order = {names!r}: expected each of {sorted(user)} once")
    table = e2e.crc_table(poly)
    ns: dict[str, Any] = {"T": table, "C0": e2e.crc_start(m.frame_id, poly),
                          "XO": e2e.CRC_XOR_OUT, "isfinite": math.isfinite,
                          "int_": int, "float_": float}
    args = [f"a{i}" for i in range(len(names))]
    body = ["    if counter.__class__ is not int_ or not 0 <= counter <= 15:",
            "        return None"]
    terms = ["counter << 8"]
    for i, name in enumerate(names):
        s = user[name]
        a = f"a{i}"
        lo, hi = s.minimum, s.maximum
        ns[f"lo{i}"], ns[f"hi{i}"] = lo, hi
        conv = s.conversion
        raw_lo, raw_hi = _raw_bounds(s)
        infinite = math.isinf(lo) or math.isinf(hi)
        if isinstance(conv, IdentityConversion):  # integer signal: int, or an integral float
            body += [f"    t = {a}.__class__",
                     "    if t is int_:",
                     f"        r{i} = {a}",
                     "    elif t is float_ and " + (f"isfinite({a}) and " if infinite else "")
                     + f"{a}.is_integer():",
                     f"        r{i} = int_({a})",
                     "    else:",
                     "        return None",
                     f"    if not lo{i} <= r{i} <= hi{i}:",
                     "        return None"]
            fits = not infinite and raw_lo <= math.ceil(lo) and math.floor(hi) <= raw_hi
        else:
            body += [f"    t = {a}.__class__",
                     "    if t is int_:",
                     f"        {a} = float_({a})",
                     "    elif t is not float_:",
                     "        return None",
                     f"    if not lo{i} <= {a} <= hi{i}" + (f" or not isfinite({a})"
                                                          if infinite else "") + ":",
                     "        return None"]
            if isinstance(conv, LinearConversion):
                ns[f"s{i}"], ns[f"o{i}"] = conv.scale, conv.offset
                body.append(f"    r{i} = round(({a} - o{i}) / s{i})")  # as cantools
            else:
                ns[f"f{i}"] = conv.numeric_scaled_to_raw
                body.append(f"    r{i} = f{i}({a})")
            fits = False
            if not infinite:
                ends = sorted((conv.numeric_scaled_to_raw(lo), conv.numeric_scaled_to_raw(hi)))
                fits = raw_lo <= ends[0] and ends[1] <= raw_hi  # rounding is monotonic
        if not fits:
            body += [f"    if not {raw_lo} <= r{i} <= {raw_hi}:", "        return None"]
        mask = (1 << s.length) - 1
        r = f"(r{i} & {mask:#x})" if s.signed else f"r{i}"
        terms.append(f"{r} << {s.start}" if s.start else r)
    crc = "C0"
    for k in range(1, 8):
        crc = f"T[{crc} ^ b[{k}]]"
    body += [f"    b = ({' | '.join(terms)}).to_bytes(8, 'little')",
             f"    return bytes(({crc} ^ XO,)) + b[1:]"]
    src = f"def pack(counter, {', '.join(args)}):\n" + "\n".join(body) + "\n"
    exec(compile(src, f"<pack {m.name}>", "exec"), ns)  # noqa: S102 - generated from the DBC
    pack = ns["pack"]
    pack.__doc__ = f"Encode {m.name}: pack(counter, {', '.join(names)}) -> 8 bytes | None."
    return pack
