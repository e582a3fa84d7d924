"""Link strings -> python-can buses (bridge.bus)."""

from __future__ import annotations

import uuid

import can
import pytest

from bridge import bus as bus_module
from bridge.bus import DEFAULT_VIRTUAL_CHANNEL, BusSpec, LockstepBus, open_bus, parse_can_link


@pytest.mark.parametrize(("link", "spec"), [
    ("can:virtual:dock0", BusSpec("virtual", "dock0", {})),
    ("can:virtual", BusSpec("virtual", DEFAULT_VIRTUAL_CHANNEL, {})),
    ("can:lockstep:sil1", BusSpec("lockstep", "sil1", {})),
    ("can:lockstep", BusSpec("lockstep", DEFAULT_VIRTUAL_CHANNEL, {})),
    ("can:socketcan:vcan0", BusSpec("socketcan", "vcan0", {})),
    ("can:remote:ws://127.0.0.1:54701/", BusSpec("remote", "ws://127.0.0.1:54701/", {})),
    ("can:pcan:PCAN_USBBUS1?bitrate=500000", BusSpec("pcan", "PCAN_USBBUS1",
                                                     {"bitrate": 500000})),
    ("can:socketcan:can0?fd=true&receive_own_messages=false&x=1.5&y=abc",
     BusSpec("socketcan", "can0", {"fd": True, "receive_own_messages": False, "x": 1.5,
                                   "y": "abc"})),
])
def test_parse_link_strings(link: str, spec: BusSpec) -> None:
    assert parse_can_link(link) == spec


