"""End-to-end protection of CAN frames, in the spirit of AUTOSAR E2E Profiles 1 and 2.

Frame layout (every dockpilot frame, DLC 8)::

    byte 0      CRC-8 (see below)
    byte 1      bits 0..3: alive counter 0..15, bits 4..7: payload
    bytes 2..7  payload

CRC (default): CRC-8H2F -- polynomial 0x2F (x^8 + x^5 + x^3 + x^2 + x + 1), init 0xFF,
xor-out 0xFF, no reflection (check value of b"123456789" is 0xDF). This is the CRC of the
AUTOSAR CRC library's Crc_CalculateCRC8H2F, the one AUTOSAR E2E Profile 2 uses (CRC-8/AUTOSAR
in the CRC catalogue; frames are checked with fastcrc's C code, see `crc_function`). The CRC
covers the 2-byte data ID -- the 11-bit CAN ID, low byte first then high byte (like Profile 1's
"DATAID_BOTH"; Profile 2 would instead pick one data ID byte per counter value) -- followed by
bytes 1..7 of the frame, i.e. everything but the CRC byte itself. Init 0xFF also makes an
all-zero frame invalid.

Detection power (measured exhaustively in tests/bridge/test_e2e.py over the 64 frame bits):
every 1-, 2- and 3-bit error is detected (0x2F has Hamming distance 4 at this length), so a
frame with up to 3 flipped bits never reaches the application. A random frame passes any
8-bit CRC with probability 1/256; that residual is inherent (tests/bridge/test_robustness.py).

Alternative: CRC-8 SAE J1850 -- poly 0x1D, init 0xFF, xor-out 0xFF (check value 0x4B), the
plain J1850 parameterisation of the AUTOSAR Crc_CalculateCRC8 -- is selectable with
`poly=CRC_POLY_J1850` (0x1D) at both ends. It detects every 1- and 2-bit error, but 0x1D is
primitive (Hamming distance 3 here): 198 of the 41,664 3-bit patterns (0.48 %) pass it.

Alive counter: 4 bits, 0..15, +1 per frame and message, 15 wraps to 0 (unlike
Profile 1 we use the value 15 too). The receiver compares each frame's counter
with the last *accepted* one, delta = (received - last) mod 16:

    delta == 0                         REPEATED        (duplicate / stuck sender)
    delta == 1                         OK
    2 <= delta <= MaxDeltaCounter      OK_SOME_LOST    (up to MaxDeltaCounter - 1 lost)
    otherwise                          WRONG_SEQUENCE  (old / reordered / replayed frame,
                                                        or more than MaxDeltaCounter - 1 lost)

MaxDeltaCounter (`max_delta_counter`, AUTOSAR's MaxDeltaCounterInit) is configurable, 1..15;
the default MAX_DELTA_COUNTER = 7 accepts up to 6 consecutive lost frames (at 20 % random
loss a run of 7 has probability 1.3e-5 per frame) and still recognises every frame up to 8
positions old as WRONG_SEQUENCE (delta 8..15). A 4-bit counter cannot tell a frame k
positions old from 16 - k lost frames; the window splits the 15 non-zero deltas between the
two, and E2E is protection against faults, not against an attacker.

A rejected frame never moves the reference: a WRONG_SEQUENCE frame (an old or reordered
frame) does not resynchronise the receiver, so the next good frame is judged against the
last accepted one (a lost-frame gap or a late old frame costs no good frame), and a second
copy of an old frame is REPEATED. The WRONG_SEQUENCE frame is remembered as a
resynchronisation candidate instead: a following frame within MaxDeltaCounter of it (and not
of the last accepted one) is accepted as OK_SOME_LOST and becomes the reference. That is the
recovery after a gap of more than MaxDeltaCounter - 1 lost frames or a sender restart (one
frame is lost; like Profile 1's SyncCounter with one frame). Two frames in forward order are
needed to move the reference, so a single replayed or late frame never does.

Time-aware tolerance (optional): AUTOSAR E2E Profile 1 raises the allowed delta by one for
every receive cycle that brought no new data, so a long gap is not mistaken for an old frame.
Given each data ID's nominal cycle time (`cycle_times_s`, the DBC's GenMsgCycleTime) and the
frames' receive times (`check(..., t_s)`), a counter step larger than MaxDeltaCounter is
accepted (OK_SOME_LOST) when the time since the last accepted frame explains it: delta <=
elapsed / cycle + LATE_SLACK_CYCLES. An old or reordered frame arrives right after newer
ones, so the elapsed time does not explain its large step: still WRONG_SEQUENCE. Without a
receive time the rule is the counter window alone. The first frame
of a message after start or reset is OK. Only OK and OK_SOME_LOST frames carry data to the
application (ACCEPTED); every class is counted.

No controller import: firmware_sim uses this module too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from enum import IntEnum

import fastcrc.crc8

CRC_POLY_H2F = 0x2F
"""CRC-8H2F generator polynomial (AUTOSAR E2E Profile 2), without the x^8 term."""
CRC_POLY_J1850 = 0x1D
"""CRC-8 SAE J1850 generator polynomial, without the x^8 term (selectable alternative)."""
CRC_POLY = CRC_POLY_H2F
"""Default generator polynomial of every frame: CRC-8H2F."""
CRC_INIT = 0xFF
"""CRC start value (both CRC-8H2F and SAE J1850)."""
CRC_XOR_OUT = 0xFF
"""Final xor value (both CRC-8H2F and SAE J1850)."""
COUNTER_MODULO = 16
"""Alive counter range: 0..15, wraps to 0."""
MAX_DELTA_COUNTER = 7
"""Default MaxDeltaCounter: largest counter step accepted (OK_SOME_LOST), up to 6 frames lost;
steps 8..15 (frames up to 8 positions old) are WRONG_SEQUENCE."""
LATE_SLACK_CYCLES = 0.5
"""Receive-time jitter [cycles] allowed when the elapsed time explains a counter step."""
CRC_BYTE = 0
"""Index of the CRC byte in the frame."""
COUNTER_BYTE = 1
"""Index of the byte whose low nibble holds the alive counter."""


class E2EStatus(IntEnum):
    """Classification of one received frame by E2EReceiver."""

    OK = 0
    REPEATED = 1
    WRONG_SEQUENCE = 2
    OK_SOME_LOST = 3
    CRC_ERROR = 4
    WRONG_LENGTH = 5
    UNKNOWN_ID = 6


ACCEPTED = frozenset({E2EStatus.OK, E2EStatus.OK_SOME_LOST})
"""Statuses whose frames may be delivered to the application."""


def _make_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLES: dict[int, tuple[int, ...]] = {
    p: _make_table(p) for p in (CRC_POLY_H2F, CRC_POLY_J1850)}


def crc_table(poly: int = CRC_POLY) -> tuple[int, ...]:
    """The 256-entry lookup table of CRC-8 polynomial `poly` (MSB first, no reflection)."""
    table = _TABLES.get(poly)
    if table is None:
        if not isinstance(poly, int) or not 0 < poly < 256:
            raise ValueError(f"poly = {poly!r}: expected an 8-bit polynomial 1..255")
        table = _TABLES[poly] = _make_table(poly)
    return table


_table = crc_table


def crc8(data: bytes | bytearray | Iterable[int], poly: int = CRC_POLY,
         init: int = CRC_INIT, xor_out: int = CRC_XOR_OUT) -> int:
    """CRC-8 of `data` (default CRC-8H2F: poly 0x2F, init 0xFF, xor-out 0xFF); 0..255."""
    table = _table(poly)
    crc = init
    for b in data:
        crc = table[crc ^ b]
    return crc ^ xor_out


def crc_start(data_id: int, poly: int = CRC_POLY) -> int:
    """CRC register after the 2 data ID bytes (low, high) of `data_id`; before xor-out."""
    table = _table(poly)
    return table[table[CRC_INIT ^ (data_id & 0xFF)] ^ ((data_id >> 8) & 0xFF)]


CrcFunction = Callable[[bytes | bytearray, int], int]
"""crc(data, crc_before) -> CRC-8 of the bytes before `data` followed by `data`, given the
CRC-8 `crc_before` of those earlier bytes (xor-out applied, as crc8 returns it)."""

_FASTCRC: dict[int, CrcFunction] = {
    CRC_POLY_H2F: fastcrc.crc8.autosar,  # CRC-8/AUTOSAR = CRC-8H2F: 0x2F, init/xor-out 0xFF
    CRC_POLY_J1850: fastcrc.crc8.sae_j1850,  # CRC-8/SAE-J1850: 0x1D, init/xor-out 0xFF
}


def crc_function(poly: int = CRC_POLY) -> CrcFunction:
    """The CrcFunction of polynomial `poly` (init and xor-out 0xFF): fastcrc's C code for
    CRC-8H2F and SAE J1850, the lookup-table loop of crc8 for any other 8-bit polynomial."""
    fast = _FASTCRC.get(poly)
    if fast is not None:
        return fast
    table = crc_table(poly)

    def crc_continued(data: bytes | bytearray, crc_before: int) -> int:
        crc = crc_before ^ CRC_XOR_OUT
        for b in data:
            crc = table[crc ^ b]
        return crc ^ CRC_XOR_OUT

    return crc_continued


def crc_of_data_id(data_id: int, poly: int = CRC_POLY) -> int:
    """CRC-8 of the 2 data ID bytes alone (low, high): the `crc_before` of a frame's bytes."""
    return crc_start(data_id, poly) ^ CRC_XOR_OUT


