"""Open a python-can bus from a link string: `can:INTERFACE:CHANNEL[?key=value&...]`.

    can:virtual:dock0                     in-process virtual bus (python-can "virtual")
    can:virtual                           same, channel "dock0"
    can:lockstep:dock0                    in-process lockstep bus (bridge.bus.LockstepBus)
    can:lockstep                          same, channel "dock0"
    can:socketcan:vcan0                   Linux SocketCAN (vcan0, can0, ...)
    can:remote:ws://127.0.0.1:54701/      python-can-remote client (interface "remote",
                                          channel = the server's ws:// URL)
    can:pcan:PCAN_USBBUS1?bitrate=500000  any other python-can interface, options as a query

Query values are converted to int, float or bool ("true"/"false") where they look like one;
keyword options passed to open_bus override the query. The backend is imported lazily by
python-can's interface registry (can.Bus(interface=...)). No controller import.

FastCopyMessage: a can.Message whose deep copy is cheap. python-can's virtual bus deep-copies
every sent frame once per receiver; can.Message.__deepcopy__ copies its bytearray payload with
copy.deepcopy's generic reduce protocol, which is most of the send cost in a lockstep SIL. The
subclass copies the payload with bytearray(data) instead -- the same independent copy, python-can
unchanged -- and behaves as a can.Message everywhere else.

LockstepBus (`can:lockstep:CHANNEL`): a python-can bus (a can.BusABC subclass, no change to
python-can) with the virtual bus's semantics -- every frame goes to every other bus on the
channel, FIFO, not back to the sender unless receive_own_messages, timestamp = time.time(),
is_rx set, an independent payload copy per receiver -- built for single-threaded lockstep runs:
recv(timeout=0) is a deque pop and send builds one plain can.Message per receiver, no locks,
no deepcopy. A recv with a timeout polls every POLL_S, so a Notifier thread works too (with up
to 1 ms extra latency); use the virtual bus or SocketCAN for real-time work.

LockstepBus frame API (the lockstep hot path, used by bridge.can_link and firmware_sim when
the bus has it): `send_frame(arb_id, data)` = send(can.Message(arbitration_id=arb_id,
data=data, is_extended_id=False)) without building any can.Message, and `drain_frames()`
hands over every queued frame at once as (key, data, timestamp, message | None) tuples:
key = arbitration ID | FRAME_EXTENDED | FRAME_REMOTE | FRAME_ERROR flags, data = immutable
bytes (b"" for remote frames). A frame sent with send_frame is queued as a tuple and becomes a
can.Message only if a receiver asks for one (recv()), so both APIs can be mixed on a channel.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from copy import deepcopy
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qsl

import can

FRAME_EXTENDED = 1 << 29
"""drain_frames key flag: 29-bit identifier."""
FRAME_REMOTE = 1 << 30
"""drain_frames key flag: remote frame (data b"")."""
FRAME_ERROR = 1 << 31
"""drain_frames key flag: error frame."""
LockstepEntry = tuple[int, bytes, float, "can.Message | None"]
"""A queued LockstepBus frame: (key, data, timestamp [s], message or None for a plain frame)."""

DEFAULT_VIRTUAL_CHANNEL = "dock0"
"""Channel used by `can:virtual` (and `can:lockstep`) without a channel."""
LOCKSTEP_INTERFACE = "lockstep"
"""Interface name of LockstepBus in link strings (handled here, not by python-can)."""


@dataclass(frozen=True, slots=True)
class BusSpec:
    """A parsed `can:` link string: python-can interface, channel and options."""

    interface: str
    channel: str
    options: dict[str, Any] = field(default_factory=dict)


class FastCopyMessage(can.Message):
    """can.Message with a cheap __deepcopy__ (payload copied by bytearray(); see module doc)."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> FastCopyMessage:
        """An independent copy: same fields, new payload bytearray, channel deep-copied."""
        channel = self.channel
        if channel is not None and not isinstance(channel, str | int):
            channel = deepcopy(channel, memo)
        return FastCopyMessage(
            timestamp=self.timestamp, arbitration_id=self.arbitration_id,
            is_extended_id=self.is_extended_id, is_remote_frame=self.is_remote_frame,
            is_error_frame=self.is_error_frame, channel=channel, dlc=self.dlc,
            data=bytearray(self.data), is_fd=self.is_fd, is_rx=self.is_rx,
            bitrate_switch=self.bitrate_switch,
            error_state_indicator=self.error_state_indicator)


