"""CanLink: the VehicleLink seam over a python-can bus (read -> Measurements, write(Command)).

Receive modes:
  notifier  a python-can Notifier thread stamps each frame with clock_now() on arrival and
            puts it in a bounded thread-safe queue; read() drains it (real-time use).
  poll      read() drains bus.recv(timeout=0) itself and stamps with clock_now() (lockstep SIL:
            deterministic, sim time, no thread).

Every frame goes through the E2E receiver (bridge.wire.WireReceiver, vehicle -> controller
messages); only OK and OK_SOME_LOST frames become measurements. Receive timestamps t_s come
from the clock_now() callable (the Clock), never from msg.timestamp. ODOM's VehicleTime is
unwrapped (non-decreasing t_vehicle_s). Measurements.ages_s gives, per stream, the age of the
newest valid frame at read time (inf if none yet).

Sends call bus.send(msg, timeout=send_timeout_s); can.CanError (incl. a full TX buffer) and
OSError are counted in LinkHealth.tx_errors and surfaced in health/stats, never raised.
Encoding errors (a command outside the DBC ranges) do raise ValueError: that is a bug in the
caller, and sending nothing silently would hide it.

Optional raw logging (log_path): every frame received (accepted or not) and every frame sent,
timestamped on the link clock, through python-can's writers (can.Logger picks the format by
suffix: .log = candump -L text, .blf = Vector binary, also .asc/.csv/.trc).

LinkHealth: rx_ok = OK + OK_SOME_LOST frames; rx_rejected = REPEATED + WRONG_SEQUENCE +
CRC_ERROR + WRONG_LENGTH (frames on our IDs that failed E2E; foreign IDs are counted as
unknown_id in stats() only); up = not closed, no receive error since the last good frame,
fewer than UP_TX_ERROR_LIMIT consecutive send failures, and at least RECOVER_GOOD_FRAMES good
frames received since the latest error frame (a bus-off or a failing bus announces itself
with error frames: the link is down from the first one).
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from itertools import repeat
from operator import sub
from pathlib import Path
from typing import Any

import can
from can.util import channel2int

from bridge import e2e
from bridge.bus import FRAME_ERROR, FRAME_REMOTE, FastCopyMessage
from bridge.codec import MESSAGE_OF_TYPE, Codec, FrameDecoder
from bridge.e2e import COUNTER_MODULO, E2EStatus
from bridge.wire import VEHICLE_NODE, Wire
from controller.types import (
    STREAMS,
    AckermannCommand,
    ControllerHeartbeat,
    DiffDriveCommand,
    LinkHealth,
    Measurements,
)

MODES = ("notifier", "poll")
"""Receive modes of CanLink."""
UP_TX_ERROR_LIMIT = 5
"""Consecutive send failures after which health.up turns False."""
RECOVER_GOOD_FRAMES = 10
"""Good (OK / OK_SOME_LOST) frames needed after an error frame before health.up is True again."""
_EXTENDED_ID_FLAG = 1 << 29  # never a DBC data ID: extended frames classify as UNKNOWN_ID
_OK = E2EStatus.OK
_OK_SOME_LOST = E2EStatus.OK_SOME_LOST
_UNKNOWN_ID = E2EStatus.UNKNOWN_ID
_COMMANDS = ("DD_CMD", "ACK_CMD", "CTRL_HB")
_CAN_STREAMS = STREAMS[:5]
"""The streams a CAN link feeds (Measurements fields 1..5, the DBC's measurement messages)."""


Writable = DiffDriveCommand | AckermannCommand | ControllerHeartbeat


class _RxListener(can.Listener):
    """Notifier callback: stamp with the link clock and enqueue; never blocks."""

    def __init__(self, link: CanLink) -> None:
        self._link = link

    def on_message_received(self, msg: can.Message) -> None:
        """Stamp `msg` with clock_now() [s] and enqueue it (drop and count if the queue is full)."""
        link = self._link
        try:
            link._rxq.put_nowait((link._now(), msg))
        except queue.Full:
            link._rx_overflow += 1
        link._rx_error_pending = False

    def on_error(self, exc: Exception) -> None:
        """Record a receive error (e.g. the remote server went away); throttle retries."""
        link = self._link
        link._rx_errors += 1
        link._last_rx_error = f"{type(exc).__name__}: {exc}"
        link._rx_error_pending = True
        time.sleep(0.05)

    def stop(self) -> None:
        """Nothing to release."""


class CanLink:
    """VehicleLink over a python-can bus: E2E-checked, timestamped, non-raising sends."""

    def __init__(self, bus: can.BusABC, *, clock_now: Callable[[], float],
                 wire: Wire | None = None, mode: str = "notifier",
                 log_path: str | Path | None = None, log_channel: str = "can0",
                 send_timeout_s: float = 0.005, rx_queue_size: int = 10000,
                 own_bus: bool = True, poly: int = e2e.CRC_POLY) -> None:
        """Wrap `bus`; clock_now() [s] stamps receptions; mode "notifier" or "poll".

        send_timeout_s bounds each bus.send [s]; rx_queue_size bounds the notifier queue
        [frames]; own_bus: close() shuts the bus down too; poly: CRC-8 polynomial of both
        directions (default CRC-8H2F 0x2F; e2e.CRC_POLY_J1850 = 0x1D must match the vehicle).
        """
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}: expected one of {MODES}")
        if not (isinstance(send_timeout_s, int | float) and 0 <= send_timeout_s <= 1.0):
            raise ValueError(f"send_timeout_s = {send_timeout_s!r}: expected 0..1 s")
        if not (isinstance(rx_queue_size, int) and rx_queue_size >= 1):
            raise ValueError(f"rx_queue_size = {rx_queue_size!r}: expected an int >= 1")
        if not callable(clock_now):
            raise ValueError(f"clock_now = {clock_now!r}: expected a callable returning seconds")
        e2e.crc_table(poly)  # validates poly
        self.bus = bus
        self.mode = mode
        # bridge.bus.LockstepBus frame API (poll mode only; None on any other bus)
        # LockstepBus.send_frame sends without building a can.Message; any other bus (or a
        # wrapper that sets send_frame to None, e.g. tools.fault_bus over a virtual bus): send()
        send_frame = getattr(bus, "send_frame", None)
        self._send_frame: Callable[[int, bytes], None] = (
            send_frame if send_frame is not None else self._send_message)
        self._drain: Callable[[], Any] | None = (getattr(bus, "drain_frames", None)
                                                 if mode == "poll" else None)
        self.poly = poly
        self.codec = Codec(wire, poly)
        self.wire = self.codec.wire
        self._now = clock_now
        self._decoder = FrameDecoder(self.codec, _CAN_STREAMS, VEHICLE_NODE, poly)
        self._rx = self._decoder.receiver
        self._counts = self._rx.counts  # frames per E2E status (the receiver's live dict)
        self._deliver = self._decoder.deliver
        self._unwrap = self._decoder.unwrap
        self._last_t = self._decoder.last_t  # newest accepted frame per stream [s]
        # CAN ID of each command type this link writes (one lookup per write)
        self._tx_ids = {typ: self.wire.message(name).arb_id
                        for typ, name in MESSAGE_OF_TYPE.items()
                        if name in _COMMANDS and name in self.wire.messages}
        self._tx_next = dict.fromkeys(self._tx_ids.values(), 0)  # alive counter per CAN ID
        self._send_timeout_s = float(send_timeout_s)
        self._own_bus = own_bus
        self._detail_key: tuple[Any, ...] | None = None
        self._detail = ""
        self._closed = False
        # counters (written by the loop thread, except the _rx_* ones by the notifier thread)
        self._tx_ok = 0
        self._tx_errors = 0
        self._tx_consecutive_errors = 0
        self._last_tx_error = ""
        self._error_frames = 0
        self._good_at_error: int | None = None  # rx_ok count at the latest error frame
        self._rx_overflow = 0
        self._rx_errors = 0
        self._last_rx_error = ""
        self._rx_error_pending = False
        self._log_lock = threading.Lock()
        self.log_path = Path(log_path) if log_path is not None else None
        self._log_channel: str | None = log_channel
        if self.log_path is not None and self.log_path.suffix.lower() == ".blf":
            # python-can's BLF writer stores the channel's trailing number as a uint16
            # (e.g. "can0" -> 0); a name such as "sil-1a2b345678" would make it raise, so such
            # names fall back to the writer's default channel
            n = channel2int(log_channel)
            if n is not None and not 0 <= n <= 0xFFFF:
                self._log_channel = None
        self._log: Any = None
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = can.Logger(str(self.log_path))
            self._drain = None  # the raw log writes can.Messages: read() takes the recv() path
        self._rxq: queue.Queue[tuple[float, can.Message]] = queue.Queue(maxsize=rx_queue_size)
        self._notifier: can.Notifier | None = None
        if mode == "notifier":
            self._notifier = can.Notifier(bus, [_RxListener(self)], timeout=0.1)

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> CanLink:
        """Use as a context manager: close() on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the link."""
        self.close()

    # ------------------------------------------------------------------ receive
    def read(self, until_s: float | None = None) -> Measurements:
        """Measurements received since the previous read (oldest first) plus freshness.

        until_s [s, link clock]: in notifier mode, keep collecting until then if it is in the
        future (blocking at most that long); None or a past time returns at once. Poll mode
        never waits (lockstep: time does not advance inside read).
        """
        buckets: tuple[list[Any], ...] = ([], [], [], [], [])
        if not self._closed:
            if self._drain is not None:  # a LockstepBus in poll mode, no raw log
                self._process_drained(buckets)
            else:
                self._process(self._poll_frames() if self.mode == "poll"
                              else self._queued_frames(until_s), buckets)
        return self._measurements(self._now(), buckets)

    def _process_drained(self, buckets: tuple[list[Any], ...]) -> None:
        """Poll mode on a LockstepBus: _process over bus.drain_frames(), no can.Message."""
        try:
            frames = self._drain()
        except (can.CanError, OSError) as exc:
            self._rx_errors += 1
            self._last_rx_error = f"{type(exc).__name__}: {exc}"
            self._rx_error_pending = True
            return
        if not frames:
            return
        self._rx_error_pending = False
        t_s = self._now()
        deliver = self._deliver
        for key, data, _, _ in frames:
            if key >= FRAME_REMOTE:  # flagged: error frame, or remote frame (data b"")
                if key & FRAME_ERROR:
                    self._error_frame()
                    continue
                key &= ~FRAME_REMOTE
            deliver(key, data, t_s, buckets)

    def _error_frame(self) -> None:
        """Count an error frame; the link is down until RECOVER_GOOD_FRAMES good frames follow."""
        self._error_frames += 1
        c = self._rx.counts
        self._good_at_error = c[_OK] + c[_OK_SOME_LOST]

    def _poll_frames(self) -> Iterator[tuple[float, can.Message]]:
        """Drain bus.recv(timeout=0), stamping every frame with one clock_now() [s]."""
        t = self._now()
        recv = self.bus.recv
        while True:
            try:
                msg = recv(timeout=0)
            except (can.CanError, OSError) as exc:
                self._rx_errors += 1
                self._last_rx_error = f"{type(exc).__name__}: {exc}"
                self._rx_error_pending = True
                return
            if msg is None:
                return
            self._rx_error_pending = False
            yield t, msg

    def _queued_frames(self, until_s: float | None) -> Iterator[tuple[float, can.Message]]:
        """Drain the notifier queue (frames stamped on arrival); wait until until_s [s]."""
        q = self._rxq
        while True:
            try:
                yield q.get_nowait()
            except queue.Empty:
                if until_s is None:
                    return
                remaining = until_s - self._now()
                if remaining <= 0:
                    return
                try:
                    yield q.get(timeout=remaining)
                except queue.Empty:
                    return

    def _process(self, frames: Iterable[tuple[float, can.Message]],
                 buckets: tuple[list[Any], ...]) -> None:
        """E2E-check, decode and bucket every (receive time [s], frame) of `frames`."""
        deliver = self._deliver
        for t_s, msg in frames:
            if self._log is not None:
                self._log_frame(t_s, msg, is_rx=True)
            if msg.is_error_frame:
                self._error_frame()
                continue
            arb_id = msg.arbitration_id
            if msg.is_extended_id:
                arb_id |= _EXTENDED_ID_FLAG
            data = b"" if msg.is_remote_frame else msg.data
            deliver(arb_id, data, t_s, buckets)

    def _measurements(self, now: float, buckets: tuple[list[Any], ...]) -> Measurements:
        """Measurements at `now` [s]: the buckets (STREAMS order) as tuples, ages, health."""
        # ages_s: now - newest accepted frame per stream (now - (-inf) = inf: none yet);
        # _last_t has one entry per _CAN_STREAMS name (zip without keywords: a keyword
        # argument costs zip a dict per call). Positional; the field order is pinned by
        # tests/bridge/test_can_link.py::test_seam_field_order_used_positionally
        ages = dict(zip(_CAN_STREAMS, map(sub, repeat(now), self._last_t)))  # noqa: B905
        return Measurements(now, *map(tuple, buckets), ages, self.health)

    # ------------------------------------------------------------------ send
    def write(self, cmd: Writable) -> bool:
        """Send a command or heartbeat; True if the bus took it (errors counted, not raised).

        ValueError if a field is outside its DBC range (a caller bug).
        """
        try:
            arb_id = self._tx_ids[type(cmd)]
        except KeyError:
            self.codec.message_name(cmd)  # ValueError for a type the codec does not know
            raise ValueError(f"cmd of type {type(cmd).__name__}: expected DiffDriveCommand, "
                             "AckermannCommand or ControllerHeartbeat") from None
        counter = self._tx_next[arb_id]
        _, data = self.codec.encode(cmd, counter)  # ValueError (naming the field) before counting
        self._tx_next[arb_id] = (counter + 1) % COUNTER_MODULO
        if self._closed:
            self._tx_errors += 1
            self._last_tx_error = "link closed"
            return False
        try:
            self._send_frame(arb_id, data)
        except (can.CanError, OSError) as exc:
            self._tx_errors += 1
            self._tx_consecutive_errors += 1
            self._last_tx_error = f"{type(exc).__name__}: {exc}"
            return False
        self._tx_ok += 1
        self._tx_consecutive_errors = 0
        if self._log is not None:
            self._log_frame(self._now(), can.Message(arbitration_id=arb_id, data=data,
                                                     is_extended_id=False), is_rx=False)
        return True

    def _send_message(self, arb_id: int, data: bytes) -> None:
        """bus.send of a classic data frame (the send of a bus without send_frame)."""
        self.bus.send(FastCopyMessage(arbitration_id=arb_id, data=data, is_extended_id=False),
                      timeout=self._send_timeout_s)

    # ------------------------------------------------------------------ logging
    def _log_frame(self, t_s: float, msg: can.Message, is_rx: bool) -> None:
        rec = can.Message(timestamp=t_s, arbitration_id=msg.arbitration_id,
                          is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                          is_error_frame=msg.is_error_frame, dlc=msg.dlc,
                          data=None if msg.is_remote_frame else msg.data,
                          is_rx=is_rx, channel=self._log_channel, check=False)
        with self._log_lock:
            if self._log is not None:
                self._log.on_message_received(rec)

    # ------------------------------------------------------------------ health
    @property
    def e2e_counts(self) -> dict[str, int]:
        """Frames received per E2E status name (lower case), e.g. {"ok": 10, "crc_error": 1}."""
        return {s.name.lower(): n for s, n in self._rx.counts.items()}

    @property
    def health(self) -> LinkHealth:
        """Link counters now (see module docstring)."""
        c = self._counts
        ok, some_lost, unknown = c[_OK], c[_OK_SOME_LOST], c[_UNKNOWN_ID]
        total = sum(c.values())
        pending = self._rx_error_pending
        # every counter in the detail text only grows, so their sum changes iff one does
        key = (total - ok + self._rx_overflow + self._rx_errors + self._error_frames
               + self._unwrap.backsteps, self._last_tx_error, pending and self._last_rx_error,
               self._closed)
        if key != self._detail_key:  # rebuilt only when a non-OK counter changed
            self._detail_key = key
            self._detail = self._detail_text()
        up = (not self._closed and not pending
              and self._tx_consecutive_errors < UP_TX_ERROR_LIMIT
              and (self._good_at_error is None
                   or ok + some_lost - self._good_at_error >= RECOVER_GOOD_FRAMES))
        return LinkHealth(up, ok + some_lost, total - ok - some_lost - unknown, self._tx_ok,
                          self._tx_errors, self._detail)  # positional: see _measurements

    def _detail_text(self) -> str:
        c = self._rx.counts
        parts = [f"{s.name.lower()}={c[s]}" for s in E2EStatus
                 if s is not E2EStatus.OK and c[s]]
        for label, n in (("rx_overflow", self._rx_overflow), ("rx_errors", self._rx_errors),
                         ("error_frames", self._error_frames),
                         ("time_backsteps", self._unwrap.backsteps)):
            if n:
                parts.append(f"{label}={n}")
        if self._last_tx_error:
            parts.append(f"last_tx_error={self._last_tx_error!r}")
        if self._rx_error_pending and self._last_rx_error:
            parts.append(f"last_rx_error={self._last_rx_error!r}")
        if self._closed:
            parts.append("closed")
        return " ".join(parts)

    def stats(self) -> dict[str, Any]:
        """All counters as a plain dict (for logs and JSON summaries)."""
        return {
            "mode": self.mode,
            "e2e": self.e2e_counts,
            "tx_ok": self._tx_ok,
            "tx_errors": self._tx_errors,
            "last_tx_error": self._last_tx_error,
            "rx_overflow": self._rx_overflow,
            "rx_errors": self._rx_errors,
            "last_rx_error": self._last_rx_error,
            "error_frames": self._error_frames,
            "vehicle_time_backsteps": self._unwrap.backsteps,
            "log_path": str(self.log_path) if self.log_path else None,
        }

    # ------------------------------------------------------------------ close
    def close(self) -> None:
        """Stop the notifier, flush the raw log and (if owned) shut the bus down; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
            self._notifier = None
        with self._log_lock:
            if self._log is not None:
                log, self._log = self._log, None
                log.stop()
        if self._own_bus:
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
