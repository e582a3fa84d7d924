"""Link strings -> python-can buses (bridge.bus)."""

from __future__ import annotations

import uuid

import can
import pytest

from bridge.bus import DEFAULT_VIRTUAL_CHANNEL, BusSpec, open_bus, parse_can_link


@pytest.mark.parametrize(("link", "spec"), [
    ("can:virtual:dock0", BusSpec("virtual", "dock0", {})),
    ("can:virtual", BusSpec("virtual", DEFAULT_VIRTUAL_CHANNEL, {})),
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
