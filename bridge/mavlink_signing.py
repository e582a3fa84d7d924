"""MAVLink 2 message signing: keys, signing outgoing packets, checking incoming ones.

A signed MAVLink 2 packet carries, after its CRC, a 13-byte block

    link_id (1) | timestamp (6, little-endian, 10 us units since 2015-01-01 UTC) | signature (6)

where signature = sha256(secret_key + header + payload + crc + link_id + timestamp)[:6] and the
header's incompat_flags has bit 0x01 set. The key is 32 bytes: sha256(passphrase) as MAVProxy's
`signing setup PASSPHRASE` derives it, or read from a key file.

Checking order (the point of this module): the signature is verified FIRST, and only a packet
whose signature is right may move its stream's timestamp. pymavlink 2.4.50's check_signature
stores the stream timestamp before comparing the signature, so one forged packet with a future
timestamp makes every later genuine packet of that stream look "replayed". Then, per stream
(link_id, system id, component id), the timestamp must increase; a new stream's first timestamp
may be at most one minute behind our own (the MAVLink signing specification).

Our outgoing timestamp is max(wall-clock time, last used + 1, newest accepted incoming) and is
persisted to an optional file so that it stays monotonic across restarts.

    signer = Signer(key_from_passphrase("secret"), timestamp_path="~/.dockpilot/sign_ts")
    wire = signer.sign(unsigned_mavlink2_packet)        # -> signed packet bytes
    signer.check(received_packet) is SigCheck.OK         # -> accepted or why not
"""

from __future__ import annotations

import hashlib
import struct
import time
from collections.abc import Callable
from enum import IntEnum
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as _dialect

KEY_LEN = 32
"""Length of a MAVLink signing secret key [bytes]."""
SIGNATURE_BLOCK_LEN = 13
"""link_id + timestamp + signature [bytes]."""
IFLAG_SIGNED = 0x01
"""incompat_flags bit of a signed MAVLink 2 packet."""
EPOCH_2015_UNIX_S = 1420070400.0
"""2015-01-01 00:00:00 UTC in Unix time [s]: the signing timestamp's epoch."""
TICKS_PER_S = 100_000
"""Signing timestamp units per second (10 us)."""
NEW_STREAM_MAX_BEHIND = 60 * TICKS_PER_S
"""A new stream's first timestamp may lag ours by at most this [ticks] (one minute)."""
PERSIST_EVERY = 10 * TICKS_PER_S
"""Persist our timestamp when it has advanced this much since the last save [ticks]."""
_V2_HEADER_LEN = 10
_MAX_TS = (1 << 48) - 1


class SigningKeyError(ValueError):
    """A signing key or key file that cannot be used (the message names it and why)."""


class SigCheck(IntEnum):
    """Outcome of Signer.check for one CRC-valid incoming packet."""

    OK = 0
    UNSIGNED = 1
    BAD_SIGNATURE = 2
    REPLAYED = 3
    """Timestamp not newer than the stream's last accepted one (a replay or reordering)."""
    STALE_STREAM = 4
    """A new stream whose first timestamp is more than a minute behind ours."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: sha256(passphrase), as MAVProxy derives it."""
    if not isinstance(passphrase, str) or not passphrase:
        raise SigningKeyError("signing passphrase: expected a non-empty string")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key_file(path: str | Path) -> bytes:
    """Read a key file: 32 raw bytes, or 64 hexadecimal characters (whitespace ignored)."""
    p = Path(path).expanduser()
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"--signing-key-file={str(path)!r}: cannot read it "
                              f"({exc.strerror or exc})") from None
    if len(data) == KEY_LEN:
        return data
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise SigningKeyError(f"--signing-key-file={str(path)!r}: expected {KEY_LEN} raw bytes or "
                          f"{2 * KEY_LEN} hex characters, got {len(data)} bytes")


def signing_timestamp(unix_time_s: float) -> int:
    """Signing timestamp [10 us since 2015-01-01 UTC] of a Unix time [s] (0 before 2015)."""
    return max(0, min(_MAX_TS, int((unix_time_s - EPOCH_2015_UNIX_S) * TICKS_PER_S)))


def crc_extra_of(msgid: int) -> int | None:
    """CRC_EXTRA byte of a message id in the ardupilotmega dialect (None if unknown)."""
    spec = _dialect.mavlink_map.get(msgid)
    return None if spec is None else spec.crc_extra


