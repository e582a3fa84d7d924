"""An in-process, lossless, ordered byte pipe with two ends, for lockstep MAVLink SIL.

Each end writes bytes that the other end reads; nothing blocks and no thread is involved, so
the emulator and the controller can exchange MAVLink packets in one thread on the simulated
clock (the stream-oriented twin of bridge.bus.LockstepBus for CAN frames).

    pipe = BytePipe()
    pipe.a.write(b"...")     # e.g. the vehicle's end
    pipe.b.read()            # -> b"..." on the controller's end
"""

from __future__ import annotations

from collections import deque


class PipeEnd:
    """One end of a BytePipe: write() goes to the peer, read() returns what the peer wrote."""

    __slots__ = ("_rx", "_tx", "closed")

    def __init__(self, rx: deque[bytes], tx: deque[bytes]) -> None:
        self._rx = rx
        self._tx = tx
        self.closed = False

    def write(self, data: bytes) -> int:
        """Queue data for the peer; returns the number of bytes written (0 once closed)."""
        if self.closed or not data:
            return 0
        self._tx.append(bytes(data))
        return len(data)

    def read(self) -> bytes:
        """All bytes the peer wrote since the last read (b"" when there are none)."""
        if not self._rx:
            return b""
        chunks = b"".join(self._rx)
        self._rx.clear()
        return chunks

    def pending(self) -> int:
        """Number of bytes waiting to be read on this end."""
        return sum(len(c) for c in self._rx)

    def close(self) -> None:
        """Stop writing (reads still drain what is queued)."""
        self.closed = True


class BytePipe:
    """Two connected PipeEnds, `a` and `b`."""

    __slots__ = ("a", "b")

    def __init__(self) -> None:
        a_to_b: deque[bytes] = deque()
        b_to_a: deque[bytes] = deque()
        self.a = PipeEnd(rx=b_to_a, tx=a_to_b)
        self.b = PipeEnd(rx=a_to_b, tx=b_to_a)
