"""MavlinkVehicle with signing: 0 of N unsigned, wrong-key, replayed, wrong-system commands act."""

from __future__ import annotations

import hashlib

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.mavlink_signing import SigCheck, Signer
from firmware_sim.mavlink_vehicle import signing_time_unix_s
from tests.firmware_sim.mavlink_client import Client

KEY = hashlib.sha256(b"dock-secret").digest()
OTHER_KEY = hashlib.sha256(b"guess").digest()
N = 10_000
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def _arm_packets(c: Client, n: int, target_system: int = 1) -> bytes:
    """n ARM commands packed (and signed, when the client has a key) by the client."""
    out = []
    for _ in range(n):
        msg = mavlink.MAVLink_command_long_message(target_system, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        packet = msg.pack(c.mav)
        c.mav.seq = (c.mav.seq + 1) % 256
        out.append(c.signer.sign(packet) if c.signer is not None else packet)
    return b"".join(out)


def _ready(c: Client) -> None:
    c.run(1.1)  # position estimate: an acted-on ARM would arm now


def test_vehicle_signs_everything_it_sends() -> None:
    c = Client(vehicle_key=KEY, client_key=KEY)
    c.mav.request_data_stream_send(1, 1, 0, 10, 1)
    c.run(2.0)
    check = Signer(KEY, unix_time_s=lambda: signing_time_unix_s(0.0))  # a lockstep peer's clock
    verdicts = {check.check(p) for p in c.sent_bytes}
    assert verdicts == {SigCheck.OK}
    assert len(c.sent_bytes) > 100


def test_signed_command_is_acted_on() -> None:
    c = Client(vehicle_key=KEY, client_key=KEY)
    _ready(c)
    assert c.arm() == mavlink.MAV_RESULT_ACCEPTED
    assert c.vehicle.autopilot.armed


def test_unsigned_commands_are_refused() -> None:
    c = Client(vehicle_key=KEY)
    _ready(c)
    c.pipe.b.write(_arm_packets(c, N))
    c.run(0.02)
    s = c.vehicle.stats()
    assert s["unsigned"] == N and s["handled"] == 0
    assert not c.vehicle.autopilot.armed


def test_wrong_key_commands_are_refused() -> None:
    c = Client(vehicle_key=KEY, client_key=OTHER_KEY)
    _ready(c)
    c.pipe.b.write(_arm_packets(c, N))
    c.run(0.02)
    s = c.vehicle.stats()
    assert s["bad_signature"] == N and s["handled"] == 0
    assert not c.vehicle.autopilot.armed


def test_replayed_commands_are_refused() -> None:
    c = Client(vehicle_key=KEY, client_key=KEY)
    _ready(c)
    recorded = _arm_packets(c, 1)
    c.pipe.b.write(recorded)
    c.run(0.02)
    assert c.vehicle.autopilot.armed
    assert c.arm(False) == mavlink.MAV_RESULT_ACCEPTED
    c.pipe.b.write(recorded * N)
    c.run(0.02)
    s = c.vehicle.stats()
    assert s["replayed"] == N
    assert not c.vehicle.autopilot.armed


def test_wrong_system_commands_are_not_acted_on() -> None:
    c = Client(vehicle_key=KEY, client_key=KEY)
    _ready(c)
    c.pipe.b.write(_arm_packets(c, N, target_system=7))
    c.run(0.02)
    s = c.vehicle.stats()
    assert s["wrong_target"] == N
    assert not c.vehicle.autopilot.armed


def test_forged_future_timestamp_does_not_stall_the_legitimate_stream() -> None:
    c = Client(vehicle_key=KEY, client_key=KEY)
    _ready(c)
    forger = Signer(OTHER_KEY, unix_time_s=lambda: 4e9)  # far future timestamp, wrong key
    msg = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    packet = msg.pack(c.mav)
    forged = bytearray(forger.sign(packet))
    c.pipe.b.write(bytes(forged))
    c.run(0.02)
    assert c.vehicle.stats()["bad_signature"] == 1
    assert c.arm() == mavlink.MAV_RESULT_ACCEPTED  # the genuine stream still gets through
