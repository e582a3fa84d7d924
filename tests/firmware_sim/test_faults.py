"""Acceptance 4: fault rates over 10,000 frames; delay/jitter, reorder, bus-off, events."""

from __future__ import annotations

import dataclasses
import math
import uuid

from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.bus import LockstepBus
from bridge.e2e import E2EStatus
from bridge.wire import ErrorFlag, Wire
from firmware_sim.faults import FrameFaults
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import FaultSpec, Scenario, Window, with_faults
from firmware_sim.vehicle import VehicleSim
from tests.firmware_sim.harness import Harness

N = 10_000
WIRE = Wire()


def _within(observed: int, n: int, p: float, sigmas: float = 4.0) -> bool:
    """observed/n is within `sigmas` binomial standard deviations of p."""
    return abs(observed - n * p) <= sigmas * math.sqrt(n * p * (1 - p))


def _frames(n: int) -> list[tuple[int, bytes]]:
    snd = WIRE.sender()
    return [snd.encode("ODOM", {"VehicleTime": (i % 1000) * 0.01, "LeftTicks": i % 65536,
                                "RightTicks": (3 * i) % 65536}) for i in range(n)]


def test_loss_duplication_corruption_rates_over_10000_frames() -> None:
    """Configured loss 5 %, dup 2 %, corrupt 1 %: counted and observed at the receiver."""
    spec = FaultSpec(loss=0.05, dup=0.02, corrupt=0.01)
    ff = FrameFaults(spec, RandomStreams(11).get("faults_tx"), "tx")
    rx = WIRE.receiver("VEH")
    delivered = []
    for i, (arb_id, data) in enumerate(_frames(N)):
        ff.push(i * 10_000, arb_id, data)
        delivered.extend(ff.pop_due(i * 10_000))
    st = ff.stats
    assert st.offered == N
    assert _within(st.lost, N, 0.05)
    assert _within(st.duplicated, N - st.lost, 0.02)
    assert _within(st.corrupted, N - st.lost, 0.01)
    assert len(delivered) == N - st.lost + st.duplicated
    statuses = [rx.receive(a, d).status for a, d in delivered]
    crc = statuses.count(E2EStatus.CRC_ERROR)
    assert crc <= st.corrupted * (1 + st.duplicated / N) + 1
    assert crc >= 0.99 * st.corrupted  # < 0.5 % of 3-bit flips pass CRC-8 J1850
    assert statuses.count(E2EStatus.REPEATED) >= st.duplicated - crc
    print(f"\nfaults over {N} frames: lost {st.lost / N:.4f} (0.05), dup "
          f"{st.duplicated / (N - st.lost):.4f} (0.02), corrupt {st.corrupted / (N - st.lost):.4f}"
          f" (0.01), CRC errors seen {crc}")


def test_delay_and_jitter_bounds_and_order() -> None:
    """Every frame is released delay .. delay + jitter after it was offered, in order."""
    spec = FaultSpec(delay=0.005, jitter=0.002)
    ff = FrameFaults(spec, RandomStreams(12).get("faults_tx"), "tx")
    frames = _frames(2000)
    released: dict[bytes, int] = {}
    sent_at = {}
    t = 0
    order = []
    for i, (a, d) in enumerate(frames):
        t = i * 10_000
        sent_at[d] = t
        ff.push(t, a, d)
        for step_us in range(0, 10_000, 100):
            for _, dd in ff.pop_due(t + step_us):
                released[dd] = t + step_us
                order.append(dd)
    lags = [released[d] - sent_at[d] for d in released]
    assert min(lags) >= 5000
    assert max(lags) <= 7000 + 100
    assert order == [d for _, d in frames if d in released]
    assert len(released) == len(frames) - ff.pending


def test_reordering_swaps_neighbours_at_the_configured_rate() -> None:
    """reorder = 0.05: a held frame comes out right after its successor."""
    spec = FaultSpec(reorder=0.05)
    ff = FrameFaults(spec, RandomStreams(13).get("faults_tx"), "tx")
    frames = _frames(N)
    out = []
    for i, (a, d) in enumerate(frames):
        ff.push(i * 10_000, a, d)
        out.extend(d for _, d in ff.pop_due(i * 10_000))
    index = {d: i for i, (_, d) in enumerate(frames)}
    swaps = sum(1 for x, y in zip(out, out[1:], strict=False) if index[x] > index[y])
    assert swaps == ff.stats.reordered
    assert _within(ff.stats.reordered, N, 0.05 * (1 - 0.05), sigmas=5)


