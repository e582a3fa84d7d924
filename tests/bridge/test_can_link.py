"""CanLink over the in-process virtual bus: measurements, freshness, health, sends, raw logs."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import pytest

from bridge import e2e
from bridge.can_link import UP_TX_ERROR_LIMIT, CanLink
from bridge.codec import Codec
from bridge.e2e import E2EStatus
from bridge.links import VehicleLink, open_link
from bridge.wire import DEFAULT_DBC_PATH, Wire, wrap_vehicle_time_s
from controller.types import (
    STREAMS,
    AckermannCommand,
    ControllerHeartbeat,
    DiffDriveCommand,
    DockPoseSample,
    DriveMode,
    ImuSample,
    Phase,
    Pose2D,
    SteeringFeedback,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

CODEC = Codec()


class FakeClock:
    """Lockstep clock: time only moves when the test says so."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        """Current sim time [s]."""
        return self.t


class Vehicle:
    """Test stand-in for the vehicle side: a second virtual bus speaking typed values."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.counters: dict[int, int] = {}

    def send(self, value: object) -> None:
        """Encode and send a typed value with the next counter for its message."""
        arb_id = CODEC.wire.message(CODEC.message_name(value)).arb_id
        c = self.counters.get(arb_id, 0)
        self.counters[arb_id] = (c + 1) % 16
        self.raw(*CODEC.encode(value, c))

    def raw(self, arb_id: int, data: bytes, **kw: object) -> None:
        """Send raw bytes."""
        self.bus.send(can.Message(arbitration_id=arb_id, data=data,
                                  is_extended_id=bool(kw.pop("is_extended_id", False)), **kw))

    def recv_all(self) -> list[can.Message]:
        """Everything the link sent so far."""
        out = []
        while (m := self.bus.recv(timeout=0)) is not None:
            out.append(m)
        return out


@pytest.fixture
def channel() -> str:
    """A fresh virtual channel name (virtual channels are process-global)."""
    return f"test-{uuid.uuid4().hex}"


@pytest.fixture
def clock() -> FakeClock:
    """A lockstep clock at t = 0."""
    return FakeClock()


@pytest.fixture
def vehicle(channel: str):  # noqa: ANN201
    """Vehicle side of the bus."""
    v = Vehicle(channel)
    yield v
    v.bus.shutdown()


def one_of_each(t_vehicle_s: float = 1.0) -> list[object]:
    """One typed sample per vehicle -> controller message."""
    return [
        WheelOdometry(0.0, t_vehicle_s, 100, 200),
        ImuSample(0.0, 0.12345, 0.5, -0.25),
        DockPoseSample(0.0, 0.05, Pose2D(-1.5, 0.25, 0.1), 7, True),
        SteeringFeedback(0.0, -0.2),
        VehicleStatus(0.0, VehicleState.OK, False, False, 24.5, 0),
    ]


