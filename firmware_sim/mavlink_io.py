"""Packet plumbing of the MAVLink vehicle: stream framing and the encoder's packet sink.

- `PacketFramer` cuts a byte stream into whole MAVLink packets by their length fields
  (v2: 0xFD, 12 + len bytes, + 13 with the signature flag; v1: 0xFE, 8 + len), skipping
  bytes that are no packet start (nor a v2 header with an undefined incompat flag), so
  per-packet faults can be applied before parsing;
  the CRC and signature are checked later, by the parser and the signing check.
- `PacketSink` is the `file` of a pymavlink `MAVLink` encoder: it collects the packed
  packets instead of writing them anywhere.

Real sockets for `dockpilot emulate --link mavlink:...` are bridge.mavlink_transport's
(the same `write(bytes)` / `read() -> bytes` interface, never blocking).
"""

from __future__ import annotations

from typing import Protocol

_V2, _V1 = 0xFD, 0xFE


class Transport(Protocol):
    """What the MAVLink vehicle talks through: bridge.byte_pipe.PipeEnd or a socket wrapper."""

    def write(self, data: bytes) -> int:
        """Send bytes (never blocks)."""
        ...

    def read(self) -> bytes:
        """Bytes received since the last read (b"" when none; never blocks)."""
        ...


class PacketFramer:
    """Splits a byte stream into MAVLink packets (v1 and v2) by their length fields."""

    __slots__ = ("_buf", "skipped_bytes")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped_bytes = 0
        """Bytes dropped because no packet started there (line noise, a lost sync)."""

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
            out.append(bytes(buf[i:i + size]))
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