def compute_crc(data_id: int, frame: bytes | bytearray, poly: int = CRC_POLY) -> int:
    """CRC byte of an 8-byte frame: CRC-8 over data ID (low, high byte) + frame[1:]."""
    return crc_function(poly)(frame[1:], crc_of_data_id(data_id, poly))


def read_counter(frame: bytes | bytearray) -> int:
    """Alive counter (0..15) of a frame: low nibble of byte 1."""
    return frame[COUNTER_BYTE] & 0x0F


def protect(data_id: int, frame: bytes | bytearray, counter: int,
            poly: int = CRC_POLY) -> bytes:
    """Return `frame` with the alive counter (0..15) written and the CRC byte filled in."""
    if not isinstance(counter, int) or not 0 <= counter < COUNTER_MODULO:
        raise ValueError(f"counter = {counter!r}: expected an int 0..{COUNTER_MODULO - 1}")
    if len(frame) < 2:
        raise ValueError(f"frame length = {len(frame)}: expected at least 2 bytes (CRC, counter)")
    if not 0 <= data_id <= 0xFFFF:
        raise ValueError(f"data_id = {data_id!r}: expected 0..0xFFFF (the CAN ID)")
    buf = bytearray(frame)
    buf[COUNTER_BYTE] = (buf[COUNTER_BYTE] & 0xF0) | counter
    buf[CRC_BYTE] = compute_crc(data_id, buf, poly)
    return bytes(buf)