def test_busoff_window_silences_both_directions_and_is_flagged() -> None:
    """busoff=1.0:0.5: no frame leaves or enters in [1.0, 1.5); BUSOFF_RECOVERED afterwards."""
    s = with_faults(Scenario(), "busoff=1.0:0.5")
    h = Harness(s)
    try:
        for _ in range(250):
            h.dd(0.2, 0.2)
            h.sim.step(0.01)
        times = [t for t, _, _ in h.frames]
        assert not [t for t in times if 1.0 <= t < 1.5]
        assert [t for t in times if 0.9 <= t < 1.0] and [t for t in times if 1.5 <= t < 1.6]
        assert h.sim.firmware.watchdog_trips == 1  # 500 ms without commands
        flags = [int(r.signals["ErrorFlags"]) for r in h.read()
                 if r.name == "VEH_STATUS" and r.signals is not None]
        assert any(f & ErrorFlag.BUSOFF_RECOVERED for f in flags)
        assert h.sim.stats()["rx_busoff_dropped"] == 50
    finally:
        h.close()


def test_vehicle_side_loss_applies_to_sent_frames_and_received_commands() -> None:
    """loss=0.2 on a lockstep run: about 20 % of sensor frames and of commands vanish."""
    s = with_faults(Scenario(), "loss=0.2")
    h = Harness(s, seed=3)
    try:
        for _ in range(1000):
            h.dd(0.2, 0.2)
            h.sim.step(0.01)
        st = h.sim.stats()
        offered_tx = h.sim.tx_faults.stats.offered
        assert _within(st["tx_lost"], offered_tx, 0.2)
        assert _within(st["rx_lost"], 1000, 0.2)
        assert st["frames_sent"] == offered_tx - st["tx_lost"]
    finally:
        h.close()


def test_apply_to_limits_frame_faults_to_one_direction() -> None:
    """apply_to = "rx": sensor frames are untouched, commands are lost."""
    spec = dataclasses.replace(FaultSpec(loss=0.5), apply_to="rx")
    tx = FrameFaults(spec, RandomStreams(1).get("faults_tx"), "tx")
    rx = FrameFaults(spec, RandomStreams(1).get("faults_rx"), "rx")
    for i, (a, d) in enumerate(_frames(1000)):
        tx.push(i, a, d)
        rx.push(i, a, d)
    assert tx.stats.lost == 0 and tx.passthrough
    assert _within(rx.stats.lost, 1000, 0.5)


def test_frozen_imu_in_a_lockstep_run() -> None:
    """freeze=imu@0.5:0.3: IMU frames keep coming (fresh counters) with constant values."""
    s = with_faults(Scenario(), "freeze=imu@0.5:0.3")
    h = Harness(s)
    try:
        for _ in range(100):
            h.dd(0.3, 0.5)
            h.sim.step(0.01)
        imu = [(r.status, r.signals) for r in h.read() if r.name == "IMU"]
        assert all(st is E2EStatus.OK for st, _ in imu)
        vals = [tuple(sig.values())[2:] for _, sig in imu]  # type: ignore[union-attr]
        frozen = vals[50:79]  # samples at 0.51 .. 0.79 s
        assert len(set(frozen)) == 1
        assert len(set(vals[80:])) > 10
    finally:
        h.close()


def test_window_contains() -> None:
    """Window is half-open [start, start + duration)."""
    w = Window(1.0, 0.5)
    assert w.contains(1.0) and w.contains(1.49) and not w.contains(1.5) and not w.contains(0.99)


@settings(max_examples=25, deadline=None)
@given(loss=st.floats(0, 0.5), dup=st.floats(0, 0.5), corrupt=st.floats(0, 0.5),
       reorder=st.floats(0, 0.5), delay=st.floats(0, 0.02), jitter=st.floats(0, 0.02),
       seed=st.integers(0, 2**32 - 1), n=st.integers(1, 200))
