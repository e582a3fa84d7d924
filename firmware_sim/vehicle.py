"""VehicleSim: the lockstep SIL vehicle (plant + sensors + firmware + faults) on a python-can bus.

Lockstep contract (used by the SIL runner and the tests)::

    vehicle = VehicleSim(scenario, bus, seed=7)
    while ...:
        vehicle.step(0.01)      # drain commands (bus.recv(timeout=0)), advance, send frames
        link.read(...)          # controller reads what step() sent, writes its command
    vehicle.truth               # ground truth (side API, never on the wire)

`step(dt_s)` first drains every frame waiting on the bus and hands it (through the
rx fault injector) to the firmware at the current sim time, then runs dt_s /
substep_s fixed substeps. Each substep: release due rx frames to the firmware,
firmware tick, plant substep, time += substep, sample every sensor that is due,
pass its frames through the tx fault injector, send the released ones with
bus.send. So a command written after step() returns is consumed at the start of
the next step(). Nothing reads wall time: the same seed gives bit-identical ground
truth and frames (python-can's virtual bus delivers synchronously).

Sensor schedules: frame k of a stream with period P is due at sim time k * P
(k = 1, 2, ...), computed from k in integer microseconds, so 15 Hz does not drift.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import can

from bridge.wire import Wire
from firmware_sim.faults import FrameFaults
from firmware_sim.firmware import Firmware, FirmwareState
from firmware_sim.plant import AckermannPlant, DiffDrivePlant, Dock, Floor, PlantState
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import Scenario
from firmware_sim.sensors import Battery, DockCamera, Encoders, Imu, SteeringSensor

FrameTap = Callable[[float, int, bytes], None]
"""Callback (t_s, arb_id, data) for every frame the vehicle puts on the bus."""



@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth at t_s [s]: reference-point pose in the dock frame and what the vehicle does.

    x_m, y_m [m], yaw_rad [rad, [-pi, pi)]: pose_dock of the reference point (axle centre /
    rear axle); v_mps [m/s] and omega_radps [rad/s]: body velocity of that point;
    left_mps / right_mps [m/s]: ground speeds of the (rear) wheels; steer_rad [rad];
    contact: the plate is touched; press_m [m]: press-in depth (<= 0: no contact);
    docked: the docked condition holds; state: firmware state; charging; battery_v [V].
    """

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    omega_radps: float
    left_mps: float
    right_mps: float
    steer_rad: float
    docked: bool
    contact: bool
    press_m: float
    state: FirmwareState
    charging: bool
    battery_v: float

    @property
    def pose_dock(self) -> tuple[float, float, float]:
        """(x_m, y_m, yaw_rad) in the dock frame."""
        return (self.x_m, self.y_m, self.yaw_rad)


class _Schedule:
    """Due times k * period (k >= 1) in integer microseconds, without drift."""

    __slots__ = ("period_us", "k", "next_us")

    def __init__(self, rate_hz: float) -> None:
        self.period_us = 1e6 / rate_hz
        self.k = 1
        self.next_us = round(self.period_us)

    def due(self, t_us: int) -> bool:
        """True (and advance) if the next due time is <= t_us."""
        if t_us >= self.next_us:
            self.k += 1
            self.next_us = round(self.k * self.period_us)
            return True
        return False