class Signer:
    """Signs outgoing MAVLink 2 packets and checks incoming ones with one secret key."""

    def __init__(self, key: bytes, *, link_id: int = 0,
                 unix_time_s: Callable[[], float] = time.time,
                 timestamp_path: str | Path | None = None) -> None:
        """key: 32 bytes; link_id: 0..255 put in what we sign; unix_time_s() [s] seeds our
        timestamp; timestamp_path: file keeping our timestamp across restarts (optional)."""
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
            raise SigningKeyError(f"signing key: expected {KEY_LEN} bytes, got "
                                  f"{len(key) if isinstance(key, bytes | bytearray) else key!r}")
        if not (isinstance(link_id, int) and 0 <= link_id <= 255):
            raise SigningKeyError(f"signing link_id={link_id!r}: expected 0..255")
        self.key = bytes(key)
        self.link_id = link_id
        self._unix_time_s = unix_time_s
        self.timestamp_path = Path(timestamp_path).expanduser() if timestamp_path else None
        self.timestamp = signing_timestamp(unix_time_s())
        self._saved = self._load_persisted()
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        self.counts = {c.name.lower(): 0 for c in SigCheck}
        self.signed = 0

    # ------------------------------------------------------------------ persistence
    def _load_persisted(self) -> int:
        """Raise our timestamp above the persisted one (plus the unsaved margin)."""
        if self.timestamp_path is None:
            return 0
        try:
            saved = int(self.timestamp_path.read_text().strip())
        except (OSError, ValueError):
            return 0
        # up to PERSIST_EVERY ticks may have been used after the last save
        self.timestamp = max(self.timestamp, min(_MAX_TS, saved + PERSIST_EVERY + 1))
        return self.timestamp

    def save(self) -> None:
        """Write our current timestamp to timestamp_path (no-op without one; errors ignored)."""
        if self.timestamp_path is None:
            return
        try:
            self.timestamp_path.parent.mkdir(parents=True, exist_ok=True)
            self.timestamp_path.write_text(f"{self.timestamp}\n")
            self._saved = self.timestamp
        except OSError:
            pass

    # ------------------------------------------------------------------ outgoing
    def sign(self, packet: bytes) -> bytes:
        """Signed copy of an unsigned MAVLink 2 packet (flag set, CRC recomputed, block added).

        ValueError if packet is not an unsigned MAVLink 2 packet of a known message id.
        """
        if len(packet) < _V2_HEADER_LEN + 2 or packet[0] != 0xFD or packet[2] & IFLAG_SIGNED:
            raise ValueError("sign(packet): expected an unsigned MAVLink 2 packet")
        msgid = packet[7] | packet[8] << 8 | packet[9] << 16
        crc_extra = crc_extra_of(msgid)
        if crc_extra is None:
            raise ValueError(f"sign(packet): unknown message id {msgid}")
        body = bytearray(packet[:-2])
        body[2] |= IFLAG_SIGNED
        crc = _dialect.x25crc(body[1:])
        crc.accumulate(bytes((crc_extra,)))
        body += struct.pack("<H", crc.crc)
        self.timestamp = max(self.timestamp + 1, signing_timestamp(self._unix_time_s()))
        body += struct.pack("<BQ", self.link_id, self.timestamp)[:7]
        body += hashlib.sha256(self.key + body).digest()[:6]
        self.signed += 1
        if self.timestamp - self._saved >= PERSIST_EVERY:
            self.save()
        return bytes(body)

    # ------------------------------------------------------------------ incoming
    def check(self, packet: bytes | bytearray | memoryview) -> SigCheck:
        """Whether a CRC-valid incoming packet is signed with our key and fresh (counted).

        The signature is verified before the timestamp is looked at or stored.
        """
        result = self._check(packet)
        self.counts[result.name.lower()] += 1
        return result

    def _check(self, packet: bytes | bytearray | memoryview) -> SigCheck:
        if packet[0] != 0xFD or not packet[2] & IFLAG_SIGNED or len(packet) < 25:
            return SigCheck.UNSIGNED
        body = bytes(packet[:-6])
        if hashlib.sha256(self.key + body).digest()[:6] != bytes(packet[-6:]):
            return SigCheck.BAD_SIGNATURE
        link_id = packet[-13]
        ts = int.from_bytes(bytes(packet[-12:-6]), "little")
        stream = (link_id, packet[5], packet[6])
        last = self.stream_timestamps.get(stream)
        if last is not None:
            if ts <= last:
                return SigCheck.REPLAYED
        elif ts + NEW_STREAM_MAX_BEHIND < self.timestamp:
            return SigCheck.STALE_STREAM
        self.stream_timestamps[stream] = ts
        if ts > self.timestamp:
            self.timestamp = ts
        return SigCheck.OK

    def close(self) -> None:
        """Persist the timestamp (if a file was given)."""
        self.save()