@pytest.mark.parametrize(("link", "match"), [
    ("virtual:dock0", "expected 'can:INTERFACE:CHANNEL'"),
    ("can:", "missing interface"),
    ("can:nosuchbus:x", "'nosuchbus' is not a python-can interface"),
    ("can:socketcan", "missing channel"),
    ("can:remote:127.0.0.1:54701", "expected a URL like ws://"),
    ("can:socketcan:can0?bitrate", "expected key=value pairs"),
])
def test_bad_link_strings_are_refused_clearly(link: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_can_link(link)


def test_open_virtual_bus_delivers_between_instances_and_kwargs_override_query() -> None:
    ch = f"test-{uuid.uuid4().hex}"
    a = open_bus(f"can:virtual:{ch}?receive_own_messages=true", receive_own_messages=False)
    b = open_bus(f"can:virtual:{ch}")
    try:
        a.send(can.Message(arbitration_id=0x200, data=bytes(range(8)), is_extended_id=False))
        got = b.recv(timeout=1.0)
        assert got is not None and bytes(got.data) == bytes(range(8))
        assert a.recv(timeout=0) is None  # kwarg won over the query
    finally:
        a.shutdown()
        b.shutdown()


def test_remote_interface_is_registered_with_python_can() -> None:
    # python-can-remote 0.3 registers the "remote" interface (channel = the ws:// URL)
    assert "remote" in can.VALID_INTERFACES


def _frames(n: int) -> list[can.Message]:
    return [can.Message(arbitration_id=0x100 + i, data=bytes([i] * (i % 9)),
                        is_extended_id=i % 3 == 0, is_remote_frame=False) for i in range(n)]


def _fields(m: can.Message) -> tuple:
    return (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.dlc,
            bytes(m.data), m.is_fd, m.is_rx, m.channel)


@pytest.mark.parametrize("own", [False, True])
def test_lockstep_bus_delivers_like_the_virtual_bus(own: bool) -> None:
    """Same frames, order, fields and own-message rule as python-can's virtual bus."""
    got = {}
    for interface in ("virtual", "lockstep"):
        ch = f"test-{uuid.uuid4().hex}"
        a = open_bus(f"can:{interface}:{ch}", receive_own_messages=own)
        b, c = open_bus(f"can:{interface}:{ch}"), open_bus(f"can:{interface}:{ch}")
        try:
            for m in _frames(12):
                a.send(m)
            b.send(can.Message(arbitration_id=0x7FF, data=b"\x01", is_extended_id=False))
            got[interface] = [[_fields(m) for m in iter(lambda bus=bus: bus.recv(timeout=0),
                                                        None)] for bus in (a, b, c)]
        finally:
            for bus in (a, b, c):
                bus.shutdown()
    v, ls = got["virtual"], got["lockstep"]
    assert [[f[:-1] for f in r] for r in v] == [[f[:-1] for f in r] for r in ls]  # not channel
    assert len(ls[0]) == (13 if own else 1) and len(ls[1]) == 12 and len(ls[2]) == 13


def test_lockstep_bus_copies_payloads_respects_filters_queue_size_and_close() -> None:
    ch = f"test-{uuid.uuid4().hex}"
    a = LockstepBus(ch)
    b = open_bus(f"can:lockstep:{ch}", can_filters=[{"can_id": 0x200, "can_mask": 0x7FF}])
    c = LockstepBus(ch, rx_queue_size=1)
    try:
        sent = can.Message(arbitration_id=0x200, data=b"\x01\x02", is_extended_id=False)
        a.send(sent)
        got = b.recv(timeout=0)
        assert got is not None and got.data == sent.data and got.data is not sent.data
        assert got.is_rx and got.channel == ch and got.timestamp > 0
        got.data[0] = 9
        assert sent.data[0] == 1 and c.recv(timeout=0).data[0] == 1
        with pytest.raises(can.CanOperationError, match="recipients"):
            a.send(sent)
            a.send(sent)  # c's queue (size 1) is full now
        assert c.recv(timeout=0) is not None and c.recv(timeout=0) is None
        a.send(can.Message(arbitration_id=0x201, data=b"", is_extended_id=False))
        assert [b.recv(timeout=0).arbitration_id for _ in range(2)] == [0x200, 0x200]
        assert b.recv(timeout=0.003) is None  # 0x201 filtered out; waits, then gives up
    finally:
        for bus in (a, b, c):
            bus.shutdown()
    with pytest.raises(can.CanOperationError, match="closed"):
        a.send(sent)
    with pytest.raises(can.CanOperationError, match="closed"):
        a.recv(timeout=0)
    a.shutdown()  # idempotent
    with pytest.raises(ValueError, match="rx_queue_size = -1"):
        LockstepBus(ch, rx_queue_size=-1)


def test_a_notifier_receives_from_a_lockstep_bus() -> None:
    ch = f"test-{uuid.uuid4().hex}"
    a, b = LockstepBus(ch), LockstepBus(ch)
    reader = can.BufferedReader()
    notifier = can.Notifier(b, [reader], timeout=0.05)
    try:
        a.send(can.Message(arbitration_id=0x210, data=bytes(8), is_extended_id=False))
        got = reader.get_message(timeout=2.0)
        assert got is not None and got.arbitration_id == 0x210
    finally:
        notifier.stop()
        a.shutdown()
        b.shutdown()


@pytest.mark.parametrize("own", [False, True])
def test_lockstep_send_frame_reaches_the_buses_on_the_channel_after_joins_and_leaves(
        own: bool) -> None:
    """send_frame's receivers (the other buses, fixed at each join/leave) stay current."""
    ch = f"test-{uuid.uuid4().hex}"
    a, b = LockstepBus(ch, receive_own_messages=own), LockstepBus(ch)
    a.send_frame(0x200, b"\x01")
    c = LockstepBus(ch)  # joins after the first frame
    a.send_frame(0x201, b"\x02")
    b.shutdown()  # leaves: a's frames go to c (and a, with own messages) only
    a.send_frame(0x202, bytearray(b"\x03"))
    d = LockstepBus(ch)
    c.send_frame(0x203, b"\x04")
    try:
        def ids(bus: LockstepBus) -> list[int]:
            return [e[0] for e in bus.drain_frames()]

        assert ids(a) == ([0x200, 0x201, 0x202, 0x203] if own else [0x203])
        assert ids(c) == [0x201, 0x202] and ids(d) == [0x203]
        assert b._queue and [e[0] for e in b._queue] == [0x200, 0x201]  # kept what it got
    finally:
        for bus in (a, c, d):
            bus.shutdown()
    assert a._others == () and ch not in bus_module._lockstep_channels
