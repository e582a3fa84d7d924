"""VehicleSim: the lockstep SIL vehicle (plant + sensors + firmware + faults) on a python-can bus.

Lockstep contract (used by the SIL runner and the tests)::

    vehicle = VehicleSim(scenario, bus, seed=7)
    while ...:
        vehicle.step(0.01)      # drain commands (bus.recv(timeout=0)), advance, send frames
        link.read(...)          # controller reads what step() sent, writes its command
    vehicle.truth               # ground truth (side API, never on the wire)

Time is integer microseconds. The firmware runs on a fixed grid of substeps
h = sim.substep_s (default 10 ms, a 100 Hz ECU), independent of the caller (the grid loop
and the dock / charging / rim-speed tracking are firmware_sim.lockstep, shared with the
MAVLink vehicle):

- `step(dt_s)` first drains every frame waiting on the bus (bus.recv(timeout=0), or
  drain_frames() on a bridge.bus.LockstepBus) into the rx fault injector at the current
  time (without rx faults into the list of the next tick), then advances dt_s (any whole
  number of microseconds);
- at each grid time k*h (a firmware tick): release the due rx frames to the firmware,
  firmware tick (watchdog, limits, ramps, inner speed loop), draw the wheel slip;
- between ticks the plant is integrated exactly for the tick's constant inputs
  (firmware_sim.plant); a caller's step ending inside a substep splits that piece;
- at the end of each substep (time (k+1)*h): encoder rim speeds for the next tick (the
  car's speed loop; the diff-drive firmware has none),
  every sensor that is due (event-driven: the earliest due time is kept, nothing is
  checked in between), their frames through the tx fault injector, the released ones
  sent with bus.send (LockstepBus.send_frame; without tx faults straight as encoded).

So a command written after step() returns is consumed at the start of the next step()
and used from the tick at that time. Nothing reads wall time: the same seed gives
bit-identical ground truth and frames (python-can's virtual bus delivers synchronously),
and any caller dt that is a multiple of h gives the same run as any other (step(0.05)
== five step(0.01)). A dt that is not a multiple of h splits the plant integration of
a substep in two: the firmware and the frame times are unchanged, the pose agrees to
rounding (loads are re-evaluated at the split), so a frame value may differ in an LSB.

Sensor schedules: frame k of a stream with period P is due at sim time k * P
(k = 1, 2, ...), computed from k in integer microseconds so 15 Hz does not drift, and
sent at the first grid time >= that (a 10 ms grid puts the 15 Hz images at 70, 140,
200, ... ms; DOCK_POSE Latency is the actual image-to-send time). Sensor rates above
1/h are refused by the scenario check.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import can

from bridge.bus import FastCopyMessage
from bridge.fastpack import PackFunction
from bridge.wire import Wire
from firmware_sim.car_plant import AckermannPlant
from firmware_sim.faults import FrameFaults
from firmware_sim.firmware import Firmware
from firmware_sim.lockstep import LockstepVehicle, PlantTracker, Truth, due_times_us
from firmware_sim.plant import DiffDrivePlant, Dock, Floor, PlantState
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import Scenario
from firmware_sim.sensors import Battery, DockCamera, Encoders, Imu, SteeringSensor

STATUS_FIELDS = ("State", "DockContact", "Charging", "BatteryVoltage", "ErrorFlags")
"""VEH_STATUS signal names, the order `_emit_status` gives them in."""

FrameTap = Callable[[float, int, bytes], None]
"""Callback (t_s, arb_id, data) for every frame the vehicle puts on the bus."""

__all__ = ["FrameTap", "Truth", "VehicleSim"]


class VehicleSim(LockstepVehicle):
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
        # bridge.bus.LockstepBus frame API (None on any other python-can bus)
        self._send_frame: Callable[[int, bytes], None] | None = getattr(bus, "send_frame", None)
        self._drain_frames: Callable[[], Any] | None = getattr(bus, "drain_frames", None)
        self.seed = seed
        self.tap = tap
        self.wire = wire if wire is not None else Wire()
        # DBC packers (bridge.wire.packer): name -> (arb_id, signal order, pack or None)
        self._packers: dict[str, tuple[int, tuple[str, ...], PackFunction | None]] = {}
        fields = {"ODOM": Encoders.FIELDS, "IMU": Imu.FIELDS, "DOCK_POSE": DockCamera.FIELDS,
                  "STEER_FB": SteeringSensor.FIELDS, "VEH_STATUS": STATUS_FIELDS}
        for name, order in fields.items():
            self._packers[name] = (self.wire.message(name).arb_id, order,
                                   self.wire.packer(name, order))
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
        self.firmware.schedule_estop(scenario.faults.estop)
        f = scenario.faults
        sens = scenario.sensors
        self.encoders = Encoders(vp, f, sens.encoder.rate_hz)
        self.imu = Imu(sens.imu, f, streams.get("imu"), self.wire)
        self.camera = DockCamera(sens.dock, scenario.dock, vp.camera_offset_m, f,
                                 streams.get("dock"), self.wire)
        self.steer_sensor = SteeringSensor(sens.steer, f, streams.get("steer"), self.wire)
        self.battery = Battery(scenario.battery, sens.battery, f, streams.get("battery"))
        self.tx_faults = FrameFaults(f, streams.get("faults_tx"), "tx")
        self.rx_faults = FrameFaults(f, streams.get("faults_rx"), "rx")
        # no tx fault on a LockstepBus: frames go on the bus as they are encoded (same order
        # and counts as through the injector's passthrough queue, flushed at the same grid time)
        self._direct_tx = self.tx_faults.passthrough and self._send_frame is not None
        # no rx fault: commands wait here for the next tick, the injector is not on the path
        self._direct_rx = self.rx_faults.passthrough
        self._rx_direct: list[tuple[int, bytes]] = []
        # per-message encoders (own E2E alive counter 0..15): emit(t_us, values in order)
        self._emitters = {name: self._emitter(name) for name in self._packers}
        self._emit_odom = self._emitters["ODOM"]
        self._emit_imu = self._emitters["IMU"]
        self._emit_steer = self._emitters["STEER_FB"]
        self._emit_dock = self._emitters["DOCK_POSE"]
        self._emit_veh_status = self._emitters["VEH_STATUS"]
        # per stream: the next due time [us] and the iterator of the ones after it
        self._odom_times = due_times_us(sens.encoder.rate_hz)
        self._odom_due_us = next(self._odom_times)
        self._imu_times = due_times_us(sens.imu.rate_hz)
        self._imu_due_us = next(self._imu_times)
        self._steer_times = due_times_us(sens.steer.rate_hz)
        # the diff drive has no steering sensor: never due
        self._steer_due_us: float = next(self._steer_times) if self.is_car else math.inf
        self._dock_times = due_times_us(sens.dock.rate_hz)
        self._dock_due_us = next(self._dock_times)
        self._status_times = due_times_us(sens.status.rate_hz)
        self._status_due_us = next(self._status_times)
        rates = [sens.encoder.rate_hz, sens.imu.rate_hz, sens.dock.rate_hz, sens.status.rate_hz]
        if self.is_car:
            rates.append(sens.steer.rate_hz)
        # a stream whose period is the substep is due at every grid time (the grid is k * h):
        # then the sensors are sampled at each one and no next sensor time is kept
        self._sample_every_grid = any(1e6 / rate == self.h_us for rate in rates)
        self._dock_latency_us = round(sens.dock.latency_s * 1e6)
        # images waiting for their latency: (send time, image time [us], values but Latency)
        self._dock_pending: deque[tuple[int, int, tuple[float, ...]]] = deque()
        self._next_sensor_us: float = 0
        self._ctrl_ids = frozenset(self.wire.ids_sent_by("CTRL"))
        self.tracker = PlantTracker(scenario, self.plant.s, dock, self.battery, self.h_s)
        self._next_tick_us = 0
        self.frames_sent = 0
        self.frames_received = 0
        self.tx_errors = 0
        self.last_tx_error = ""
        self._in_busoff = False

    # ------------------------------------------------------------------ side API
    @property
    def state(self) -> PlantState:
        """The live (mutable) plant state; prefer `truth` outside tests."""
        return self.plant.s

    @property
    def truth(self) -> Truth:
        """Ground truth now (frozen snapshot; never sent on the wire)."""
        return self._truth(self.firmware.state)

    # ------------------------------------------------------------------ lockstep
    def _read_inputs(self) -> None:
        """Read every frame waiting on the bus into the rx fault injector (now; without rx
        faults into the list the next tick hands to the firmware, or on a LockstepBus at a grid
        time straight to the firmware: step() ticks it right after, at this time)."""
        ctrl = self._ctrl_ids
        drain = self._drain_frames
        if drain is not None:  # bridge.bus.LockstepBus: (key, data, ...) tuples, no Message
            try:
                frames = drain()
            except can.CanError:
                return
            if frames:
                if self._direct_rx:
                    t_us = self._t_us
                    if t_us == self._next_tick_us and not self._rx_direct:  # lockstep: usual
                        fw = self.firmware  # what the tick at t_us would hand it first
                        for key, data, _, _ in frames:
                            if key in ctrl:
                                self.frames_received += 1
                                fw.receive(t_us, key, data)
                        return
                    keep = self._rx_direct.append
                    for key, data, _, _ in frames:  # flagged keys (extended/remote/error)
                        if key in ctrl:
                            self.frames_received += 1
                            keep((key, data))
                    return
                t_us = self._t_us
                push = self.rx_faults.push
                for key, data, _, _ in frames:
                    if key in ctrl:
                        self.frames_received += 1
                        push(t_us, key, data)
            return
        t_us = self._t_us
        rx = self.rx_faults
        recv = self.bus.recv
        while True:
            try:
                msg = recv(timeout=0)
            except can.CanError:
                break
            if msg is None:
                break
            if (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id
                    or msg.arbitration_id not in ctrl):
                continue
            self.frames_received += 1
            if self._direct_rx:
                self._rx_direct.append((msg.arbitration_id, bytes(msg.data)))
            else:
                rx.push(t_us, msg.arbitration_id, bytes(msg.data))

    def _tick(self, t_us: int) -> None:
        """Firmware tick at grid time t_us [us]: due commands, watchdog/limits, new slip."""
        fw = self.firmware
        if self._rx_direct:
            frames = self._rx_direct
            self._rx_direct = []
            for arb_id, data in frames:
                fw.receive(t_us, arb_id, data)
        elif not self._direct_rx and self.rx_faults.pending:
            for arb_id, data in self.rx_faults.pop_due(t_us):
                fw.receive(t_us, arb_id, data)
        fw.tick(t_us, self.tracker.rim_left_mps, self.tracker.rim_right_mps)
        self.plant.begin_substep()
        self._next_tick_us = t_us + self.h_us

    def _advance(self, h_us: int, t_end_us: int) -> None:
        """Plant, dock contact, charging and battery over h_us [us] (a substep or part of one)."""
        fw = self.firmware
        h_s = self.h_s if h_us == self.h_us else h_us * 1e-6
        if self.is_car:
            self.plant.advance(fw.force_n, fw.target_steer_rad, fw.brake_decel_mps2,  # type: ignore[call-arg]
                               h_s)
        else:
            self.plant.advance(fw.setpoint_left_mps, fw.setpoint_right_mps, h_s,  # type: ignore[call-arg]
                               fw.brake_engaged)
        self._t_us = t_end_us
        self.tracker.advanced(t_end_us, h_s, fw.motors_driving)

    def _at_grid(self, t_us: int) -> None:
        """End of a substep at t_us [us]: encoder rim speeds, due sensor frames, tx release."""
        if self.is_car:  # the rim speeds feed the car firmware's speed loop (not the diff drive's)
            self.tracker.at_grid()
        if t_us >= self._next_sensor_us:
            self._sample_sensors(t_us)
        if not self._direct_tx:
            tx = self.tx_faults
            if not tx.passthrough or tx.pending:
                self._flush_tx(t_us)

    def _sample_sensors(self, t_us: int) -> None:
        """Sample every sensor due at grid time t_us [us] and emit its frame (fixed order)."""
        t_s = t_us * 1e-6
        s = self.plant.s
        fw = self.firmware
        if t_us >= self._odom_due_us:
            self._odom_due_us = next(self._odom_times)
            enc = self.encoders
            self._emit_odom(t_us, enc.values(t_s, s))
            if enc.implausible or enc.frozen:
                fw.note_sensor_fault()
        if t_us >= self._imu_due_us:
            self._imu_due_us = next(self._imu_times)
            self._emit_imu(t_us, self.imu.values(t_s, s))
            if self.imu.frozen:
                fw.note_sensor_fault()
        if t_us >= self._steer_due_us:
            self._steer_due_us = next(self._steer_times)
            self._emit_steer(t_us, self.steer_sensor.values(t_s, s))
            if self.steer_sensor.frozen:
                fw.note_sensor_fault()
        pending = self._dock_pending
        if t_us >= self._dock_due_us:
            self._dock_due_us = next(self._dock_times)
            pending.append((t_us + self._dock_latency_us, t_us, self.camera.values(t_s, s)))
            if self.camera.frozen:
                fw.note_sensor_fault()
        while pending and pending[0][0] <= t_us:
            _, t_image_us, values = pending.popleft()
            # Latency = image time to transmission, as the sensor knows it (substep grid)
            latency_s = (t_us - t_image_us) * 1e-6
            cap_s = self.camera.latency_max_s
            if latency_s > cap_s:
                latency_s = cap_s
            self._emit_dock(t_us, (*values, latency_s))
        if t_us >= self._status_due_us:
            self._status_due_us = next(self._status_times)
            self._emit_status(t_us, t_s)
        if not self._sample_every_grid:
            self._next_sensor_us = self._earliest_due_us()

    def _earliest_due_us(self) -> float:
        """The earliest due time [us] of any stream or waiting image (when to sample next)."""
        nxt = min(self._odom_due_us, self._imu_due_us, self._steer_due_us, self._dock_due_us,
                  self._status_due_us)
        pending = self._dock_pending
        if pending and pending[0][0] < nxt:
            nxt = pending[0][0]
        return nxt

    def _emit_status(self, t_us: int, t_s: float) -> None:
        """Encode the VEH_STATUS frame: state, dock contact, charging, battery, error flags."""
        fw = self.firmware
        voltage = self.battery.measure(t_s)
        if voltage > 655.35:  # the largest VEH_STATUS BatteryVoltage
            voltage = 655.35
        if self.battery.frozen:
            fw.note_sensor_fault()
        self._emit_veh_status(t_us, (  # in STATUS_FIELDS order
            int(fw.state),
            int(self.tracker.docked),
            int(self.tracker.charging),
            voltage,
            fw.status_flags(self.battery.voltage_v < self.battery.low_v),
        ))

    def _emitter(self, name: str) -> Callable[[int, tuple[Any, ...]], None]:
        """Encoder of message `name`: emit(t_us, values in the packer's signal order).

        Packs with the next alive counter and offers the frame to the tx fault injector, or
        (no tx fault, LockstepBus) sends it at once; a value the packer declines (or a
        message without a packer layout) goes through Wire.encode_checked (which raises the
        ValueError for a bad one).
        """
        arb_id, order, packer = self._packers[name]
        encode_checked = self.wire.encode_checked

        def checked(c: int, values: tuple[Any, ...]) -> bytes:
            return encode_checked(name, dict(zip(order, values, strict=True)), c)[1]

        def unpacked(c: int, values: tuple[Any, ...]) -> None:
            return None  # no layout: every frame through `checked`

        pack: Callable[..., bytes | None] = packer if packer is not None else unpacked
        counter = 0

        if not self._direct_tx:
            offer = self.tx_faults.push

            def emit(t_us: int, values: tuple[Any, ...]) -> None:
                nonlocal counter
                c = counter
                counter = (c + 1) & 15
                data = pack(c, values)
                offer(t_us, arb_id, data if data is not None else checked(c, values))

            return emit
        send_frame = self._send_frame
        assert send_frame is not None

        def emit_direct(t_us: int, values: tuple[Any, ...]) -> None:
            nonlocal counter
            c = counter
            counter = (c + 1) & 15
            data = pack(c, values)
            if data is None:
                data = checked(c, values)
            try:
                send_frame(arb_id, data)
            except can.CanError as exc:
                self.tx_errors += 1
                self.last_tx_error = str(exc)
                return
            self.frames_sent += 1
            if self.tap is not None:
                self.tap(t_us * 1e-6, arb_id, data)

        return emit_direct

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
        tap = self.tap
        send_frame = self._send_frame
        if send_frame is not None:  # bridge.bus.LockstepBus: no can.Message built
            for arb_id, data in frames:
                try:
                    send_frame(arb_id, data)
                except can.CanError as exc:
                    self.tx_errors += 1
                    self.last_tx_error = str(exc)
                    continue
                self.frames_sent += 1
                if tap is not None:
                    tap(t_s, arb_id, data)
            return
        send = self.bus.send
        for arb_id, data in frames:
            try:
                # FastCopyMessage: python-can's virtual bus deep-copies it cheaply (bridge.bus)
                send(FastCopyMessage(timestamp=t_s, arbitration_id=arb_id, data=data,
                                     is_extended_id=False), timeout=0.005)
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
        out["estop_presses"] = fw.estop_presses
        out["tx_pending"] = self.tx_faults.pending
        out["rx_pending"] = self.rx_faults.pending + len(self._rx_direct)
        out["watchdog_trip_us"] = -1 if fw.watchdog_trip_us is None else fw.watchdog_trip_us
        out["firmware_state"] = int(fw.state)
        for status, n in fw.receiver.e2e.counts.items():  # controller frames by E2E class
            out[f"fw_e2e_{status.name.lower()}"] = n
        for prefix, ff in (("tx", self.tx_faults), ("rx", self.rx_faults)):
            for name in ("offered", "lost", "busoff_dropped", "outage_dropped", "corrupted",
                         "duplicated", "reordered", "delivered"):
                out[f"{prefix}_{name}"] = getattr(ff.stats, name)
        # a bypassed injector counted nothing: its offered and delivered frames are these
        if self._direct_tx:  # every frame offered was delivered
            out["tx_offered"] = out["tx_delivered"] = self.frames_sent + self.tx_errors
        if self._direct_rx:  # every command read was offered, delivered at its tick
            out["rx_offered"] = self.frames_received
            out["rx_delivered"] = self.frames_received - len(self._rx_direct)
        return out
