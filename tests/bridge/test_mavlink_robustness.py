"""Acceptance 4 and 5 of issue 9: garbage, bit flips and forged/replayed input into the link.

Nothing raises, nothing corrupted or unauthenticated reaches the controller, and the link's
counters show each class (the tests print them).
"""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.byte_pipe import BytePipe
from bridge.links import open_link
from bridge.mavlink_session import SessionConfig
from bridge.mavlink_signing import Signer, key_from_passphrase
from controller.clock import SimClock
from controller.types import DriveMode, TwistCommand
from tests.bridge.mavlink_fake_rover import FakeRover

MARK_RATE = 0.4375  # yawspeed [rad/s, FRD] of every injected ATTITUDE (exact in float32)
KEY = key_from_passphrase("dock-secret")


class _WallClock:
    def __init__(self) -> None:
        self.t = 1.8e9

    def __call__(self) -> float:
        return self.t


def _active(signer_key: bytes | None = None):
    """A link driven to ACTIVE by the fake rover (lockstep), returned with its pieces."""
    pipe = BytePipe()
    clock = SimClock()
    wall = _WallClock()
    rover_signer = Signer(signer_key, unix_time_s=wall) if signer_key else None
    link_signer = Signer(signer_key, unix_time_s=wall) if signer_key else None
    rover = FakeRover(pipe.a, signer=rover_signer)
    link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b, signer=link_signer,
                     session=SessionConfig(heartbeat_timeout_s=5.0))
    for _ in range(150):
        clock.advance(0.02)
        rover.step(clock.now())
        link.read()
        link.write(TwistCommand(DriveMode.DRIVE, 0.0, 0.0))
    assert link.session.active
    return pipe, clock, rover, link, wall


def _marked(mav_out, seq: int) -> bytes:
    mav_out.seq = seq & 0xFF
    return mav.MAVLink_attitude_message(1000, 0.0, 0.0, 0.5, 0.0, 0.0, MARK_RATE).pack(mav_out)


def _delivered_marks(meas) -> tuple[int, int]:
    """(marked samples, samples with any other yaw rate than the rover's 0 or the mark)."""
    marks = bad = 0
    for s in meas.imu:
        if s.yaw_rate_radps == -MARK_RATE:
            marks += 1
        elif s.yaw_rate_radps != 0.0:
            bad += 1
    return marks, bad


def test_random_chunks_and_bit_flips_never_corrupt() -> None:
    pipe, clock, rover, link, _ = _active()
    rng = random.Random(9)
    src = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    valid_sent = delivered = corrupted = 0
    seq = 0
    for i in range(100_000):
        pipe.a.write(rng.randbytes(rng.randint(1, 32)))
        pkt = bytearray(_marked(src, seq))
        seq += 1
        for k in rng.sample(range(len(pkt) * 8), rng.randint(1, 3)):
            pkt[k // 8] ^= 1 << (k % 8)
        pipe.a.write(bytes(pkt))
        if i % 50 == 0:  # a valid packet now and then, some cut short, some skipped (gaps)
            seq += rng.randint(0, 2)
            good = _marked(src, seq)
            seq += 1
            if i % 500 == 0:
                pipe.a.write(good[:rng.randint(6, len(good) - 1)])
                good = _marked(src, seq)
                seq += 1
            pipe.a.write(good)
            valid_sent += 1
        if i % 20 == 0:
            meas = link.read()
            m, b = _delivered_marks(meas)
            delivered += m
            corrupted += b
    m, b = _delivered_marks(link.read())
    delivered += m
    corrupted += b
    counts = link.framer.counts
    print(f"\nvalid packets sent {valid_sent}, delivered {delivered}, corrupted delivered "
          f"{corrupted}; framer counts {counts}; implausible {link.decoder.implausible}")
    assert corrupted == 0
    assert delivered <= valid_sent and delivered > 0.5 * valid_sent
    for key in ("garbage_bytes", "bad_header", "crc_error", "truncated", "unknown_id",
                "seq_lost"):
        assert counts[key] > 0, key


def test_signing_refuses_unsigned_wrong_key_replayed_and_wrong_system() -> None:
    pipe, clock, rover, link, wall = _active(KEY)
    genuine = Signer(KEY, unix_time_s=wall, link_id=3)
    wrong = Signer(key_from_passphrase("not-the-key"), unix_time_s=wall)
    own = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    replays = [genuine.sign(_marked(own, i)) for i in range(100)]
    accepted_before = link.framer.counts["ok"]
    for pkt in replays:  # genuine, accepted once
        pipe.a.write(pkt)
    m, _ = _delivered_marks(link.read())
    assert m == 100
    n = 10_000
    sent = {"unsigned": 0, "wrong_key": 0, "replayed": 0, "wrong_system": 0}
    marks = 0
    for i in range(n):
        wall.t += 1e-4
        pipe.a.write(_marked(own, i))
        pipe.a.write(wrong.sign(_marked(own, i)))
        pipe.a.write(replays[i % len(replays)])
        pipe.a.write(genuine.sign(_marked(other, i)))
        for k in sent:
            sent[k] += 1
        if i % 100 == 0:
            marks += _delivered_marks(link.read())[0]
    marks += _delivered_marks(link.read())[0]
    counts = link.framer.counts
    print(f"\nsent {sent}; accepted {marks}; framer {counts}; other_system "
          f"{link.counts['other_system']}")
    assert marks == 0
    assert counts["unsigned"] >= n and counts["bad_signature"] >= n
    assert counts["replayed"] >= n and link.counts["other_system"] >= n
    assert counts["ok"] - accepted_before >= 100


def test_forged_future_timestamp_does_not_stall_the_stream() -> None:
    pipe, clock, rover, link, wall = _active(KEY)
    later = _WallClock()
    later.t = wall.t + 86400.0
    forger = Signer(key_from_passphrase("attacker"), unix_time_s=later)
    own = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    # the forged frame claims the rover's own stream (link id 0, system 1, component 1)
    pipe.a.write(forger.sign(_marked(own, 200)))
    link.read()
    marks = 0
    for _ in range(50):  # the genuine rover keeps streaming ATTITUDE (yaw rate 0)
        clock.advance(0.02)
        rover.step(clock.now())
        marks += len(link.read().imu)
    assert link.framer.counts["bad_signature"] >= 1
    assert marks >= 24 and link.session.active  # 1 s of the 25 Hz ATTITUDE stream
