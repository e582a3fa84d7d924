"""Raw MAVLink traffic to a .tlog file, the format MAVProxy writes and mavlogdump.py reads.

Each record is an 8-byte big-endian timestamp [us since the Unix epoch] followed by one whole
MAVLink packet as it was on the wire (received or sent).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends timestamped packets to a .tlog file (buffered; flushed on close)."""

    def __init__(self, path: str | Path, unix_time_s: Callable[[], float] = time.time) -> None:
        """Create (truncate) path; unix_time_s() [s] stamps each packet."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("wb")
        self._unix_time_s = unix_time_s
        self.packets = 0

    def write(self, packet: bytes) -> None:
        """Record one packet, stamped now."""
        if self._f is None:
            return
        self._f.write(_STAMP.pack(int(self._unix_time_s() * 1e6)) + packet)
        self.packets += 1

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._f is not None:
            self._f.close()
            self._f = None
