"""Bus-off on the controller side: sends raise inside the bus, the link never raises, error frames
take the link down at once, and it comes back only after RECOVER_GOOD_FRAMES good frames."""

from __future__ import annotations

import uuid

from bridge.bus import LockstepBus
from bridge.can_link import RECOVER_GOOD_FRAMES, CanLink
from bridge.codec import Codec
from controller.types import DiffDriveCommand, DriveMode, ImuSample
from firmware_sim.scenario import Window
from tools.fault_bus import BusOffBus

CODEC = Codec()


class SimTime:
    """A settable sim clock [s]."""

    def __init__(self) -> None:
        self.t_s = 0.0

    def now(self) -> float:
        return self.t_s


def test_busoff_window_downs_the_link_and_recovery_needs_good_frames() -> None:
    channel = f"busoff-{uuid.uuid4().hex[:8]}"
    clock = SimTime()
    vehicle = LockstepBus(channel)
    wrapped = BusOffBus(LockstepBus(channel), (Window(1.0, 0.5),), clock.now)
    link = CanLink(wrapped, clock_now=clock.now, mode="poll")
    counter = 0

    def vehicle_sends(n: int) -> None:
        nonlocal counter
        for _ in range(n):
            vehicle.send_frame(*CODEC.encode(ImuSample(0.0, 0.1, 0.0, 0.0), counter))
            counter = (counter + 1) % 16

    cmd = DiffDriveCommand(DriveMode.DRIVE, 0.1, 0.1)
    try:
        vehicle_sends(3)
        assert link.read().health.up and link.write(cmd)
        clock.t_s = 1.2  # inside the bus-off
        assert link.write(cmd) is False  # the bus raised; the link counted it
        m = link.read()
        assert not m.health.up and "error_frames=1" in m.health.detail
        assert wrapped.send_errors == 1 and wrapped.error_frames == 1
        clock.t_s = 1.6  # the bus is back
        assert link.write(cmd) is True
        vehicle_sends(RECOVER_GOOD_FRAMES - 1)
        assert not link.read().health.up  # one good frame short
        vehicle_sends(1)
        assert link.read().health.up
    finally:
        link.close()
        vehicle.shutdown()


def test_busoff_over_a_bus_without_send_frame_sends_with_send() -> None:
    # a virtual bus has no send_frame: the wrapper sets it to None and the link must use send()
    import can

    channel = f"busoff-virtual-{uuid.uuid4().hex[:8]}"
    clock = SimTime()
    peer = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    wrapped = BusOffBus(can.Bus(interface="virtual", channel=channel), (Window(1.0, 0.5),),
                        clock.now)
    assert wrapped.send_frame is None
    link = CanLink(wrapped, clock_now=clock.now, mode="poll")
    cmd = DiffDriveCommand(DriveMode.DRIVE, 0.1, 0.1)
    try:
        assert link.write(cmd) is True
        msg = peer.recv(timeout=1.0)
        assert msg is not None and msg.arbitration_id == CODEC.encode(cmd, 0)[0]
        clock.t_s = 1.2  # inside the bus-off: the wrapper's send raises, the link counts it
        assert link.write(cmd) is False and wrapped.send_errors == 1
    finally:
        link.close()
        peer.shutdown()
