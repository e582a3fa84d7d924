"""Packet plumbing of the MAVLink vehicle: stream framing and the encoder's packet sink.

- `PacketFramer` cuts a byte stream into whole MAVLink packets by their length fields
  (v2: 0xFD, 12 + len bytes, + 13 with the signature flag; v1: 0xFE, 8 + len). A start byte
  whose header cannot be a packet (an undefined v2 incompat flag) or whose whole packet fails
  its CRC is skipped and the scan goes on at the next byte, so line noise never swallows the
  packets after it. Packets come out whole, so per-packet faults can be applied before the
  parser (CRC again, after any injected corruption) and the signing check.
- `PacketSink` is the `file` of a pymavlink `MAVLink` encoder: it collects the packed
  packets instead of writing them anywhere.

Real sockets for `dockpilot emulate --link mavlink:...` are bridge.mavlink_transport's
(the same `write(bytes)` / `read() -> bytes` interface, never blocking).
"""

from __future__ import annotations

from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as _dialect

_V2, _V1 = 0xFD, 0xFE
_MAP = _dialect.mavlink_map
_X25 = _dialect.x25crc


class Transport(Protocol):
    """What the MAVLink vehicle talks through: bridge.byte_pipe.PipeEnd or a socket wrapper."""

    def write(self, data: bytes) -> int:
        """Send bytes (never blocks)."""
        ...

    def read(self) -> bytes:
        """Bytes received since the last read (b"" when none; never blocks)."""
        ...


def crc_ok(packet: bytes) -> bool:
    """True if a whole packet's CRC matches (with its CRC_EXTRA); True for unknown ids."""
    if packet[0] == _V2:
        msg_id = packet[7] | packet[8] << 8 | packet[9] << 16
        end = 10 + packet[1]
    else:
        msg_id = packet[5]
        end = 6 + packet[1]
    spec = _MAP.get(msg_id)
    if spec is None:
        return True  # cannot be checked here; the parser counts it as unknown
    crc = _X25(packet[1:end])
    crc.accumulate(bytes((spec.crc_extra,)))
    return crc.crc == packet[end] | packet[end + 1] << 8


class PacketFramer:
    """Splits a byte stream into MAVLink packets (v1 and v2) by their length fields."""

    __slots__ = ("_buf", "skipped_bytes", "crc_errors")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped_bytes = 0
        """Bytes dropped because no packet started there (line noise, a lost sync)."""
        self.crc_errors = 0
        """Whole candidate packets whose CRC failed (their first byte is skipped)."""

    def feed(self, data: bytes) -> list[bytes]:
        """Append data; return every whole packet now available (in order)."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        i = 0
        n = len(buf)
        while i < n:
            magic = buf[i]
            if magic == _V2:
                if i + 3 > n:
                    break
                flags = buf[i + 2]
                if flags & 0xFE:  # an incompat flag MAVLink 2 does not define: no packet here
                    i += 1
                    self.skipped_bytes += 1
                    continue
                size = 12 + buf[i + 1] + (13 if flags & 1 else 0)
            elif magic == _V1:
                if i + 2 > n:
                    break
                size = 8 + buf[i + 1]
            else:
                i += 1
                self.skipped_bytes += 1
                continue
            if i + size > n:
                break
            packet = bytes(buf[i:i + size])
            if not crc_ok(packet):  # line noise that looked like a header: resync after it
                i += 1
                self.skipped_bytes += 1
                self.crc_errors += 1
                continue
            out.append(packet)
            i += size
        if i:
            del buf[:i]
        return out


class PacketSink:
    """A pymavlink MAVLink `file` that keeps the packed packets for the caller to take."""

    __slots__ = ("packets",)

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, data: bytes) -> None:
        """Keep one packed packet."""
        self.packets.append(bytes(data))

    def take(self) -> list[bytes]:
        """The packets written since the previous take()."""
        out = self.packets
        self.packets = []
        return out
