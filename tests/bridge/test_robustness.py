"""Acceptance 2: random frames and bit-flipped valid frames fed through CanLink's receive path.

100,000 random frames (random 11-bit IDs, lengths 0-8, random payloads) and 100,000 valid
frames with 1-3 random bit flips: no exception escapes, every frame is classified and counted,
and with the default CRC-8H2F (Hamming distance 4 at 64 bits) 100 % of the 1-, 2- and 3-bit
flips are detected as CRC_ERROR and none produces a measurement. The J1850 alternative
(poly 0x1D, Hamming distance 3) would let 198 of the 41,664 3-bit patterns (0.475 %) through:
the same test run with it measures that residual (~27 frames, some of which became
measurements) and is kept to document why it is not the default.
"""

from __future__ import annotations

import collections
import random

import can

from bridge import e2e
from bridge.can_link import CanLink
from bridge.wire import Wire

N = 100_000
WIRE = Wire()
VEH_MESSAGES = [m for m in WIRE.messages.values() if "VEH" in m.senders]


class ReplayBus(can.BusABC):
    """Bus that returns a prepared list of frames from recv() (no transport overhead)."""

    def __init__(self, channel: object = None, **kwargs: object) -> None:
        self.frames: collections.deque[can.Message] = collections.deque()
        self.channel_info = "replay"
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Discard."""

    def _recv_internal(self, timeout: float | None):  # noqa: ANN202
        return (self.frames.popleft() if self.frames else None), False


def n_measurements(m) -> int:  # noqa: ANN001
    """Number of measurement samples in a Measurements."""
    return len(m.odometry) + len(m.imu) + len(m.dock_pose) + len(m.steering) + len(m.status)


def _random_signals(rng: random.Random, spec) -> dict:  # noqa: ANN001
    out = {}
    for s in spec.user_signals:
        if s.is_integer:
            out[s.name] = rng.randint(int(s.minimum), int(s.maximum))
        else:
            out[s.name] = rng.uniform(s.minimum, s.maximum)
    return out


def test_random_frames_never_raise_are_all_counted_and_produce_no_measurement() -> None:
    rng = random.Random(20240601)
    bus = ReplayBus()
    link = CanLink(bus, clock_now=lambda: 0.0, mode="poll")
    produced = 0
    for _ in range(N // 1000):
        for _ in range(1000):
            length = rng.randrange(9)
            bus.frames.append(can.Message(arbitration_id=rng.randrange(0x800),
                                          data=rng.randbytes(length), dlc=length,
                                          is_extended_id=False))
        produced += n_measurements(link.read())
    counts = link.e2e_counts
    print(f"\nrandom frames: {N}, classes: {counts}, measurements: {produced}")
    assert sum(counts.values()) == N
    assert produced == 0
    link.close()


def _bit_flip_run(poly: int) -> tuple[dict[int, collections.Counter], dict[str, int]]:
    """N valid vehicle frames with 1-3 random bit flips through a poll-mode CanLink using
    CRC polynomial `poly` at both ends -> per flip count {status/"frames"/"measurements": n}."""
    rng = random.Random(7)
    sender = WIRE.sender(poly=poly)
    bus = ReplayBus()
    link = CanLink(bus, clock_now=lambda: 0.0, mode="poll", poly=poly)
    per_k = {k: collections.Counter() for k in (1, 2, 3)}
    for i in range(N):
        spec = VEH_MESSAGES[i % len(VEH_MESSAGES)]
        arb_id, data = sender.encode(spec.name, _random_signals(rng, spec))
        k = rng.randint(1, 3)
        buf = bytearray(data)
        for bit in rng.sample(range(64), k):
            buf[bit // 8] ^= 1 << (bit % 8)
        before = dict(link.e2e_counts)
        bus.frames.append(can.Message(arbitration_id=arb_id, data=bytes(buf),
                                      is_extended_id=False))
        got = n_measurements(link.read())
        status = next(s for s, n in link.e2e_counts.items() if n != before[s])
        per_k[k]["frames"] += 1
        per_k[k][status] += 1
        per_k[k]["measurements"] += got
    counts = link.e2e_counts
    print(f"\nbit-flipped frames (poly {poly:#04x}): {N}, classes: {counts}")
    for k, c in per_k.items():
        detected = c["frames"] - c["ok"] - c["ok_some_lost"]
        print(f"  {k}-bit: {c['frames']} frames, detected {detected} "
              f"({100.0 * detected / c['frames']:.3f} %), crc_error {c['crc_error']}, "
              f"measurements {c['measurements']}")
    link.close()
    return per_k, counts


def test_bit_flipped_valid_frames_are_all_detected_and_none_becomes_a_measurement() -> None:
    per_k, counts = _bit_flip_run(e2e.CRC_POLY)  # the default: CRC-8H2F
    assert sum(counts.values()) == N  # every corrupted frame classified and counted
    for k in (1, 2, 3):
        assert per_k[k]["frames"] > 30_000
        assert per_k[k]["crc_error"] == per_k[k]["frames"]  # 100 % detected
        assert per_k[k]["measurements"] == 0


def test_j1850_alternative_lets_its_3_bit_residual_through() -> None:
    per_k, counts = _bit_flip_run(e2e.CRC_POLY_J1850)
    assert sum(counts.values()) == N
    for k in (1, 2):
        assert per_k[k]["crc_error"] == per_k[k]["frames"]
        assert per_k[k]["measurements"] == 0
    c3 = per_k[3]
    undetected = c3["frames"] - c3["crc_error"]
    expected = c3["frames"] * 198 / 41664  # J1850 residual for 3-bit patterns
    assert abs(undetected - expected) < 5 * expected ** 0.5 + 5
    assert 0 < c3["measurements"] <= undetected


def test_random_payloads_on_our_ids_residual_acceptance_is_the_crc_8_bound() -> None:
    """Stress the CRC path: random 8-byte payloads on the vehicle IDs. A random payload passes
    CRC-8 with probability 1/256 and then the counter check with about 3/16 (delta 1..3), so
    about 0.07 % become measurements: the inherent residual of an 8-bit CRC, printed here."""
    rng = random.Random(99)
    bus = ReplayBus()
    link = CanLink(bus, clock_now=lambda: 0.0, mode="poll")
    ids = [m.arb_id for m in VEH_MESSAGES]
    produced = 0
    for _ in range(N // 1000):
        for _ in range(1000):
            bus.frames.append(can.Message(arbitration_id=rng.choice(ids), data=rng.randbytes(8),
                                          is_extended_id=False))
        produced += n_measurements(link.read())
    counts = link.e2e_counts
    passed_crc = N - counts["crc_error"]
    print(f"\nrandom payloads on vehicle IDs: {N}, classes: {counts}, passed CRC {passed_crc} "
          f"({100.0 * passed_crc / N:.3f} %), measurements {produced} "
          f"({100.0 * produced / N:.3f} %)")
    assert sum(counts.values()) == N
    assert abs(passed_crc - N / 256) < 5 * (N / 256) ** 0.5
    assert produced == counts["ok"] + counts["ok_some_lost"]
    link.close()
