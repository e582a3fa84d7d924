"""The controller's side of a CAN bus-off in lockstep SIL: its sends raise, error frames arrive.

firmware_sim's FrameFaults drops every frame of a `busoff` window on the vehicle side (a bus-off
controller neither sends nor receives). A real bus-off is also felt by the other node: its
transmit attempts fail (python-can raises can.CanOperationError) and its controller reports
error frames. `BusOffBus` wraps the controller's in-process bus (bridge.bus.LockstepBus or
python-can's virtual bus) and adds exactly that inside the same windows, on the sim clock:

- send() / send_frame() raise can.CanOperationError("bus-off ...") and are counted;
- each drain_frames() / recv() poll in a window delivers one error frame first (counted).

Outside the windows every call goes straight to the wrapped bus.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import can

from bridge.bus import FRAME_ERROR
from firmware_sim.scenario import Window


class BusOffBus:
    """A controller-side bus whose sends raise and which reports error frames during bus-off."""

    def __init__(self, bus: Any, windows: tuple[Window, ...], now_s: Callable[[], float]) -> None:
        """Wrap `bus`; `windows` are the bus-off periods [s]; now_s() is the sim clock [s]."""
        self._bus = bus
        self._windows = tuple((w.start_s, w.start_s + w.duration_s) for w in windows)
        self._now = now_s
        self.send_errors = 0
        """Sends refused because the bus was off."""
        self.error_frames = 0
        """Error frames delivered to the receiver."""
        self._last_error_t = -1.0
        self.channel_info = f"bus-off fault wrapper of {getattr(bus, 'channel_info', bus)}"
        if getattr(bus, "send_frame", None) is None:
            self.send_frame = None  # type: ignore[assignment]  # CanLink uses bus.send then
        if getattr(bus, "drain_frames", None) is None:
            self.drain_frames = None  # type: ignore[assignment]

    def off(self) -> bool:
        """True while the sim clock is inside a bus-off window."""
        t = self._now()
        return any(a <= t < b for a, b in self._windows)

    def _refuse(self) -> None:
        self.send_errors += 1
        raise can.CanOperationError(f"bus-off at t={self._now():.3f} s: transmit refused")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """bus.send, or can.CanOperationError while the bus is off."""
        if self.off():
            self._refuse()
        self._bus.send(msg, timeout=timeout)

    def send_frame(self, arb_id: int, data: bytes) -> None:
        """bus.send_frame (LockstepBus API), or can.CanOperationError while the bus is off."""
        if self.off():
            self._refuse()
        self._bus.send_frame(arb_id, data)

    def _error_due(self) -> bool:
        """True (and counted) once per sim time while the bus is off: an error frame is due."""
        t = self._now()
        if t == self._last_error_t or not self.off():
            return False
        self._last_error_t = t
        self.error_frames += 1
        return True

    def drain_frames(self) -> deque[Any]:
        """bus.drain_frames, preceded by one error frame per poll time while the bus is off."""
        frames = self._bus.drain_frames()
        if not self._error_due():
            return frames
        out: deque[Any] = deque([(FRAME_ERROR, b"", self._now(), None)])
        out.extend(frames)
        return out

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """bus.recv, preceded by one error frame per poll time while the bus is off."""
        if self._error_due():
            return can.Message(timestamp=self._now(), is_error_frame=True)
        return self._bus.recv(timeout)

    def shutdown(self) -> None:
        """Shut the wrapped bus down."""
        self._bus.shutdown()
