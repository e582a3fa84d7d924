"""bridge.mavlink_signing: keys, interoperability with pymavlink, verify-before-timestamp."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bridge.mavlink_signing import (
    KEY_LEN,
    SigCheck,
    Signer,
    SigningKeyError,
    key_from_passphrase,
    load_key_file,
    signing_timestamp,
)

KEY = key_from_passphrase("dock-secret")


def _packet(sysid: int = 1, compid: int = 1, seq: int = 0) -> bytes:
    mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return mav.heartbeat_encode(10, 3, 0, 15, 4).pack(mav)


class _Clock:
    def __init__(self, t: float = 1.8e9) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_passphrase_key_is_sha256_as_mavproxy_derives_it() -> None:
    assert key_from_passphrase("abc") == hashlib.sha256(b"abc").digest()
    assert len(KEY) == KEY_LEN


def test_key_file_raw_and_hex(tmp_path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex() + "\n")
    assert load_key_file(raw) == KEY
    assert load_key_file(hexf) == KEY


def test_key_file_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(SigningKeyError, match="missing.key.*cannot read"):
        load_key_file(tmp_path / "missing.key")
    bad = tmp_path / "short.key"
    bad.write_bytes(b"123")
    with pytest.raises(SigningKeyError, match="short.key.*expected 32 raw bytes"):
        load_key_file(bad)


def test_our_signature_is_accepted_by_pymavlink_and_vice_versa() -> None:
    clock = _Clock()
    ours = Signer(KEY, unix_time_s=clock)
    signed = ours.sign(_packet())
    theirs = mav2.MAVLink(None)
    theirs.signing.secret_key = KEY
    theirs.signing.timestamp = signing_timestamp(clock.t)
    msg = theirs.decode(bytearray(signed))
    assert msg.get_type() == "HEARTBEAT" and msg.get_signed()
    # pymavlink signs, we check
    sender = mav2.MAVLink(None, srcSystem=7, srcComponent=1)
    sender.signing.secret_key = KEY
    sender.signing.sign_outgoing = True
    sender.signing.timestamp = signing_timestamp(clock.t) + 5
    pkt = sender.heartbeat_encode(10, 3, 0, 15, 4).pack(sender)
    checker = Signer(KEY, unix_time_s=clock)
    assert checker.check(pkt) is SigCheck.OK
    assert checker.check(pkt) is SigCheck.REPLAYED


def test_unsigned_wrong_key_and_stale_stream_refused() -> None:
    clock = _Clock()
    checker = Signer(KEY, unix_time_s=clock)
    assert checker.check(_packet()) is SigCheck.UNSIGNED
    wrong = Signer(key_from_passphrase("other"), unix_time_s=clock).sign(_packet())
    assert checker.check(wrong) is SigCheck.BAD_SIGNATURE
    old = Signer(KEY, unix_time_s=_Clock(clock.t - 120.0)).sign(_packet())
    assert checker.check(old) is SigCheck.STALE_STREAM
    assert checker.counts["unsigned"] == 1 and checker.counts["bad_signature"] == 1


def test_forged_future_timestamp_does_not_block_the_stream() -> None:
    """A frame with a future timestamp and a wrong signature leaves the stream's timestamp."""
    clock = _Clock()
    genuine = Signer(KEY, unix_time_s=clock)
    forger = Signer(key_from_passphrase("attacker"), unix_time_s=_Clock(clock.t + 3600.0))
    checker = Signer(KEY, unix_time_s=clock)
    assert checker.check(genuine.sign(_packet(seq=0))) is SigCheck.OK
    assert checker.check(forger.sign(_packet(seq=1))) is SigCheck.BAD_SIGNATURE
    results = [checker.check(genuine.sign(_packet(seq=2 + i))) for i in range(50)]
    assert results == [SigCheck.OK] * 50
    # pymavlink 2.4.50's own check is stalled by the same forged frame (why we check ourselves)
    theirs = mav2.MAVLink(None)
    theirs.signing.secret_key = KEY
    theirs.signing.timestamp = signing_timestamp(clock.t)
    theirs.decode(bytearray(genuine.sign(_packet(seq=60))))
    with pytest.raises(mav2.MAVError):
        theirs.decode(bytearray(forger.sign(_packet(seq=61))))
    stalled = 0
    for i in range(5):
        try:
            theirs.decode(bytearray(genuine.sign(_packet(seq=62 + i))))
        except mav2.MAVError:
            stalled += 1
    print(f"pymavlink's own check rejected {stalled}/5 genuine packets after the forgery")


def test_timestamp_monotonic_across_restarts(tmp_path) -> None:
    path = tmp_path / "ts"
    clock = _Clock()
    first = Signer(KEY, unix_time_s=clock, timestamp_path=path)
    for _ in range(10):
        first.sign(_packet())
    last = first.timestamp
    first.close()
    clock.t -= 3600.0  # the wall clock went back an hour (no RTC on the companion computer)
    second = Signer(KEY, unix_time_s=clock, timestamp_path=path)
    signed = second.sign(_packet())
    assert int.from_bytes(signed[-12:-6], "little") > last


def test_sign_refuses_non_mavlink2() -> None:
    s = Signer(KEY)
    with pytest.raises(ValueError, match="unsigned MAVLink 2"):
        s.sign(b"\xfe\x00\x00")
    with pytest.raises(ValueError, match="unsigned MAVLink 2"):
        s.sign(s.sign(_packet()))