def test_poll_mode_delivers_typed_measurements_stamped_with_the_link_clock(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll") as link:
        assert isinstance(link, VehicleLink)
        m0 = link.read()
        assert m0.odometry == () and all(math.isinf(a) for a in m0.ages_s.values())
        clock.t = 2.0
        for v in one_of_each():
            vehicle.send(v)
        clock.t = 2.5
        m = link.read()
        assert m.t_s == 2.5
        assert [o.left_ticks for o in m.odometry] == [100]
        assert m.odometry[0].t_s == 2.5 and m.odometry[0].t_vehicle_s == pytest.approx(1.0)
        assert m.imu[0].yaw_rate_radps == pytest.approx(0.12345, abs=1e-5)
        assert m.dock_pose[0].pose_dock.x_m == pytest.approx(-1.5)
        assert m.steering[0].steer_rad == pytest.approx(-0.2)
        assert m.status[0].battery_v == pytest.approx(24.5)
        assert m.ages_s == {s: 0.0 for s in m.ages_s}
        assert m.health.rx_ok == 5 and m.health.rx_rejected == 0 and m.health.up
        clock.t = 3.0
        again = link.read()
        assert again.imu == () and again.ages_s["imu"] == pytest.approx(0.5)


def test_only_ok_frames_become_measurements_and_every_reject_is_counted(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    wire = Wire()
    with CanLink(can.Bus(interface="virtual", channel=channel), clock_now=clock.now,
                 mode="poll", wire=wire) as link:
        arb, good = CODEC.encode(ImuSample(0, 0.1, 0, 0), 0)
        vehicle.raw(arb, good)  # OK
        vehicle.raw(arb, good)  # REPEATED
        bad = bytearray(CODEC.encode(ImuSample(0, 0.1, 0, 0), 1)[1])
        bad[5] ^= 0x04
        vehicle.raw(arb, bytes(bad))  # CRC_ERROR
        vehicle.raw(arb, good[:6])  # WRONG_LENGTH
        vehicle.raw(arb, CODEC.encode(ImuSample(0, 0.1, 0, 0), 9)[1])  # WRONG_SEQUENCE
        vehicle.raw(0x123, bytes(8))  # UNKNOWN_ID
        vehicle.raw(arb, good, is_extended_id=True)  # extended: UNKNOWN_ID
        vehicle.raw(arb, b"", is_remote_frame=True, dlc=8)  # remote: WRONG_LENGTH
        vehicle.raw(*CODEC.encode(DiffDriveCommand(DriveMode.IDLE, 0, 0), 0))  # not ours
        vehicle.bus.send(can.Message(is_error_frame=True, arbitration_id=0, data=b""))
        vehicle.raw(arb, CODEC.encode(ImuSample(0, 0.2, 0, 0), 11)[1])  # OK_SOME_LOST
        m = link.read()
        assert [round(s.yaw_rate_radps, 3) for s in m.imu] == [0.1, 0.2]
        assert link.e2e_counts == {"ok": 1, "repeated": 1, "wrong_sequence": 1,
                                   "ok_some_lost": 1, "crc_error": 1, "wrong_length": 2,
                                   "unknown_id": 3}
        h = link.health
        assert (h.rx_ok, h.rx_rejected) == (2, 5)
        assert "crc_error=1" in h.detail and "error_frames=1" in h.detail
        assert link.stats()["error_frames"] == 1


def test_vehicle_time_is_unwrapped_across_the_field_wrap(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll") as link:
        t = 104.80
        times = []
        for _ in range(40):  # crosses the 104.8576 s wrap
            vehicle.send(WheelOdometry(0.0, wrap_vehicle_time_s(t), 0, 0))
            t += 0.01
        times = [o.t_vehicle_s for o in link.read().odometry]
        assert len(times) == 40
        assert all(b > a for a, b in zip(times, times[1:], strict=False))
        assert times[-1] - times[0] == pytest.approx(0.39, abs=2e-4)


def test_writes_reach_the_vehicle_with_counters_and_e2e(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    rx = Wire().receiver("CTRL")
    with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll") as link:
        for i in range(20):
            assert link.write(DiffDriveCommand(DriveMode.DRIVE, 0.01 * i, -0.01 * i))
        assert link.write(AckermannCommand(DriveMode.DRIVE, 1.5, 0.3))
        assert link.write(ControllerHeartbeat(Phase.FINAL_APPROACH, 0, True))
        got = [rx.receive(m.arbitration_id, m.data) for m in vehicle.recv_all()]
        assert [g.status.name for g in got] == ["OK"] * 22
        assert [g.signals["Counter"] for g in got[:20]] == [i % 16 for i in range(20)]
        assert got[19].signals["LeftSpeed"] == pytest.approx(0.19)
        assert got[21].name == "CTRL_HB" and got[21].signals["Phase"] == 3
        assert link.health.tx_ok == 22
        with pytest.raises(ValueError, match=r"DiffDriveCommand\.left_mps"):
            link.write(DiffDriveCommand(DriveMode.DRIVE, 11.0, 0.0))
        with pytest.raises(ValueError, match="expected DiffDriveCommand"):
            link.write(ImuSample(0, 0, 0, 0))  # type: ignore[arg-type]


class FailingBus(can.BusABC):
    """A bus whose send fails (full TX buffer / bus off) and whose recv can be made to fail."""

    def __init__(self, channel: object = None, **kwargs: object) -> None:
        self.timeouts: list[float | None] = []
        self.fail_send: Exception | None = can.CanOperationError("Transmit buffer full")
        self.fail_recv: Exception | None = None
        self.channel_info = "failing"
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Record the timeout, then fail if configured."""
        self.timeouts.append(timeout)
        if self.fail_send is not None:
            raise self.fail_send

    def _recv_internal(self, timeout: float | None):  # noqa: ANN202
        if self.fail_recv is not None:
            raise self.fail_recv
        if timeout:
            time.sleep(min(timeout, 0.01))
        return None, False


def test_send_errors_are_counted_and_surfaced_never_raised(clock: FakeClock) -> None:
    bus = FailingBus()
    link = CanLink(bus, clock_now=clock.now, mode="poll", send_timeout_s=0.002)
    try:
        cmd = DiffDriveCommand(DriveMode.DRIVE, 0.1, 0.1)
        for i in range(UP_TX_ERROR_LIMIT):
            assert link.health.up
            assert link.write(cmd) is False
            assert link.health.tx_errors == i + 1
        h = link.health
        assert not h.up and "Transmit buffer full" in h.detail
        assert bus.timeouts == [0.002] * UP_TX_ERROR_LIMIT  # bounded send
        bus.fail_send = OSError("socket closed")
        assert link.write(cmd) is False and "socket closed" in link.stats()["last_tx_error"]
        bus.fail_send = None
        assert link.write(cmd) is True
        assert link.health.up and link.health.tx_ok == 1
        bus.fail_recv = can.CanOperationError("bus off")
        m = link.read()  # poll mode: the error is recorded, not raised
        assert not m.health.up and "bus off" in m.health.detail
    finally:
        link.close()
    assert link.write(cmd) is False and "closed" in link.health.detail
    link.close()  # idempotent


def test_notifier_receive_errors_mark_the_link_down(clock: FakeClock) -> None:
    bus = FailingBus()
    bus.fail_recv = can.CanOperationError("server gone")
    link = CanLink(bus, clock_now=clock.now, mode="notifier")
    try:
        deadline = time.monotonic() + 5.0
        while link.health.up and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.health.up and "server gone" in link.health.detail
        assert link.stats()["rx_errors"] >= 1
    finally:
        link.close()


def test_notifier_mode_stamps_on_arrival_and_read_until_waits(
        channel: str, vehicle: Vehicle) -> None:
    with open_link(f"can:virtual:{channel}", clock_now=time.monotonic,
                   mode="notifier") as link:
        t_send = time.monotonic()
        for v in one_of_each():
            vehicle.send(v)
        got: list[object] = []
        deadline = time.monotonic() + 5.0
        while len(got) < 5 and time.monotonic() < deadline:
            m = link.read(until_s=time.monotonic() + 0.05)
            got += [*m.odometry, *m.imu, *m.dock_pose, *m.steering, *m.status]
        assert len(got) == 5
        assert all(t_send <= g.t_s <= time.monotonic() for g in got)  # type: ignore[attr-defined]
        t0 = time.monotonic()
        empty = link.read(until_s=t0 + 0.05)  # nothing to receive: waits until until_s
        assert empty.odometry == () and empty.t_s >= t0 + 0.05
        assert link.read(until_s=None).odometry == ()


def test_open_link_errors() -> None:
    # MAVLink links exist now (issue 9): a malformed one is refused with a clear ValueError
    with pytest.raises(ValueError, match="unknown MAVLink transport 'udpx'"):
        open_link("mavlink:udpx:0.0.0.0:14550", clock_now=time.monotonic)
    with pytest.raises(ValueError, match="expected 'can:INTERFACE:CHANNEL'"):
        open_link("tcp:127.0.0.1:5760", clock_now=time.monotonic)
    with pytest.raises(ValueError, match="mode = 'push'"):
        open_link("can:virtual:x", clock_now=time.monotonic, mode="push")


def _traffic(channel: str, log_path: Path) -> None:
    clock = FakeClock()
    vehicle = Vehicle(channel)
    try:
        with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll",
                       log_path=log_path) as link:
            clock.t = 0.01
            vehicle.send(WheelOdometry(0.0, 12.3456, 4321, 65535))
            vehicle.send(DockPoseSample(0.0, 0.05, Pose2D(-0.7, 0.012, -0.0314), 5, True))
            vehicle.raw(0x210, bytes(8))  # rejected (CRC) but still logged
            link.read()
            clock.t = 0.02
            link.write(DiffDriveCommand(DriveMode.DRIVE, 0.25, -0.125))
            link.write(ControllerHeartbeat(Phase.FINAL_APPROACH, 7, False))
    finally:
        vehicle.bus.shutdown()


def test_candump_log_of_the_link_decodes_with_the_cantools_cli(
        channel: str, tmp_path: Path) -> None:
    """Acceptance 5: a .log written by the link decodes with `cantools decode <dbc>`."""
    log = tmp_path / "raw.log"
    _traffic(channel, log)
    lines = log.read_text().splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("(0.010000) ") and lines[0].endswith(" R")
    assert lines[3].startswith("(0.020000) ") and lines[3].endswith(" T")
    out = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                          str(DEFAULT_DBC_PATH)], input=log.read_text(), capture_output=True,
                         text=True, timeout=60, check=True).stdout
    print(out)
    decoded = _parse_cantools_lines(out)
    assert [name for name, _ in decoded] == ["ODOM", "DOCK_POSE", "IMU", "DD_CMD", "CTRL_HB"]
    odom, pose, _, dd, hb = (sig for _, sig in decoded)
    assert odom["VehicleTime"] == pytest.approx(12.3456, abs=1e-4)
    assert (odom["LeftTicks"], odom["RightTicks"]) == ("4321", "65535")
    assert pose["X"] == pytest.approx(-0.7) and pose["Y"] == pytest.approx(0.012)
    assert pose["Yaw"] == pytest.approx(-0.0314, abs=2e-4)
    assert (pose["Quality"], pose["Valid"]) == ("5", "1")
    assert pose["Latency"] == pytest.approx(0.05)
    assert (dd["Mode"], dd["Counter"]) == ("DRIVE", "0")
    assert (dd["LeftSpeed"], dd["RightSpeed"]) == (pytest.approx(0.25), pytest.approx(-0.125))
    assert (hb["Phase"], hb["FaultCode"], hb["ClearWatchdog"]) == ("FINAL_APPROACH", "7", "0")


def _parse_cantools_lines(out: str) -> list[tuple[str, dict]]:
    """Parse `cantools decode --single-line` output: [(message, {signal: value})]."""
    rows = []
    for line in out.splitlines():
        m = re.search(r":: (\w+)\((.*)\)$", line)
        assert m, line
        sig: dict = {}
        for part in m.group(2).split(", "):
            key, _, val = part.partition(": ")
            tok = val.split(" ")[0]
            try:
                sig[key] = float(tok) if "." in tok else tok
            except ValueError:
                sig[key] = tok
        rows.append((m.group(1), sig))
    return rows


@pytest.mark.parametrize("suffix", ["", "-abc", "-123456789"])
def test_blf_log_round_trips_through_python_can(channel: str, tmp_path: Path,
                                                suffix: str) -> None:
    """Also for channel names whose trailing number does not fit BLF's uint16 channel."""
    log = tmp_path / "raw.blf"
    _traffic(channel + suffix, log)
    msgs = list(can.LogReader(str(log)))
    assert [m.arbitration_id for m in msgs] == [0x200, 0x220, 0x210, 0x100, 0x110]
    assert [m.is_rx for m in msgs] == [True, True, True, False, False]
    name, sig = Wire().decode(msgs[3].arbitration_id, msgs[3].data)
    assert name == "DD_CMD" and sig["LeftSpeed"] == pytest.approx(0.25)


def test_j1850_link_talks_to_a_j1850_vehicle_and_rejects_default_crc_frames(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    j1850 = e2e.CRC_POLY_J1850
    vcodec = Codec(poly=j1850)
    with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll",
                   poly=j1850) as link:
        vehicle.raw(*vcodec.encode(ImuSample(0, 0.1, 0, 0), 0))  # J1850: OK
        vehicle.raw(*CODEC.encode(ImuSample(0, 0.2, 0, 0), 1))  # CRC-8H2F: CRC_ERROR here
        m = link.read()
        assert [round(s.yaw_rate_radps, 3) for s in m.imu] == [0.1]
        assert link.e2e_counts["crc_error"] == 1
        assert link.write(DiffDriveCommand(DriveMode.DRIVE, 0.5, 0.5))
        (sent,) = vehicle.recv_all()
        rx_j, rx_h = Wire().receiver("CTRL", poly=j1850), Wire().receiver("CTRL")
        assert rx_j.receive(sent.arbitration_id, sent.data).status is E2EStatus.OK
        assert rx_h.receive(sent.arbitration_id, sent.data).status is E2EStatus.CRC_ERROR
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        with pytest.raises(ValueError, match="poly = 256"):
            CanLink(bus, clock_now=clock.now, mode="poll", poly=256)
    finally:
        bus.shutdown()


def test_health_detail_follows_every_counter_change(
        channel: str, clock: FakeClock, vehicle: Vehicle) -> None:
    """The cached detail text is rebuilt whenever a counter in it changes."""
    with open_link(f"can:virtual:{channel}", clock_now=clock.now, mode="poll") as link:
        arb, good = CODEC.encode(ImuSample(0, 0.1, 0, 0), 0)
        vehicle.raw(arb, good)
        assert link.read().health.detail == ""
        vehicle.raw(arb, good)  # REPEATED
        assert link.read().health.detail == "repeated=1"
        vehicle.raw(arb, good)
        assert link.read().health.detail == "repeated=2"
        vehicle.raw(0x123, bytes(8))
        h = link.read().health
        assert h.detail == "repeated=2 unknown_id=1" and h.rx_rejected == 2 and h.rx_ok == 1
        link.close()
        assert link.health.detail.endswith("closed") and not link.health.up


def test_seam_field_order_used_positionally() -> None:
    """CanLink builds Measurements and LinkHealth positionally (hot path): pin the order."""
    from controller.types import LinkHealth, Measurements

    assert list(Measurements._fields)[:8] == [
        "t_s", "odometry", "imu", "dock_pose", "steering", "status", "ages_s", "health"]
    assert list(LinkHealth._fields)[:6] == [
        "up", "rx_ok", "rx_rejected", "tx_ok", "tx_errors", "detail"]
    assert STREAMS[:5] == ("odometry", "imu", "dock_pose", "steering", "status")