class E2ESender:
    """Per-data-ID alive counters of a transmitter: 0, 1, ..., 15, 0, ... for each message."""

    def __init__(self, poly: int = CRC_POLY) -> None:
        """Start every counter at 0; `poly` must match the receiver's."""
        self._next: dict[int, int] = {}
        self._poly = poly

    def next_counter(self, data_id: int) -> int:
        """Counter (0..15) for the next frame of `data_id`, advancing it."""
        c = self._next.get(data_id, 0)
        self._next[data_id] = (c + 1) % COUNTER_MODULO
        return c

    def protect(self, data_id: int, frame: bytes | bytearray) -> bytes:
        """Fill in the next counter and the CRC of `frame` for `data_id`."""
        return protect(data_id, frame, self.next_counter(data_id), self._poly)


class _IdState:
    """Configuration, counter state and counts of one data ID of an E2EReceiver."""

    __slots__ = ("length", "crc_id", "cycle_s", "counts", "last", "candidate", "last_t")

    def __init__(self, length: int, crc_id: int, cycle_s: float | None,
                 counts: dict[E2EStatus, int]) -> None:
        """Expect frames of `length` bytes; no counter seen yet."""
        self.length = length
        """Expected frame length [bytes]."""
        self.crc_id = crc_id
        """CRC-8 of the data ID bytes (crc_of_data_id), where the frame's CRC continues."""
        self.cycle_s = cycle_s
        """Nominal cycle time [s] (time-aware tolerance), None if not given."""
        self.counts = counts
        """Frames seen per status (the receiver's counts_by_id entry)."""
        self.last: int | None = None
        """Counter of the last accepted frame (the reference), None after start or reset."""
        self.candidate: int | None = None
        """Counter of the newest WRONG_SEQUENCE frame (resynchronisation candidate)."""
        self.last_t: float | None = None
        """Receive time [s] of the last accepted frame that had one."""

    def reset(self) -> None:
        """Forget the counter state: the next frame is OK."""
        self.last = self.candidate = self.last_t = None