class VehicleSim:
    """The SIL vehicle in lockstep: `step(dt_s)`, `t_s`, `truth`; frames on `bus`."""

    def __init__(
        self,
        scenario: Scenario,
        bus: can.BusABC,
        seed: int,
        *,
        tap: FrameTap | None = None,
        wire: Wire | None = None,
    ) -> None:
        self.scenario = scenario
        self.bus = bus
        self.seed = seed
        self.tap = tap
        self.wire = wire if wire is not None else Wire()
        self._sender = self.wire.sender()
        vp = scenario.vehicle
        self.is_car = vp.type == "ackermann"
        self.h_us = round(scenario.sim.substep_s * 1e6)
        self.h_s = self.h_us * 1e-6
        self._t_us = 0
        streams = RandomStreams(seed)
        self.streams = streams
        dock = Dock(scenario.dock, vp.contact_offset_m)
        self.dock = dock
        floor = Floor(scenario.floor.slope)
        st = scenario.start
        args = (vp, dock, floor, st.x_m, st.y_m, math.radians(st.yaw_deg), self.h_s,
                streams.get("slip_left"), streams.get("slip_right"))
        self.plant: DiffDrivePlant | AckermannPlant = (
            AckermannPlant(*args) if self.is_car else DiffDrivePlant(*args)
        )
        self.firmware = Firmware(vp, self.wire, self.h_us)
        f = scenario.faults
        sens = scenario.sensors
        self.encoders = Encoders(vp, f)
        self.imu = Imu(sens.imu, f, streams.get("imu"), self.wire)
        self.camera = DockCamera(sens.dock, scenario.dock, vp.camera_offset_m, f,
                                 streams.get("dock"), self.wire)
        self.steer_sensor = SteeringSensor(sens.steer, f, streams.get("steer"), self.wire)
        self.battery = Battery(scenario.battery, sens.battery, f, streams.get("battery"))
        self.tx_faults = FrameFaults(f, streams.get("faults_tx"), "tx")
        self.rx_faults = FrameFaults(f, streams.get("faults_rx"), "rx")
        self._sched_odom = _Schedule(sens.encoder.rate_hz)
        self._sched_imu = _Schedule(sens.imu.rate_hz)
        self._sched_dock = _Schedule(sens.dock.rate_hz)
        self._sched_steer = _Schedule(sens.steer.rate_hz)
        self._sched_status = _Schedule(sens.status.rate_hz)
        self._dock_latency_us = round(sens.dock.latency_s * 1e6)
        self._dock_pending: deque[tuple[int, int, dict[str, float]]] = deque()
        self._next_sensor_us = 0
        self._ctrl_ids = frozenset(self.wire.ids_sent_by("CTRL"))
        self._docked = dock.docked(st.x_m, st.y_m, math.radians(st.yaw_deg), self.plant.s.press_m)
        self._docked_since_us: int | None = 0 if self._docked else None
        self._charge_delay_us = round(scenario.dock.charge_delay_s * 1e6)
        self.charging = False
        self._r_nom = vp.wheel_radius_m
        self._prev_angles = (0.0, 0.0)
        self._rim_speeds = (0.0, 0.0)
        self.frames_sent = 0
        self.frames_received = 0
        self.tx_errors = 0
        self.last_tx_error = ""
        self._in_busoff = False

    # ------------------------------------------------------------------ side API
    @property
    def t_s(self) -> float:
        """Sim time [s] (vehicle side, starts at 0)."""
        return self._t_us * 1e-6

    @property
    def state(self) -> PlantState:
        """The live (mutable) plant state; prefer `truth` outside tests."""
        return self.plant.s

    @property
    def truth(self) -> Truth:
        """Ground truth now (frozen snapshot; never sent on the wire)."""
        s = self.plant.s
        return Truth(
            t_s=self.t_s, x_m=s.x_m, y_m=s.y_m, yaw_rad=s.yaw_rad, v_mps=s.v_mps,
            omega_radps=s.omega_radps, left_mps=s.left_mps, right_mps=s.right_mps,
            steer_rad=s.steer_rad, docked=self._docked, contact=s.press_m > 0.0,
            press_m=s.press_m, state=self.firmware.state, charging=self.charging,
            battery_v=self.battery.voltage_v,
        )

    # ------------------------------------------------------------------ lockstep
    def step(self, dt_s: float) -> None:
        """Advance dt_s [s] (a positive multiple of the substep): consume commands, send frames."""
        n = round(dt_s / self.h_s)
        if n < 1 or not math.isfinite(dt_s) or abs(n * self.h_s - dt_s) > 1e-9 * max(1.0, dt_s):
            raise ValueError(
                f"dt_s = {dt_s!r}: expected a positive multiple of the substep "
                f"sim.substep_s = {self.h_s} s"
            )
        self._drain_bus()
        for _ in range(n):
            self._substep()

    def _drain_bus(self) -> None:
        """Read every frame waiting on the bus into the rx fault injector (now)."""
        bus = self.bus
        t_us = self._t_us
        ctrl = self._ctrl_ids
        rx = self.rx_faults
        while True:
            try:
                msg = bus.recv(timeout=0)
            except can.CanError:
                break
            if msg is None:
                break
            if msg.is_error_frame or msg.is_remote_frame or msg.arbitration_id not in ctrl:
                continue
            self.frames_received += 1
            rx.push(t_us, msg.arbitration_id, bytes(msg.data))

    def _substep(self) -> None:
        t_us = self._t_us
        fw = self.firmware
        for arb_id, data in self.rx_faults.pop_due(t_us):
            fw.receive(t_us, arb_id, data)
        fw.tick(t_us, *self._rim_speeds)
        plant = self.plant
        if self.is_car:
            plant.step(fw.force_n, fw.target_steer_rad, fw.brake_decel_mps2)  # type: ignore[call-arg]
        else:
            plant.step(fw.setpoint_left_mps, fw.setpoint_right_mps)  # type: ignore[call-arg]
        s = plant.s
        a0, a1 = self._prev_angles
        k = self._r_nom / self.h_s
        self._rim_speeds = ((s.left_angle_rad - a0) * k, (s.right_angle_rad - a1) * k)
        self._prev_angles = (s.left_angle_rad, s.right_angle_rad)
        t_us += self.h_us
        self._t_us = t_us
        docked = self.dock.docked(s.x_m, s.y_m, s.yaw_rad, s.press_m)
        if docked and not self._docked:
            self._docked_since_us = t_us
        elif not docked:
            self._docked_since_us = None
        self._docked = docked
        self.charging = (
            self._docked_since_us is not None
            and t_us - self._docked_since_us >= self._charge_delay_us
        )
        self.battery.update(self.h_s, fw.motors_driving, self.charging)
        if t_us >= self._next_sensor_us:
            self._sample_sensors(t_us)
        tx = self.tx_faults
        if not tx.passthrough or tx.pending:
            self._flush_tx(t_us)

    def _sample_sensors(self, t_us: int) -> None:
        t_s = t_us * 1e-6
        s = self.plant.s
        push = self._emit
        if self._sched_odom.due(t_us):
            push(t_us, "ODOM", self.encoders.sample(t_s, s))
        if self._sched_imu.due(t_us):
            push(t_us, "IMU", self.imu.sample(t_s, s))
        if self.is_car and self._sched_steer.due(t_us):
            push(t_us, "STEER_FB", self.steer_sensor.sample(t_s, s))
        if self._sched_dock.due(t_us):
            self._dock_pending.append(
                (t_us + self._dock_latency_us, t_us, self.camera.sample(t_s, s)))
        pending = self._dock_pending
        while pending and pending[0][0] <= t_us:
            _, t_image_us, signals = pending.popleft()
            # Latency = image time to transmission, as the sensor knows it (substep grid)
            latency = min((t_us - t_image_us) * 1e-6, self.camera.latency_max_s)
            push(t_us, "DOCK_POSE", {**signals, "Latency": latency})
        if self._sched_status.due(t_us):
            self._emit_status(t_us, t_s)
        self._next_sensor_us = min(
            self._sched_odom.next_us, self._sched_imu.next_us, self._sched_dock.next_us,
            self._sched_steer.next_us if self.is_car else self._sched_status.next_us,
            self._sched_status.next_us, pending[0][0] if pending else self._sched_dock.next_us,
        )

    def _emit_status(self, t_us: int, t_s: float) -> None:
        """Encode the VEH_STATUS frame: state, dock contact, charging, battery, error flags."""
        fw = self.firmware
        self._emit(t_us, "VEH_STATUS", {
            "State": int(fw.state),
            "DockContact": int(self._docked),
            "Charging": int(self.charging),
            "BatteryVoltage": min(self.battery.measure(t_s), 655.35),
            "ErrorFlags": fw.status_flags(self.battery.voltage_v < self.battery.low_v),
        })

    def _emit(self, t_us: int, name: str, signals: dict[str, float]) -> None:
        arb_id, data = self._sender.encode(name, signals)
        self.tx_faults.push(t_us, arb_id, data)

    def _flush_tx(self, t_us: int) -> None:
        tx = self.tx_faults
        busoff = tx.busoff_at(t_us) if not tx.passthrough else False
        if self._in_busoff and not busoff:
            self.firmware.note_busoff_recovered()
        self._in_busoff = busoff
        frames = tx.pop_due(t_us)
        if not frames:
            return
        t_s = t_us * 1e-6
        bus = self.bus
        tap = self.tap
        for arb_id, data in frames:
            msg = can.Message(timestamp=t_s, arbitration_id=arb_id, data=data,
                              is_extended_id=False)
            try:
                bus.send(msg, timeout=0.005)
            except can.CanError as exc:
                self.tx_errors += 1
                self.last_tx_error = str(exc)
                continue
            self.frames_sent += 1
            if tap is not None:
                tap(t_s, arb_id, data)

    def stats(self) -> dict[str, int]:
        """Counters: frames sent/received, tx errors, fault-injector and firmware counts."""
        fw = self.firmware
        out = {
            "frames_sent": self.frames_sent,
            "frames_received": self.frames_received,
            "tx_errors": self.tx_errors,
            "commands_accepted": fw.commands_accepted,
            "commands_rejected": fw.commands_rejected,
            "watchdog_trips": fw.watchdog_trips,
        }
        for prefix, ff in (("tx", self.tx_faults), ("rx", self.rx_faults)):
            for name in ("lost", "busoff_dropped", "corrupted", "duplicated", "reordered"):
                out[f"{prefix}_{name}"] = getattr(ff.stats, name)
        return out
