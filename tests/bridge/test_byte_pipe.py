"""bridge.byte_pipe: ordered, lossless, two-way, non-blocking."""

from __future__ import annotations

from bridge.byte_pipe import BytePipe


def test_bytes_cross_in_order_both_ways() -> None:
    """What one end writes, the other reads once, in order; reading empties the queue."""
    pipe = BytePipe()
    assert pipe.a.write(b"ab") == 2 and pipe.a.write(b"c") == 1
    assert pipe.b.pending() == 3 and pipe.a.pending() == 0
    assert pipe.b.read() == b"abc" and pipe.b.read() == b""
    pipe.b.write(b"xyz")
    assert pipe.a.read() == b"xyz"


def test_closed_end_writes_nothing_but_peer_drains() -> None:
    """A closed end stops writing; bytes already queued still reach the peer."""
    pipe = BytePipe()
    pipe.a.write(b"1")
    pipe.a.close()
    assert pipe.a.write(b"2") == 0
    assert pipe.b.read() == b"1"