_lockstep_channels: dict[Any, list[LockstepBus]] = {}
_lockstep_lock = threading.Lock()


class LockstepBus(can.BusABC):
    """In-process bus like python-can's virtual bus, without its locks and deep copies.

    See the module docstring. channel: any hashable name; rx_queue_size: 0 = unbounded, else
    a send that finds a receiver's queue full raises can.CanOperationError (like virtual).
    """

    POLL_S = 0.001
    """Poll period of a recv() with a timeout [s]."""

    def __init__(self, channel: Any = DEFAULT_VIRTUAL_CHANNEL,
                 receive_own_messages: bool = False, rx_queue_size: int = 0,
                 **kwargs: Any) -> None:
        """Join `channel` (created on first use)."""
        if not (isinstance(rx_queue_size, int) and rx_queue_size >= 0):
            raise ValueError(f"rx_queue_size = {rx_queue_size!r}: expected an int >= 0 "
                             "(0 = unbounded)")
        self.channel_id = channel
        self.channel_info = f"Lockstep bus channel {channel}"
        self.receive_own_messages = bool(receive_own_messages)
        self._rx_queue_size = rx_queue_size
        self._queue: deque[LockstepEntry] = deque()
        self._open = True
        super().__init__(channel=channel, **kwargs)
        self._others: tuple[LockstepBus, ...] = ()
        """The other buses on the channel: the receivers of a frame sent here (_rewire)."""
        with _lockstep_lock:
            self._peers = _lockstep_channels.setdefault(channel, [])
            self._peers.append(self)
            _rewire(self._peers)

    def _closed_error(self) -> can.CanOperationError:
        return can.CanOperationError("Cannot operate on a closed bus")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue an independent copy of `msg` [timestamp = time.time()] for every receiver."""
        if not self._open:
            raise self._closed_error()
        ts = time.time()
        full = False
        key = msg.arbitration_id
        if msg.is_extended_id:
            key |= FRAME_EXTENDED
        if msg.is_remote_frame:
            key |= FRAME_REMOTE
        if msg.is_error_frame:
            key |= FRAME_ERROR
        data = b"" if msg.is_remote_frame else bytes(msg.data)
        for bus in self._peers:
            if bus is self and not self.receive_own_messages:
                continue
            q = bus._queue
            if bus._rx_queue_size and len(q) >= bus._rx_queue_size:
                full = True
                continue
            q.append((key, data, ts, can.Message(
                timestamp=ts, arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                data=bytearray(msg.data), is_fd=msg.is_fd, is_rx=bus is not self,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator)))
        if full:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def send_frame(self, arb_id: int, data: bytes) -> None:
        """send() of a classic data frame (11-bit `arb_id`, payload `data`) without a Message."""
        if not self._open:
            raise self._closed_error()
        if data.__class__ is not bytes:
            data = bytes(data)
        entry = (arb_id, data, time.time(), None)
        full = False
        for bus in self._others:
            q = bus._queue
            if bus._rx_queue_size and len(q) >= bus._rx_queue_size:
                full = True
            else:
                q.append(entry)
        if self.receive_own_messages:
            q = self._queue
            if self._rx_queue_size and len(q) >= self._rx_queue_size:
                full = True
            else:
                q.append((arb_id, data, entry[2], self._message(entry, is_rx=False)))
        if full:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def _message(self, entry: LockstepEntry, is_rx: bool = True) -> can.Message:
        """The can.Message of a queued entry (built now for a plain send_frame entry)."""
        msg = entry[3]
        if msg is not None:
            return msg
        arb_id, data, ts, _ = entry
        return can.Message(timestamp=ts, arbitration_id=arb_id, is_extended_id=False,
                           channel=self.channel_id, dlc=len(data), data=bytearray(data),
                           is_rx=is_rx)

    def drain_frames(self) -> deque[LockstepEntry]:
        """Every queued frame, oldest first, as (key, data, timestamp, message | None); empties
        the queue (see the module docstring; bus filters apply as in recv)."""
        if not self._open:
            raise self._closed_error()
        q = self._queue
        if not q:
            return q
        self._queue = deque()
        if self._filters:
            match = self._matches_filters
            return deque(e for e in q if match(self._message(e)))
        return q

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Next frame, or None after `timeout` [s] (0: never waits; None: waits forever)."""
        if self._filters:  # python-can's own filtering loop over _recv_internal
            return super().recv(timeout)
        if not self._open:
            raise self._closed_error()
        q = self._queue
        if q:
            return self._message(q.popleft())
        if timeout == 0:
            return None
        return self._recv_internal(timeout)[0]

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._open:
            raise self._closed_error()
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._queue:
            if deadline is not None and time.monotonic() >= deadline:
                return None, False
            time.sleep(self.POLL_S)
            if not self._open:
                raise self._closed_error()
        return self._message(self._queue.popleft()), False

    def shutdown(self) -> None:
        """Leave the channel; idempotent."""
        super().shutdown()
        if self._open:
            self._open = False
            with _lockstep_lock:
                self._peers.remove(self)
                _rewire(self._peers)
                self._others = ()
                if not self._peers:
                    _lockstep_channels.pop(self.channel_id, None)


