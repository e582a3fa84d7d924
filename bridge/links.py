"""Build a VehicleLink from one link string (the registry of DESIGN.md "Seams").

    can:virtual:dock0 | can:lockstep:dock0 | can:socketcan:vcan0 |
    can:remote:ws://127.0.0.1:54701/ |
    can:INTERFACE:CHANNEL[?bitrate=500000]   -> bridge.can_link.CanLink
    mavlink:tcp:HOST:PORT | mavlink:tcpin:... | mavlink:udpin:... | mavlink:udpout:... |
    mavlink:/dev/ttyACM0?baud=115200 | mavlink:pipe  -> bridge.mavlink_link.MavlinkLink

Backends are imported lazily (python-can imports the interface on first use).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from controller.types import LinkHealth, Measurements

LINK_OPTIONS = ("mode", "log_path", "log_channel", "send_timeout_s", "rx_queue_size", "wire",
                "poly")
"""open_link keyword options consumed by the link; all others go to the python-can bus."""


@runtime_checkable
class VehicleLink(Protocol):
    """The seam between the control loop and a vehicle: read measurements, write commands."""

    def read(self, until_s: float | None = None) -> Measurements:
        """Measurements received since the previous read, plus freshness and health."""
        ...

    def write(self, cmd: Any) -> bool:
        """Send a command (or heartbeat); True if it went out. Never raises on bus errors."""
        ...

    def close(self) -> None:
        """Release the link (idempotent)."""
        ...

    @property
    def health(self) -> LinkHealth:
        """Counters and up/down state."""
        ...


def open_link(link: str, *, clock_now: Callable[[], float], **opts: Any) -> VehicleLink:
    """Open the vehicle link named by `link`; clock_now() [s] timestamps receptions.

    Link options (LINK_OPTIONS: mode="notifier"|"poll", log_path, log_channel,
    send_timeout_s, rx_queue_size, wire, poly) go to CanLink; every other keyword goes to the
    python-can bus (e.g. bitrate=500000), overriding the link string's query.
    """
    if not isinstance(link, str):
        raise ValueError(f"link = {link!r}: expected a string such as 'can:virtual:dock0'")
    scheme = link.split(":", 1)[0]
    if scheme == "can":
        from bridge.bus import open_bus, parse_can_link
        from bridge.can_link import CanLink

        spec = parse_can_link(link)  # validate before opening anything
        link_opts = {k: opts.pop(k) for k in LINK_OPTIONS if k in opts}
        link_opts.setdefault("log_channel", _log_channel_name(spec.interface, spec.channel))
        bus = open_bus(link, **opts)
        try:
            return CanLink(bus, clock_now=clock_now, **link_opts)
        except Exception:
            bus.shutdown()
            raise
    if scheme == "mavlink":
        from bridge.mavlink_links import open_mavlink_link

        return open_mavlink_link(link, clock_now=clock_now, **opts)
    raise ValueError(f"link = {link!r}: expected 'can:INTERFACE:CHANNEL' "
                     "(e.g. can:virtual:dock0, can:socketcan:vcan0, "
                     "can:remote:ws://127.0.0.1:54701/) or 'mavlink:...'")


def _log_channel_name(interface: str, channel: str) -> str:
    """A candump-friendly channel name for the raw log (no URL)."""
    if interface in ("socketcan", "virtual", "lockstep") and channel and " " not in channel:
        return Path(channel).name or interface
    return interface
