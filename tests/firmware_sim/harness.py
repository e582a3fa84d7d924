"""Lockstep test harness: a VehicleSim and a scripted controller on a private virtual bus."""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import can

from bridge.wire import RxResult, Wire
from firmware_sim.scenario import Scenario
from firmware_sim.vehicle import VehicleSim

_CHANNELS = itertools.count()
WIRE = Wire()


class Harness:
    """VehicleSim on one end of a virtual bus, a scripted controller (bridge.wire) on the other."""

    def __init__(self, scenario: Scenario | None = None, seed: int = 0) -> None:
        channel = f"fwsim-test-{next(_CHANNELS)}"
        self.bus_vehicle = can.Bus(interface="virtual", channel=channel)
        self.bus_ctrl = can.Bus(interface="virtual", channel=channel)
        self.frames: list[tuple[float, int, bytes]] = []
        self.sim = VehicleSim(scenario or Scenario(), self.bus_vehicle, seed,
                              tap=lambda t, a, d: self.frames.append((t, a, d)), wire=WIRE)
        self.sender = WIRE.sender()
        self.receiver = WIRE.receiver("VEH")
        self.sent: list[tuple[int, bytes]] = []

    def send(self, name: str, signals: Mapping[str, float]) -> tuple[int, bytes]:
        """Encode (next alive counter) and send one controller frame; return (arb_id, data)."""
        arb_id, data = self.sender.encode(name, signals)
        self.send_raw(arb_id, data)
        return arb_id, data

    def send_raw(self, arb_id: int, data: bytes) -> None:
        """Put raw bytes on the bus (replays, corrupted frames)."""
        self.bus_ctrl.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))
        self.sent.append((arb_id, data))

    def dd(self, left: float, right: float, mode: int = 1) -> tuple[int, bytes]:
        """Send a DD_CMD."""
        return self.send("DD_CMD", {"Mode": mode, "LeftSpeed": left, "RightSpeed": right})

    def clear(self) -> tuple[int, bytes]:
        """Send CTRL_HB with ClearWatchdog = 1."""
        return self.send("CTRL_HB", {"Phase": 1, "FaultCode": 0, "ClearWatchdog": 1})

    def read(self) -> list[RxResult]:
        """Every vehicle frame waiting on the controller's end, E2E-checked and decoded."""
        out = []
        while (msg := self.bus_ctrl.recv(timeout=0)) is not None:
            out.append(self.receiver.receive(msg.arbitration_id, bytes(msg.data)))
        return out

    def close(self) -> None:
        """Shut both bus ends down."""
        self.bus_vehicle.shutdown()
        self.bus_ctrl.shutdown()
