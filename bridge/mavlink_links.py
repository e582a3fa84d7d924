"""open_mavlink_link: a MavlinkLink from a 'mavlink:...' link string and keyword options.

Options (keywords; the link string's query may give the integer ones):
    source_system, source_component, target_system, target_component   (ids; see MavlinkLink)
    pipe=PipeEnd                    the transport of 'mavlink:pipe' (lockstep SIL)
    dock_link='mavlink:udpin:...'   a second link carrying LANDING_TARGET
    signer=Signer                   MAVLink 2 signing (bridge.mavlink_signing)
    session=SessionConfig           timeouts, stay_armed, stream rates
    tlog_path / log_path            raw .tlog of all traffic
    fiducial_dock, fiducial_id, command, cruise_speed_mps, connect_timeout_s, unix_time_s
CanLink-only options (mode, log_channel, ...) are accepted and ignored.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bridge.mavlink_link import MavlinkLink
from bridge.mavlink_transport import open_transport, parse_mavlink_link

_ID_KEYS = ("source_system", "source_component", "target_system", "target_component")
_LINK_KEYS = ("signer", "session", "fiducial_dock", "fiducial_id", "command",
              "cruise_speed_mps", "unix_time_s")
_IGNORED = ("mode", "log_channel", "send_timeout_s", "rx_queue_size", "wire", "poly")


def open_mavlink_link(link: str, *, clock_now: Callable[[], float], **opts: Any) -> MavlinkLink:
    """Open the MAVLink link named by `link` (ValueError for a bad string, OSError if the
    transport cannot be opened, both naming the link)."""
    spec = parse_mavlink_link(link)
    for key in _IGNORED:
        opts.pop(key, None)
    ids = {k: spec.options[k] for k in _ID_KEYS if k in spec.options}
    ids.update({k: opts.pop(k) for k in _ID_KEYS if k in opts})
    kwargs = {k: opts.pop(k) for k in _LINK_KEYS if k in opts}
    tlog = opts.pop("tlog_path", None) or opts.pop("log_path", None)
    opts.pop("log_path", None)
    connect_timeout_s = float(opts.pop("connect_timeout_s", 3.0))
    pipe = opts.pop("pipe", None)
    dock_link = opts.pop("dock_link", None)
    dock_pipe = opts.pop("dock_pipe", None)
    if opts:
        raise ValueError(f"link = {link!r}: unknown option(s) {', '.join(sorted(opts))}")
    dock_transport = None
    if dock_link is not None:
        dock_transport = open_transport(parse_mavlink_link(dock_link), pipe=dock_pipe,
                                        connect_timeout_s=connect_timeout_s)
    transport = open_transport(spec, pipe=pipe, connect_timeout_s=connect_timeout_s)
    try:
        return MavlinkLink(transport, clock_now=clock_now, dock_transport=dock_transport,
                           tlog_path=str(tlog) if tlog else None, **ids, **kwargs)
    except Exception:
        transport.close()
        if dock_transport is not None:
            dock_transport.close()
        raise
