"""Open a python-can bus from a link string: `can:INTERFACE:CHANNEL[?key=value&...]`.

    can:virtual:dock0                     in-process virtual bus (python-can "virtual")
    can:virtual                           same, channel "dock0"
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
"""

from __future__ import annotations

from copy import deepcopy
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qsl

import can

DEFAULT_VIRTUAL_CHANNEL = "dock0"
"""Channel used by `can:virtual` without a channel."""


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
    if interface not in can.VALID_INTERFACES:
        raise ValueError(f"link = {link!r}: interface {interface!r} is not a python-can "
                         f"interface; expected one of {sorted(can.VALID_INTERFACES)}")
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
        if interface != "virtual":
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
    return can.Bus(interface=spec.interface, channel=spec.channel, **kwargs)
