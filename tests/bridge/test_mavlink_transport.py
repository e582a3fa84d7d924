"""bridge.mavlink_transport: link strings (pymavlink syntax) and the non-blocking transports."""

from __future__ import annotations

import os
import time

import pytest

from bridge.mavlink_transport import open_transport, parse_mavlink_link


def test_parse_link_strings() -> None:
    s = parse_mavlink_link("mavlink:tcp:127.0.0.1:5760")
    assert (s.kind, s.host, s.port) == ("tcp", "127.0.0.1", 5760)
    s = parse_mavlink_link("mavlink:udpin:0.0.0.0:14550?source_system=3&target_component=1")
    assert s.kind == "udpin" and s.options == {"source_system": 3, "target_component": 1}
    s = parse_mavlink_link("mavlink:/dev/ttyACM0?baud=115200")
    assert (s.kind, s.device, s.options["baud"]) == ("serial", "/dev/ttyACM0", 115200)
    assert parse_mavlink_link("mavlink:pipe").kind == "pipe"


@pytest.mark.parametrize("link,match", [
    ("mavlink:tcp:127.0.0.1:99999", "port 0..65535"),
    ("mavlink:tcpx:127.0.0.1:1", "unknown MAVLink transport 'tcpx'"),
    ("mavlink:udpin:127.0.0.1:1?speed=3", "unknown option 'speed'"),
    ("mavlink:udpin:127.0.0.1:1?source_system=0", "source_system='0': expected an integer"),
    ("can:virtual:x", "expected 'mavlink:...'"),
])
def test_bad_link_strings_name_the_problem(link: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_mavlink_link(link)


def _drain(t, want: bytes, timeout_s: float = 5.0) -> bytes:
    got = b""
    end = time.monotonic() + timeout_s
    while len(got) < len(want) and time.monotonic() < end:
        got += t.read()
        time.sleep(0.001)
    return got


def test_tcp_and_tcpin_round_trip_on_loopback() -> None:
    server = open_transport(parse_mavlink_link("mavlink:tcpin:127.0.0.1:0"))
    client = open_transport(parse_mavlink_link(f"mavlink:tcp:127.0.0.1:{server.port}"))
    try:
        assert client.write(b"hello")
        assert _drain(server, b"hello") == b"hello"
        assert server.write(b"world")
        assert _drain(client, b"world") == b"world"
    finally:
        client.close()
        server.close()


def test_udpin_answers_the_last_sender() -> None:
    server = open_transport(parse_mavlink_link("mavlink:udpin:127.0.0.1:0"))
    assert server.write(b"x") is False  # nobody has sent yet
    client = open_transport(parse_mavlink_link(f"mavlink:udpout:127.0.0.1:{server.port}"))
    try:
        assert client.write(b"ping")
        assert _drain(server, b"ping") == b"ping"
        assert server.write(b"pong")
        assert _drain(client, b"pong") == b"pong"
    finally:
        client.close()
        server.close()


def test_unreachable_tcp_port_is_one_clear_oserror() -> None:
    server = open_transport(parse_mavlink_link("mavlink:tcpin:127.0.0.1:0"))
    port = server.port
    server.close()
    with pytest.raises(OSError, match=f"cannot open MAVLink tcp 127.0.0.1:{port}"):
        open_transport(parse_mavlink_link(f"mavlink:tcp:127.0.0.1:{port}"))


def test_serial_device_through_a_pty() -> None:
    master, slave = os.openpty()
    try:
        port = open_transport(parse_mavlink_link(f"mavlink:{os.ttyname(slave)}?baud=115200"))
        os.write(master, b"\xfd\x01")
        assert _drain(port, b"\xfd\x01") == b"\xfd\x01"
        assert port.write(b"ok")
        assert os.read(master, 2) == b"ok"
        port.close()
    finally:
        os.close(master)
        os.close(slave)


def test_tcp_client_reconnects_in_the_background() -> None:
    """The server goes away and comes back on the same port: the client recovers, never blocks."""
    server = open_transport(parse_mavlink_link("mavlink:tcpin:127.0.0.1:0"))
    port = server.port
    client = open_transport(parse_mavlink_link(f"mavlink:tcp:127.0.0.1:{port}"))
    client.RECONNECT_EVERY_S = 0.05
    try:
        assert client.write(b"one") and _drain(server, b"one") == b"one"
        server.close()
        end = time.monotonic() + 5.0
        while client.last_error == "" and time.monotonic() < end:
            client.read()
            time.sleep(0.01)
        assert client.last_error  # the loss is reported
        server = open_transport(parse_mavlink_link(f"mavlink:tcpin:127.0.0.1:{port}"))
        got = b""
        while b"two" not in got and time.monotonic() < end + 5.0:
            client.write(b"two")
            client.read()
            got += server.read()
            time.sleep(0.01)
        assert b"two" in got
    finally:
        client.close()
        server.close()
