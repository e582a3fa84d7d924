"""E2E protection: CRC-8H2F (default) and SAE J1850, alive counter, receiver, error detection."""

from __future__ import annotations

import itertools
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge import e2e
from bridge.e2e import ACCEPTED, E2EReceiver, E2ESender, E2EStatus, compute_crc, crc8, protect

ID = 0x200


def frame(counter: int, payload: bytes = b"\x00\x11\x22\x33\x44\x55\x66", data_id: int = ID,
          poly: int = e2e.CRC_POLY) -> bytes:
    """A protected 8-byte frame with the given counter."""
    return protect(data_id, b"\x00" + payload, counter, poly)


def test_default_crc_is_crc8h2f_with_its_check_value() -> None:
    # AUTOSAR CRC-8H2F (CRC-8/AUTOSAR in the catalogue): poly 0x2F, init 0xFF, xorout 0xFF
    assert e2e.CRC_POLY == e2e.CRC_POLY_H2F == 0x2F
    assert crc8(b"123456789") == 0xDF
    assert crc8(b"") == 0x00  # init ^ xorout


def test_crc8_sae_j1850_alternative_check_value() -> None:
    # CRC-8/SAE-J1850 catalogue check value (poly 0x1D, init 0xFF, xorout 0xFF)
    assert crc8(b"123456789", poly=e2e.CRC_POLY_J1850) == 0x4B
    assert crc8(b"", poly=e2e.CRC_POLY_J1850) == 0x00


@pytest.mark.parametrize("poly", [e2e.CRC_POLY_H2F, e2e.CRC_POLY_J1850])
def test_receiver_unrolled_crc_equals_the_reference_for_every_length(poly: int) -> None:
    rnd = random.Random(poly)
    for length in range(2, 9):
        r = E2EReceiver({ID: length}, poly=poly)
        for c in range(16):
            body = bytearray(rnd.randbytes(length))
            body[1] = (body[1] & 0xF0) | c
            body[0] = crc8(bytes([ID & 0xFF, ID >> 8]) + bytes(body[1:]), poly=poly)
            assert r.check(ID, bytes(body)) is E2EStatus.OK
            body[0] ^= 1
            assert r.check(ID, bytes(body)) is E2EStatus.CRC_ERROR


def test_crc_covers_data_id_low_byte_first_and_payload_without_crc_byte() -> None:
    f = bytearray(frame(5))
    assert f[0] == crc8(bytes([ID & 0xFF, ID >> 8]) + bytes(f[1:]))
    fj = frame(5, poly=e2e.CRC_POLY_J1850)
    assert fj[0] == crc8(bytes([ID & 0xFF, ID >> 8]) + fj[1:], poly=e2e.CRC_POLY_J1850)
    assert fj[0] != f[0]
    assert f[0] != compute_crc(0x210, f)  # same payload under another ID fails
    f[0] ^= 0xFF  # the CRC byte itself is not an input
    assert compute_crc(ID, f) == compute_crc(ID, frame(5))


def test_protect_writes_counter_in_low_nibble_and_keeps_high_nibble() -> None:
    f = protect(ID, b"\x00\xA0" + bytes(6), 7)
    assert f[1] == 0xA7 and e2e.read_counter(f) == 7


@pytest.mark.parametrize("bad", [-1, 16, 3.0, None])
def test_protect_refuses_bad_counter(bad: object) -> None:
    with pytest.raises(ValueError, match="counter"):
        protect(ID, bytes(8), bad)  # type: ignore[arg-type]


def test_sender_counters_wrap_per_id() -> None:
    s = E2ESender()
    seq = [s.next_counter(ID) for _ in range(33)]
    assert seq == [i % 16 for i in range(33)]
    assert s.next_counter(0x210) == 0  # independent per data ID
    assert e2e.read_counter(s.protect(0x210, bytes(8))) == 1


def test_receiver_classification_table() -> None:
    r = E2EReceiver({ID: 8})
    assert e2e.MAX_DELTA_COUNTER == 7
    assert r.check(ID, frame(3)) is E2EStatus.OK  # first frame
    assert r.check(ID, frame(4)) is E2EStatus.OK
    assert r.check(ID, frame(4)) is E2EStatus.REPEATED
    assert r.check(ID, frame(6)) is E2EStatus.OK_SOME_LOST  # 1 lost
    assert r.check(ID, frame(13)) is E2EStatus.OK_SOME_LOST  # 6 lost: still accepted
    assert r.check(ID, frame(5)) is E2EStatus.WRONG_SEQUENCE  # 7 lost: too many
    assert r.check(ID, frame(6)) is E2EStatus.OK_SOME_LOST  # in sequence after 5: resync
    assert r.check(ID, frame(7)) is E2EStatus.OK
    assert r.check(ID, frame(15)) is E2EStatus.WRONG_SEQUENCE  # 8 positions old (= 8 steps)
    assert r.check(ID, frame(8)) is E2EStatus.OK  # judged against 7, not the rejected 15
    assert r.check(ID, frame(7)) is E2EStatus.WRONG_SEQUENCE  # old frame (reordered)
    assert r.check(ID, frame(7)) is E2EStatus.REPEATED  # its duplicate
    bad = bytearray(frame(0))
    bad[3] ^= 0x10
    assert r.check(ID, bytes(bad)) is E2EStatus.CRC_ERROR
    assert r.check(ID, frame(0)[:7]) is E2EStatus.WRONG_LENGTH
    assert r.check(0x7FF, frame(0)) is E2EStatus.UNKNOWN_ID
    assert r.counts == {E2EStatus.OK: 4, E2EStatus.REPEATED: 2, E2EStatus.OK_SOME_LOST: 3,
                        E2EStatus.WRONG_SEQUENCE: 3, E2EStatus.CRC_ERROR: 1,
                        E2EStatus.WRONG_LENGTH: 1, E2EStatus.UNKNOWN_ID: 1}
    assert sum(r.counts_by_id[ID].values()) == 14
    r.reset()
    assert r.check(ID, frame(9)) is E2EStatus.OK


