"""MAVLink link strings (pymavlink's connection syntax) and the byte transports behind them.

    mavlink:tcp:HOST:PORT        connect to a TCP server (SITL, mavlink-router, the emulator)
    mavlink:tcpin:HOST:PORT      listen for one TCP client
    mavlink:udpin:HOST:PORT      listen on UDP; replies go to the last sender
    mavlink:udpout:HOST:PORT     send to HOST:PORT over UDP; replies are read from that socket
    mavlink:/dev/ttyACM0         a serial port (pyserial, through pymavlink's mavserial)
    mavlink:pipe                 an in-process bridge.byte_pipe end (lockstep SIL; pipe=END)

Options follow a `?` (`&`-separated): baud=115200, source_system=N, source_component=N,
target_system=N, target_component=N. Every transport is non-blocking: read() returns what has
arrived (b"" if nothing), write() sends or counts the error; neither raises after opening.
The socket transports are small and our own (pymavlink's mavtcp prints to stdout and blocks
while reconnecting); the serial port is pymavlink's.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import time
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol
from urllib.parse import parse_qsl

KINDS = ("tcp", "tcpin", "udpin", "udpout", "serial", "pipe")
"""Transport kinds a link string may name."""
INT_OPTIONS = {"baud": (50, 20_000_000), "source_system": (1, 255),
               "source_component": (1, 255), "target_system": (1, 255),
               "target_component": (0, 255)}
"""Integer options of a link string's query, with their allowed ranges."""
_READ_SIZE = 65536
_EXAMPLES = ("mavlink:tcp:127.0.0.1:5760, mavlink:udpin:0.0.0.0:14550, "
             "mavlink:udpout:127.0.0.1:14550, mavlink:/dev/ttyACM0?baud=115200")


class MavlinkLinkSpec(NamedTuple):
    """A parsed MAVLink link string: transport kind, host/port or device, and options."""

    kind: str
    host: str
    port: int
    device: str
    options: dict[str, int]


class Transport(Protocol):
    """A non-blocking byte transport."""

    def read(self) -> bytes:
        """Bytes received since the last read (b"" if none)."""
        ...

    def write(self, data: bytes) -> bool:
        """Send data; False (counted by the caller) if it could not go out."""
        ...

    def close(self) -> None:
        """Release the transport (idempotent)."""
        ...


def parse_mavlink_link(link: str) -> MavlinkLinkSpec:
    """Parse 'mavlink:KIND:HOST:PORT[?opts]' or 'mavlink:/dev/...' (ValueError naming it)."""
    if not isinstance(link, str) or not link.startswith("mavlink:"):
        raise ValueError(f"link = {link!r}: expected 'mavlink:...' such as {_EXAMPLES}")
    body, _, query = link[len("mavlink:"):].partition("?")
    options: dict[str, int] = {}
    for key, value in parse_qsl(query, keep_blank_values=True):
        if key not in INT_OPTIONS:
            raise ValueError(f"link = {link!r}: unknown option {key!r}; allowed: "
                             + ", ".join(INT_OPTIONS))
        lo, hi = INT_OPTIONS[key]
        try:
            n = int(value)
        except ValueError:
            n = lo - 1
        if not lo <= n <= hi:
            raise ValueError(f"link = {link!r}: option {key}={value!r}: expected an integer "
                             f"{lo}..{hi}")
        options[key] = n
    if body == "pipe":
        return MavlinkLinkSpec("pipe", "", 0, "", options)
    if body.startswith("/") or body.upper().startswith("COM"):
        return MavlinkLinkSpec("serial", "", 0, body, options)
    kind, _, address = body.partition(":")
    if kind not in ("tcp", "tcpin", "udpin", "udpout"):
        raise ValueError(f"link = {link!r}: unknown MAVLink transport {kind!r}; expected "
                         f"tcp, tcpin, udpin, udpout or a serial device, e.g. {_EXAMPLES}")
    host, _, port_text = address.rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not host or not 0 <= port <= 65535:
        raise ValueError(f"link = {link!r}: expected {kind}:HOST:PORT with a port 0..65535, "
                         f"e.g. mavlink:{kind}:127.0.0.1:5760")
    return MavlinkLinkSpec(kind, host, port, "", options)


