"""Per-packet faults of the MAVLink vehicle (the scenario's FaultSpec) and heartbeat loss."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_sim.scenario import Scenario, with_faults
from tests.firmware_sim.mavlink_client import Client, of_type


def _streaming(spec: str, seed: int = 1) -> Client:
    c = Client(with_faults(Scenario(), spec), seed=seed)
    c.mav.request_data_stream_send(1, 1, 0, 25, 1)
    return c


def test_twenty_percent_tx_loss() -> None:
    c = _streaming("loss=0.2,apply_to=tx")
    c.run(0.05)
    clean = _streaming("")
    clean.run(0.05)
    assert clean.vehicle.streams.rate_hz("ATTITUDE") == 25.0
    n_lossy = len(of_type(c.run(10.0), "ATTITUDE"))
    n_clean = len(of_type(clean.run(10.0), "ATTITUDE"))
    s = c.vehicle.stats()
    lost_frac = s["tx_lost"] / (s["tx_lost"] + s["packets_sent"])
    assert 0.18 < lost_frac < 0.22
    assert 0.75 < n_lossy / n_clean < 0.85


def test_rx_loss_drops_commands_by_the_rate() -> None:
    c = Client(with_faults(Scenario(), "loss=0.2,apply_to=rx"), seed=3)
    c.run(1.1)
    for _ in range(2000):
        c.mav.param_request_read_send(1, 1, b"CRUISE_SPEED", -1)
    c.run(0.05)
    s = c.vehicle.stats()
    assert s["rx_lost"] + s["handled"] >= 2000
    assert 0.17 < s["rx_lost"] / 2000 < 0.23


def test_corrupted_packets_are_counted_and_never_raise() -> None:
    c = _streaming("corrupt=0.3,dup=0.05,apply_to=rx", seed=4)
    c.run(1.1)
    rng = random.Random(2)
    for _ in range(500):
        c.twist(0.1, 0.0)
        c.pipe.b.write(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 40))))
    c.run(0.1)
    s = c.vehicle.stats()
    assert s["rx_corrupted"] > 100
    assert s["bad_packets"] > 50
    assert s["rx_duplicated"] > 0


def test_heartbeat_loss_and_resume() -> None:
    c = Client()
    c.run(2.5)
    c.vehicle.heartbeat_enabled = False
    quiet = [m for _, m in of_type(c.run(5.0), "HEARTBEAT") if m.get_srcComponent() == 1]
    c.vehicle.heartbeat_enabled = True
    back = [m for _, m in of_type(c.run(2.0), "HEARTBEAT") if m.get_srcComponent() == 1]
    assert quiet == [] and len(back) == 2


def test_heartbeat_loss_window_from_the_fault_spec() -> None:
    c = Client(with_faults(Scenario(), "heartbeat_loss=2.5:3.0"))
    c.mav.request_data_stream_send(1, 1, 10, 4, 1)  # ATTITUDE goes on meanwhile
    log = c.run(8.0)
    hb = [t for t, m in of_type(log, "HEARTBEAT") if m.get_srcComponent() == 1]
    assert not [t for t in hb if 2.5 <= t < 5.5]
    assert [t for t in hb if t >= 5.5] and [t for t in hb if t < 2.5]
    assert [t for t, _ in of_type(log, "ATTITUDE") if 2.5 <= t < 5.5]


def test_busoff_window_is_a_link_outage_both_ways() -> None:
    c = Client(with_faults(Scenario(), "busoff=2.0:3.0"))
    c.run(1.5)
    outage = c.run(3.0)  # 1.5 .. 4.5 s: the window covers 2.0 .. 5.0
    assert not [t for t, _ in outage if t >= 2.0]
    c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    c.run(0.1)
    assert not c.vehicle.autopilot.armed  # the command went nowhere
    c.run(1.0)
    assert c.arm() == mavlink.MAV_RESULT_ACCEPTED  # after the window


def test_garbage_and_bit_flipped_commands_never_act_nor_raise() -> None:
    c = Client()
    c.run(1.1)  # position estimate: an ARM that got through would arm
    rng = random.Random(9)
    arm = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                               1, 0, 0, 0, 0, 0, 0).pack(c.mav)
    for _ in range(20):
        chunks = []
        for _ in range(500):
            chunks.append(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 64))))
            flipped = bytearray(arm)
            for bit in rng.sample(range(8 * len(arm)), rng.randint(1, 3)):
                flipped[bit // 8] ^= 1 << (bit % 8)
            chunks.append(bytes(flipped))
        c.pipe.b.write(b"".join(chunks))
        c.run(0.01)
    c.run(0.5)
    s = c.vehicle.stats()
    assert not c.vehicle.autopilot.armed
    assert s["framing_crc_errors"] > 5000 and s["framing_skipped_bytes"] > 10_000
    assert s["handled"] == 0
    assert c.arm() == mavlink.MAV_RESULT_ACCEPTED  # the stream is still in sync afterwards