@pytest.mark.parametrize("max_delta", [3, 7, 12])
def test_a_gap_of_k_lost_frames_is_accepted_up_to_max_delta_counter(max_delta: int) -> None:
    """k lost frames: OK_SOME_LOST for k < MaxDeltaCounter, and the frame after the gap is
    accepted (never rejected because of the gap); beyond it WRONG_SEQUENCE, then resync."""
    for lost in range(1, 14):  # 14, 15 lost: the frame after lands on delta 0 (wrap)
        r = E2EReceiver({ID: 8}, max_delta_counter=max_delta)
        assert r.check(ID, frame(0)) is E2EStatus.OK
        after = (lost + 1) % 16
        got = r.check(ID, frame(after))
        nxt = r.check(ID, frame((after + 1) % 16))
        if lost + 1 <= max_delta:
            assert (got, nxt) == (E2EStatus.OK_SOME_LOST, E2EStatus.OK)
        else:
            assert (got, nxt) == (E2EStatus.WRONG_SEQUENCE, E2EStatus.OK_SOME_LOST)
        assert r.check(ID, frame((after + 2) % 16)) is E2EStatus.OK


@pytest.mark.parametrize("max_delta", [3, 7, 12])
def test_repeats_and_old_frames_are_rejected_and_do_not_move_the_reference(
        max_delta: int) -> None:
    """A repeat is REPEATED; a frame up to 15 - MaxDeltaCounter positions old is
    WRONG_SEQUENCE, its copies REPEATED; the next fresh frame is OK."""
    for age in range(1, 16 - max_delta):
        r = E2EReceiver({ID: 8}, max_delta_counter=max_delta)
        for c in range(16):
            r.check(ID, frame(c))
        assert r.check(ID, frame(15)) is E2EStatus.REPEATED
        old = (15 - age) % 16
        assert r.check(ID, frame(old)) is E2EStatus.WRONG_SEQUENCE
        assert r.check(ID, frame(old)) is E2EStatus.REPEATED
        assert r.check(ID, frame(0)) is E2EStatus.OK
        assert r.counts[E2EStatus.WRONG_SEQUENCE] == 1
        assert r.counts[E2EStatus.REPEATED] == 2


@pytest.mark.parametrize("lost", [1, 6, 7, 10, 13])
def test_with_receive_times_a_gap_the_elapsed_time_explains_is_accepted(lost: int) -> None:
    """Time-aware tolerance (Profile 1's MaxDeltaCounter growing per empty cycle): k lost
    frames of a 10 ms message, the next one arriving (k + 1) cycles later, is OK_SOME_LOST
    whatever k; a frame one position old arriving right after is still WRONG_SEQUENCE."""
    r = E2EReceiver({ID: 8}, cycle_times_s={ID: 0.01})
    for c in range(3):
        assert r.check(ID, frame(c), 0.01 * c) in ACCEPTED
    t = 0.02 + 0.01 * (lost + 1)
    after = (2 + lost + 1) % 16
    assert r.check(ID, frame(after), t) is E2EStatus.OK_SOME_LOST
    assert r.check(ID, frame((after - 1) % 16), t + 0.001) is E2EStatus.WRONG_SEQUENCE
    assert r.check(ID, frame((after + 1) % 16), t + 0.01) is E2EStatus.OK
    # without receive times the counter window alone decides
    plain = E2EReceiver({ID: 8}, cycle_times_s={ID: 0.01})
    for c in range(3):
        plain.check(ID, frame(c))
    want = E2EStatus.OK_SOME_LOST if lost + 1 <= e2e.MAX_DELTA_COUNTER else (
        E2EStatus.WRONG_SEQUENCE)
    assert plain.check(ID, frame(after)) is want


def test_cycle_time_errors_name_the_id() -> None:
    with pytest.raises(ValueError, match=r"cycle_times_s\[0x200\] = 0"):
        E2EReceiver({ID: 8}, cycle_times_s={ID: 0})