def _rewire(peers: list[LockstepBus]) -> None:
    """Give every bus of a channel (`peers`, after a join or a leave) its receivers: the
    other buses on the channel, in joining order (caller holds _lockstep_lock)."""
    for bus in peers:
        bus._others = tuple(b for b in peers if b is not bus)


def _convert(value: str) -> Any:
    low = value.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    for conv in (int, float):
        try:
            return conv(value)
        except ValueError:
            pass
    return value


def parse_can_link(link: str) -> BusSpec:
    """Parse `can:INTERFACE:CHANNEL[?opts]` into a BusSpec; ValueError naming what is wrong."""
    if not isinstance(link, str) or not link.startswith("can:"):
        raise ValueError(f"link = {link!r}: expected 'can:INTERFACE:CHANNEL', e.g. "
                         "'can:virtual:dock0', 'can:socketcan:vcan0', "
                         "'can:remote:ws://127.0.0.1:54701/'")
    rest = link[4:]
    interface, _, channel = rest.partition(":")
    if not interface:
        raise ValueError(f"link = {link!r}: missing interface after 'can:'; expected one of "
                         f"{sorted(can.VALID_INTERFACES)}")
    if interface not in can.VALID_INTERFACES and interface != LOCKSTEP_INTERFACE:
        raise ValueError(f"link = {link!r}: interface {interface!r} is not a python-can "
                         f"interface; expected one of "
                         f"{sorted({*can.VALID_INTERFACES, LOCKSTEP_INTERFACE})}")
    options: dict[str, Any] = {}
    if "?" in channel:
        channel, _, query = channel.rpartition("?")
        try:
            pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=True)
        except ValueError:
            raise ValueError(f"link = {link!r}: option string {query!r}: expected "
                             "key=value pairs joined by '&'") from None
        options = {k: _convert(v) for k, v in pairs}
    if not channel:
        if interface not in ("virtual", LOCKSTEP_INTERFACE):
            raise ValueError(f"link = {link!r}: missing channel; expected "
                             f"'can:{interface}:CHANNEL'")
        channel = DEFAULT_VIRTUAL_CHANNEL
    if interface == "remote" and "://" not in channel:
        raise ValueError(f"link = {link!r}: remote channel {channel!r}: expected a URL like "
                         "ws://127.0.0.1:54701/")
    return BusSpec(interface, channel, options)


def open_bus(link: str, **opts: Any) -> can.BusABC:
    """Open the python-can bus named by `link` (see module docstring); opts override the query."""
    spec = parse_can_link(link)
    kwargs = {**spec.options, **opts}
    if spec.interface == LOCKSTEP_INTERFACE:
        return LockstepBus(channel=spec.channel, **kwargs)
    return can.Bus(interface=spec.interface, channel=spec.channel, **kwargs)