class E2EReceiver:
    """Classifies received frames (E2EStatus) per data ID and counts every class.

    `expected_lengths` maps each known data ID (CAN ID) to its frame length [bytes];
    any other ID is UNKNOWN_ID. State is per data ID; see the module docstring.
    """

    def __init__(self, expected_lengths: Mapping[int, int],
                 max_delta_counter: int = MAX_DELTA_COUNTER, poly: int = CRC_POLY,
                 cycle_times_s: Mapping[int, float] | None = None) -> None:
        """Configure known IDs/lengths, the largest accepted counter step (1..15) and the
        nominal cycle time [s] per ID (the time-aware tolerance; none: counter rule only)."""
        if not 1 <= max_delta_counter < COUNTER_MODULO:
            raise ValueError(f"max_delta_counter = {max_delta_counter!r}: "
                             f"expected 1..{COUNTER_MODULO - 1}")
        for data_id, length in expected_lengths.items():
            if not 2 <= length <= 8:
                raise ValueError(f"expected_lengths[{data_id:#x}] = {length!r}: expected 2..8")
        cycles = dict(cycle_times_s or {})
        for data_id, cycle in cycles.items():
            if not (isinstance(cycle, int | float) and cycle > 0 and math.isfinite(cycle)):
                raise ValueError(f"cycle_times_s[{data_id:#x}] = {cycle!r}: expected > 0 s")
        self._lengths = dict(expected_lengths)
        self._max_delta = max_delta_counter
        self._poly = poly
        self._crc = crc_function(poly)
        self.counts: dict[E2EStatus, int] = {s: 0 for s in E2EStatus}
        """Frames seen per status since construction."""
        self.counts_by_id: dict[int, dict[E2EStatus, int]] = {
            i: {s: 0 for s in E2EStatus} for i in self._lengths}
        """Frames seen per known data ID and status (UNKNOWN_ID frames only in `counts`)."""
        self._ids = {i: _IdState(n, crc_of_data_id(i, poly), cycles.get(i),
                                 self.counts_by_id[i])
                     for i, n in self._lengths.items()}

    @property
    def known_ids(self) -> frozenset[int]:
        """The data IDs this receiver accepts."""
        return frozenset(self._lengths)

    def reset(self, data_id: int | None = None) -> None:
        """Forget the last counter of `data_id` (or of all IDs): the next frame is OK."""
        if data_id is None:
            for state in self._ids.values():
                state.reset()
        else:
            state = self._ids.get(data_id)
            if state is not None:
                state.reset()

    def check(self, data_id: int, frame: bytes | bytearray,
              t_s: float | None = None) -> E2EStatus:
        """Classify one frame (received at t_s [s], optional), update the counter state and
        the counts; never raises."""
        state = self._ids.get(data_id)
        if state is None:
            self.counts[_UNKNOWN_ID] += 1
            return _UNKNOWN_ID
        if len(frame) != state.length:
            status = _WRONG_LENGTH
        elif frame[0] != self._crc(frame[1:], state.crc_id):
            status = _CRC_ERROR
        else:  # CRC-valid: the alive counter decides; only an accepted frame moves the reference
            counter = frame[1] & 0x0F
            last = state.last
            delta = 1 if last is None else (counter - last) % COUNTER_MODULO  # first frame: OK
            status = _OK if delta == 1 else self._step_status(state, counter, delta, t_s)
            if status is _OK or status is _OK_SOME_LOST:
                state.last = counter
                state.candidate = None
                if t_s is not None:
                    state.last_t = t_s
        self.counts[status] += 1
        state.counts[status] += 1
        return status

    def _step_status(self, state: _IdState, counter: int, delta: int,
                     t_s: float | None) -> E2EStatus:
        """Status of a CRC-valid frame whose counter is `delta` (not 1) past the reference;
        a WRONG_SEQUENCE frame becomes the resynchronisation candidate."""
        if delta == 0:
            return _REPEATED
        if delta <= self._max_delta or self._gap_explains(state, delta, t_s):
            return _OK_SOME_LOST
        cand = state.candidate
        step = COUNTER_MODULO if cand is None else (counter - cand) % COUNTER_MODULO
        if step == 0:
            return _REPEATED  # a copy of the previous (rejected) frame
        if step > self._max_delta:
            state.candidate = counter
            return _WRONG_SEQUENCE
        return _OK_SOME_LOST  # in sequence after the candidate: resynchronised

    @staticmethod
    def _gap_explains(state: _IdState, delta: int, t_s: float | None) -> bool:
        """True if the time since the last accepted frame covers a counter step of delta."""
        cycle = state.cycle_s
        t_last = state.last_t
        if t_s is None or cycle is None or t_last is None:
            return False
        return delta <= (t_s - t_last) / cycle + LATE_SLACK_CYCLES


_OK = E2EStatus.OK
_REPEATED = E2EStatus.REPEATED
_WRONG_SEQUENCE = E2EStatus.WRONG_SEQUENCE
_OK_SOME_LOST = E2EStatus.OK_SOME_LOST
_CRC_ERROR = E2EStatus.CRC_ERROR
_WRONG_LENGTH = E2EStatus.WRONG_LENGTH
_UNKNOWN_ID = E2EStatus.UNKNOWN_ID