def _model(steps: list[int], max_delta: int) -> list[E2EStatus]:
    """Reference of the counter rule: judged against the last accepted counter; a rejected
    frame is only a resynchronisation candidate (see bridge/e2e.py)."""
    out = []
    last, cand, c = 0, None, 0
    for step in steps:
        c = (c + step) % 16
        d = (c - last) % 16
        if d == 0:
            out.append(E2EStatus.REPEATED)
        elif d <= max_delta:
            out.append(E2EStatus.OK if d == 1 else E2EStatus.OK_SOME_LOST)
            last, cand = c, None
        elif cand is not None and (c - cand) % 16 == 0:
            out.append(E2EStatus.REPEATED)
        elif cand is not None and (c - cand) % 16 <= max_delta:
            out.append(E2EStatus.OK_SOME_LOST)
            last, cand = c, None
        else:
            out.append(E2EStatus.WRONG_SEQUENCE)
            cand = c
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 15), min_size=1, max_size=60),
       st.integers(1, 15))
def test_receiver_follows_the_counter_rule(steps: list[int], max_delta: int) -> None:
    """Property: status depends only on the counter's step from the last accepted frame (and
    from a pending candidate); only accepted frames move the reference."""
    r = E2EReceiver({ID: 8}, max_delta_counter=max_delta)
    c = 0
    assert r.check(ID, frame(c)) is E2EStatus.OK
    got = []
    for step in steps:
        c = (c + step) % 16
        got.append(r.check(ID, frame(c)))
    assert got == _model(steps, max_delta)
    assert sum(r.counts.values()) == len(steps) + 1


def _flip(f: bytes, bits: tuple[int, ...]) -> bytes:
    b = bytearray(f)
    for bit in bits:
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


def _undetected(poly: int, weight: int) -> int:
    """Count weight-`weight` error patterns (of 64 frame bits) that pass the receiver's CRC."""
    rnd = random.Random(weight)
    payload = bytes(rnd.randrange(256) for _ in range(7))
    good = frame(5, payload, poly=poly)
    n = 0
    for bits in itertools.combinations(range(64), weight):
        r = E2EReceiver({ID: 8}, poly=poly)
        if r.check(ID, _flip(good, bits)) is not E2EStatus.CRC_ERROR:
            n += 1
    return n


def test_default_crc_detects_every_1_2_and_3_bit_error_exhaustively() -> None:
    """CRC-8H2F (0x2F): Hamming distance 4 over the 64 frame bits; all 64 + 2016 + 41,664
    patterns of weight 1..3 are CRC_ERROR. Documented in bridge/e2e.py."""
    assert _undetected(e2e.CRC_POLY, 1) == 0  # all 64
    assert _undetected(e2e.CRC_POLY, 2) == 0  # all 2016
    assert _undetected(e2e.CRC_POLY, 3) == 0  # all 41,664


def test_j1850_alternative_detects_1_and_2_bit_errors_and_misses_198_triples() -> None:
    """J1850 (primitive poly, Hamming distance 3) detects all 1- and 2-bit errors and misses
    198 of the 41,664 3-bit patterns (0.48 %): why it is not the default."""
    assert _undetected(e2e.CRC_POLY_J1850, 1) == 0
    assert _undetected(e2e.CRC_POLY_J1850, 2) == 0
    assert _undetected(e2e.CRC_POLY_J1850, 3) == 198


def test_accepted_set_is_ok_and_ok_some_lost() -> None:
    assert frozenset({E2EStatus.OK, E2EStatus.OK_SOME_LOST}) == ACCEPTED


def test_receiver_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="max_delta_counter = 0"):
        E2EReceiver({ID: 8}, max_delta_counter=0)
    with pytest.raises(ValueError, match=r"expected_lengths\[0x200\] = 9"):
        E2EReceiver({ID: 9})


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([e2e.CRC_POLY_H2F, e2e.CRC_POLY_J1850, 0x07, 0x9B]),
       st.binary(max_size=12), st.binary(max_size=12))
def test_crc_function_continues_the_table_crc_for_any_poly(poly: int, before: bytes,
                                                           data: bytes) -> None:
    """crc_function(poly)(data, crc8(before)) == crc8(before + data): fastcrc's C code for
    the two frame polynomials, the table loop for any other, the same values."""
    crc = e2e.crc_function(poly)
    assert crc(data, crc8(before, poly=poly)) == crc8(before + data, poly=poly)
    assert crc(bytearray(data), crc8(before, poly=poly)) == crc8(before + data, poly=poly)


def test_crc_of_data_id_and_compute_crc_agree_with_crc8() -> None:
    for data_id in (0x000, 0x100, 0x210, 0x7FF):
        ident = bytes([data_id & 0xFF, data_id >> 8])
        assert e2e.crc_of_data_id(data_id) == crc8(ident)
        f = frame(3, data_id=data_id)
        assert compute_crc(data_id, f) == crc8(ident + f[1:]) == f[0]