def test_fault_injector_conserves_frames(loss: float, dup: float, corrupt: float,
                                         reorder: float, delay: float, jitter: float,
                                         seed: int, n: int) -> None:
    """Whatever the rates: delivered = offered - lost + duplicated, never early, never invented."""
    spec = FaultSpec(loss=loss, dup=dup, corrupt=corrupt, reorder=reorder, delay=delay,
                     jitter=jitter)
    ff = FrameFaults(spec, RandomStreams(seed).get("faults_rx"), "rx")
    frames = _frames(n)
    originals = {d for _, d in frames}
    out = []
    for i, (a, d) in enumerate(frames):
        ff.push(i * 1000, a, d)
        out.extend(ff.pop_due(i * 1000))
    out.extend(ff.pop_due(10**12))
    st_ = ff.stats
    assert ff.pending == 0
    assert len(out) == st_.offered - st_.lost + st_.duplicated == st_.delivered
    changed = [d for _, d in out if d not in originals]
    assert len(changed) <= st_.corrupted * 2  # a corrupted frame may also be duplicated
    if reorder == 0.0:  # delay and jitter keep the queue order (duplicates are adjacent)
        index = {d: i for i, (_, d) in enumerate(frames)}
        seen = [index[d] for _, d in out if d in index]
        assert seen == sorted(seen)


def test_no_fault_counters_match_the_frames_sent_and_received() -> None:
    """Without faults the injectors are bypassed: their counters still say every frame passed."""
    h = Harness(Scenario(), seed=3)
    try:
        for i in range(200):
            h.dd(0.2, 0.2)
            h.sim.step(0.01 if i % 3 else 0.015)
        h.dd(0.2, 0.2)
        h.sim.step(0.001)
        st = h.sim.stats()
        assert st["rx_offered"] == st["frames_received"] == 201
        assert st["rx_delivered"] + st["rx_pending"] == 201
        assert st["tx_offered"] == st["tx_delivered"] == len(h.frames) > 0
        assert st["commands_accepted"] == st["rx_delivered"]
    finally:
        h.close()


def test_no_fault_counters_on_a_lockstep_bus() -> None:
    """LockstepBus without faults (frames sent as encoded): the counters match the frames."""
    channel = f"fwsim-test-direct-{uuid.uuid4().hex[:8]}"
    bus_v, bus_c = LockstepBus(channel=channel), LockstepBus(channel=channel)
    try:
        sim = VehicleSim(Scenario(), bus_v, seed=3, wire=WIRE)
        snd = WIRE.sender()
        got = 0
        for _ in range(100):
            bus_c.send_frame(*snd.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.2,
                                                    "RightSpeed": 0.2}))
            sim.step(0.01)
            got += len(bus_c.drain_frames())
        st = sim.stats()
        assert st["tx_offered"] == st["tx_delivered"] == st["frames_sent"] == got > 0
        assert st["rx_offered"] == st["rx_delivered"] == st["commands_accepted"] == 100
    finally:
        bus_v.shutdown()
        bus_c.shutdown()


def test_lockstep_bus_commands_reach_the_firmware_at_the_same_ticks_as_on_a_virtual_bus() -> None:
    """Without faults, commands read at a grid time go to the firmware at once (LockstepBus)
    and ones read inside a substep wait for the next tick, before any read later: the run is
    the virtual bus's (a step of 5 ms ends on the grid with a command still waiting)."""
    steps = [(0.005, 0.005, 0.01, 0.015)[i % 4] for i in range(400)]
    virtual = Harness(Scenario(), seed=4)
    channel = f"fwsim-test-grid-{uuid.uuid4().hex[:8]}"
    bus_v, bus_c = LockstepBus(channel=channel), LockstepBus(channel=channel)
    try:
        sim = VehicleSim(Scenario(), bus_v, seed=4, wire=WIRE)
        snd = WIRE.sender()
        truth_v, truth_l = [], []
        for i, dt_s in enumerate(steps):
            cmd = {"Mode": 1, "LeftSpeed": 0.2 + 0.001 * i, "RightSpeed": 0.25}
            virtual.send("DD_CMD", cmd)
            bus_c.send_frame(*snd.encode("DD_CMD", cmd))
            virtual.sim.step(dt_s)
            sim.step(dt_s)
            bus_c.drain_frames()
            truth_v.append(virtual.sim.truth)
            truth_l.append(sim.truth)
        assert truth_l == truth_v
        assert sim.stats()["commands_accepted"] == virtual.sim.stats()["commands_accepted"] > 350
    finally:
        virtual.close()
        bus_v.shutdown()
        bus_c.shutdown()