class _SocketErrors:
    """Shared error bookkeeping of the socket transports."""

    def __init__(self) -> None:
        self.errors = 0
        self.last_error = ""

    def _fail(self, exc: BaseException) -> None:
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"

    def _drain(self, recv_one: Callable[[], bytes | None],
               on_error: Callable[[OSError], None]) -> bytes:
        """Call recv_one() until it would block or returns None; the chunks joined."""
        chunks = []
        while True:
            try:
                data = recv_one()
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                on_error(exc)
                break
            if data is None:
                break
            chunks.append(data)
        return b"".join(chunks)

    def _guarded_send(self, send: Callable[[], object],
                      on_error: Callable[[OSError], None]) -> bool:
        """send() once: True if it went out; a full buffer is counted, other errors go to
        on_error (False either way, never raised)."""
        try:
            send()
            return True
        except (BlockingIOError, InterruptedError) as exc:  # buffer full: the peer resyncs
            self._fail(exc)
            return False
        except OSError as exc:
            on_error(exc)
            return False


class _StreamSocket(_SocketErrors):
    """A connected, non-blocking stream socket (or none): drain, send, drop on error."""

    def __init__(self) -> None:
        super().__init__()
        self._sock: socket.socket | None = None

    def _recv_all(self, closed_text: str) -> bytes:
        """Every byte the socket holds now; a closed or failed connection is dropped."""

        def recv_one() -> bytes | None:
            if self._sock is None:
                return None
            data = self._sock.recv(_READ_SIZE)
            if not data:
                self._drop(ConnectionError(closed_text))
                return None
            return data

        return self._drain(recv_one, self._drop)

    def _send_all(self, data: bytes) -> bool:
        """Send data on the connected socket (False if none, full or failed)."""
        sock = self._sock
        if sock is None:
            return False
        return self._guarded_send(lambda: sock.sendall(data), self._drop)

    def _drop(self, exc: BaseException) -> None:
        self._fail(exc)
        self._close_sock()

    def _close_sock(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class TcpTransport(_StreamSocket):
    """TCP client. The first connection blocks (bounded); a lost one is re-opened in the
    background (non-blocking connect, at most once per second), so the loop never waits."""

    RECONNECT_EVERY_S = 1.0

    def __init__(self, host: str, port: int, connect_timeout_s: float = 3.0) -> None:
        """Connect to host:port (OSError naming the address if it cannot be reached)."""
        super().__init__()
        self.address = (host, port)
        self._sock = socket.create_connection(self.address, timeout=connect_timeout_s)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.setblocking(False)
        self._connecting = False
        self._next_attempt_s = 0.0

    def _ready(self) -> bool:
        """Connected now; starts or completes a background reconnect when not."""
        if self._sock is not None and not self._connecting:
            return True
        if self._sock is None:
            now = time.monotonic()
            if now < self._next_attempt_s:
                return False
            self._next_attempt_s = now + self.RECONNECT_EVERY_S
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setblocking(False)
            sock.connect_ex(self.address)
            self._sock, self._connecting = sock, True
        _, writable, _ = select.select([], [self._sock], [], 0)
        if not writable:
            return False
        err = self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if err:
            self._drop(OSError(err, os.strerror(err)))
            return False
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._connecting = False
        return True

    def read(self) -> bytes:
        """Bytes available now (b"" if none or disconnected)."""
        if not self._ready():
            return b""
        return self._recv_all("connection closed by the peer")

    def write(self, data: bytes) -> bool:
        """Send data (False while disconnected or when the send buffer is full)."""
        return self._ready() and self._send_all(data)

    def _drop(self, exc: BaseException) -> None:
        super()._drop(exc)
        self._connecting = False

    def close(self) -> None:
        """Close the socket."""
        self._close_sock()


class TcpInTransport(_StreamSocket):
    """TCP server for one client at a time (accepted on read)."""

    def __init__(self, host: str, port: int) -> None:
        """Listen on host:port (port 0: a free one; see .port)."""
        super().__init__()
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind((host, port))
        self._listen.listen(1)
        self._listen.setblocking(False)
        self.port = self._listen.getsockname()[1]

    def read(self) -> bytes:
        """Accept a waiting client if none yet; then bytes available now."""
        if self._sock is None:
            try:
                self._sock, _ = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                return b""
            except OSError as exc:
                self._fail(exc)
                return b""
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._sock.setblocking(False)
        return self._recv_all("client disconnected")

    def write(self, data: bytes) -> bool:
        """Send to the connected client (False if none)."""
        return self._send_all(data)

    def close(self) -> None:
        """Close the client and the listening socket."""
        self._close_sock()
        self._listen.close()


class UdpTransport(_SocketErrors):
    """UDP: udpin binds and answers the last sender; udpout sends to a fixed address."""

    def __init__(self, host: str, port: int, listen: bool) -> None:
        """Bind host:port (listen) or target it (not listen)."""
        super().__init__()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._peer: tuple[str, int] | None = None
        if listen:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((host, port))
        else:
            self._peer = (socket.gethostbyname(host), port)
        self._listen = listen
        self._sock.setblocking(False)
        self.port = self._sock.getsockname()[1] if listen else port

    def read(self) -> bytes:
        """Datagrams received now, concatenated (MAVLink framing does not need the borders)."""

        def recv_one() -> bytes:
            data, addr = self._sock.recvfrom(_READ_SIZE)
            if self._listen:
                self._peer = addr
            return data

        return self._drain(recv_one, self._udp_error)

    def _udp_error(self, exc: OSError) -> None:
        """A receive error is counted, except the ICMP 'refused' of a peer not yet there."""
        if exc.errno != errno.ECONNREFUSED:
            self._fail(exc)

    def write(self, data: bytes) -> bool:
        """Send one datagram (udpin: to the last sender; False before anyone has sent)."""
        peer = self._peer
        if peer is None:
            return False
        return self._guarded_send(lambda: self._sock.sendto(data, peer), self._fail)

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


class SerialTransport(_SocketErrors):
    """A serial port through pymavlink's mavserial (pyserial)."""

    def __init__(self, device: str, baud: int) -> None:
        """Open device at baud (OSError/ImportError naming the device if it cannot be)."""
        super().__init__()
        from pymavlink import mavutil

        self._conn = mavutil.mavserial(device, baud=baud)

    def read(self) -> bytes:
        """Bytes waiting in the port."""
        try:
            return bytes(self._conn.recv(_READ_SIZE) or b"")
        except Exception as exc:  # pyserial raises SerialException (an OSError subclass, mostly)
            self._fail(exc)
            return b""

    def write(self, data: bytes) -> bool:
        """Write to the port."""
        return self._conn.write(data) != -1

    def close(self) -> None:
        """Close the port."""
        self._conn.close()


class PipeTransport(_SocketErrors):
    """An end of bridge.byte_pipe.BytePipe (lockstep SIL: nothing blocks, no thread)."""

    def __init__(self, end: Any) -> None:
        """end: a PipeEnd (read() -> bytes, write(bytes) -> int, close())."""
        super().__init__()
        self._end = end

    def read(self) -> bytes:
        """What the peer wrote since the last read."""
        return self._end.read()

    def write(self, data: bytes) -> bool:
        """Queue data for the peer (False once closed)."""
        return self._end.write(data) > 0

    def close(self) -> None:
        """Close our end."""
        self._end.close()


def open_transport(spec: MavlinkLinkSpec, *, pipe: Any = None,
                   connect_timeout_s: float = 3.0) -> Any:
    """Open the transport of a parsed link string (OSError naming the address on failure)."""
    if spec.kind == "pipe":
        if pipe is None:
            raise ValueError("link = 'mavlink:pipe': expected a pipe=PipeEnd option "
                             "(in-process lockstep SIL only)")
        return PipeTransport(pipe)
    where = f"{spec.host}:{spec.port}" if spec.host else spec.device
    try:
        if spec.kind == "tcp":
            return TcpTransport(spec.host, spec.port, connect_timeout_s)
        if spec.kind == "tcpin":
            return TcpInTransport(spec.host, spec.port)
        if spec.kind in ("udpin", "udpout"):
            return UdpTransport(spec.host, spec.port, listen=spec.kind == "udpin")
        return SerialTransport(spec.device, spec.options.get("baud", 115200))
    except (OSError, ImportError) as exc:
        text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise OSError(f"cannot open MAVLink {spec.kind} {where}: {text}") from None
