"""MavlinkVehicle: the SIL rover as an ArduPilot Rover speaks MAVLink 2, in lockstep.

Lockstep contract (the MAVLink twin of firmware_sim.vehicle.VehicleSim)::

    pipe = BytePipe()                                   # bridge.byte_pipe
    vehicle = MavlinkVehicle(scenario, seed=7, transport=pipe.a)
    while ...:
        vehicle.step(0.01)      # read pipe.a, act at the firmware ticks, write packets to pipe.a
        ...                     # the controller reads/writes pipe.b (pymavlink, MAVLink 2)
    vehicle.truth               # ground truth (firmware_sim.vehicle.Truth; never on the wire)
    vehicle.autopilot.mode, .armed, .guided_timeouts, .timeout_us_at   # side API
    vehicle.stats()             # counters (packets, rejections by class, faults)

Constructor options: `camera_transport` (the dock camera's LANDING_TARGET and its heartbeat
go there instead of `transport`: a detector process on its own link), `signing_key` (32
bytes, bridge.mavlink_signing: every packet sent is signed; received packets that are
unsigned, wrongly signed, replayed or of a stale stream are refused before they are acted
on), `unix_time_s` (the signing clock; default SIGNING_EPOCH_UNIX_S + sim time, so a seed
gives the same bytes), `tap(t_s, packet)` (every packet sent, e.g. for a .tlog).

Identity: system id = [autopilot] system_id (1), autopilot component 1 (MAV_COMP_ID_AUTOPILOT1),
dock camera component 100 (MAV_COMP_ID_CAMERA, same system, its own HEARTBEAT
MAV_TYPE_CAMERA / MAV_AUTOPILOT_INVALID at 1 Hz). Behaviour: firmware_sim.autopilot (modes,
arming, GUIDED target, rate loops), mavlink_commands (what each message does),
mavlink_telemetry (streams), mavlink_messages (contents and frames).

Time: integer microseconds; the autopilot ticks on the scenario's substep grid (10 ms), as
VehicleSim's firmware does: `step(dt_s)` first reads the transports and frames the bytes into
packets (rx faults applied per packet), then at each grid time handles the due packets
(replies sent at once), ticks the autopilot, advances the plant, samples the sensors and sends
what is due. The autopilot's clock (time_boot_ms, time_usec) is sim time + vehicle.clock_offset_s.
Per-packet faults come from the scenario's FaultSpec (loss, corrupt, dup, delay, jitter,
reorder, busoff windows = link outages in both directions) through firmware_sim.faults;
faults.heartbeat_loss windows (or `heartbeat_enabled = False`) stop the autopilot's
HEARTBEAT only, everything else goes on (a heartbeat-loss case).
LANDING_TARGET: an image at k / sensors.dock.rate_hz, sent latency_s later (first grid time
after), time_usec = the capture time; images without a detection send nothing.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.mavlink_signing import SigCheck, Signer
from bridge.wire import Wire
from firmware_sim import mavlink_messages as msgs
from firmware_sim.ahrs import Ahrs
from firmware_sim.autopilot import Autopilot
from firmware_sim.faults import FrameFaults
from firmware_sim.firmware import FirmwareState
from firmware_sim.lockstep import LockstepVehicle, PlantTracker, Truth, due_times_us
from firmware_sim.mavlink_commands import CommandHandler
from firmware_sim.mavlink_io import PacketFramer, PacketSink, Transport
from firmware_sim.mavlink_telemetry import MESSAGE_IDS, StreamScheduler
from firmware_sim.plant import DiffDrivePlant, Dock, Floor
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import Scenario
from firmware_sim.sensors import Battery, DockCamera, Encoders, Imu

CAMERA_COMPONENT = mavlink.MAV_COMP_ID_CAMERA
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
SIGNING_EPOCH_UNIX_S = 1767225600.0
"""Default signing clock origin (2026-01-01 UTC) + sim time: deterministic timestamps."""
PacketTap = Callable[[float, bytes], None]


class MavlinkVehicle(LockstepVehicle):
    """The SIL rover on a MAVLink byte transport, in lockstep: `step(dt_s)`, `t_s`, `truth`."""

    ticker = "autopilot"

    def __init__(self, scenario: Scenario, seed: int, transport: Transport, *,
                 camera_transport: Transport | None = None, signing_key: bytes | None = None,
                 unix_time_s: Callable[[], float] | None = None,
                 tap: PacketTap | None = None) -> None:
        self.scenario = scenario
        self.seed = seed
        self.transport = transport
        self.camera_transport = camera_transport
        self.tap = tap
        vp = scenario.vehicle
        self.h_us = round(scenario.sim.substep_s * 1e6)
        self.h_s = self.h_us * 1e-6
        self._t_us = 0
        self._clock_offset_us = round(vp.clock_offset_s * 1e6)
        self.autopilot = Autopilot(scenario.autopilot, vp, self.h_us)  # refuses an Ackermann
        streams = RandomStreams(seed)
        self._init_plant_and_sensors(streams)
        f = scenario.faults
        sens = scenario.sensors
        self.tx_faults = FrameFaults(f, streams.get("faults_tx"), "tx")
        self.rx_faults = FrameFaults(f, streams.get("faults_rx"), "rx")
        self.streams = StreamScheduler(bool(scenario.autopilot.wheel_encoders))
        self.system_id = scenario.autopilot.system_id
        self._init_mavlink(signing_key, unix_time_s)
        self._framers = [PacketFramer(), PacketFramer()]
        self._rx_direct: list[bytes] = []
        self.heartbeat_enabled = True
        """False: the autopilot sends no HEARTBEAT (a heartbeat-loss fault); all else goes on."""
        self._hb_loss = tuple((round(w.start_s * 1e6), round((w.start_s + w.duration_s) * 1e6))
                              for w in f.heartbeat_loss)
        # per stream: the next due time [us] and the iterator of the ones after it
        self._imu_times = due_times_us(sens.imu.rate_hz)
        self._imu_due_us = next(self._imu_times)
        self._dock_times = due_times_us(sens.dock.rate_hz)
        self._dock_due_us = next(self._dock_times)
        self._cam_hb_times = due_times_us(1.0)
        self._cam_hb_due_us = next(self._cam_hb_times)
        self._dock_latency_us = round(sens.dock.latency_s * 1e6)
        self._dock_pending: deque[tuple[int, int, dict[str, float]]] = deque()
        self._imu_sample = (0.0, 0.0, 0.0)
        self.tracker = PlantTracker(scenario, self.plant.s, self.dock, self.battery, self.h_s)
        self._next_tick_us = 0
        self.counts = {name: 0 for name in (
            "packets_sent", "packets_received", "bad_packets", "unknown_messages", "unsigned",
            "bad_signature", "replayed", "stale_stream")}

    def _init_plant_and_sensors(self, streams: RandomStreams) -> None:
        """The plant, dock and sensors exactly as VehicleSim builds them (same random sources)."""
        sc = self.scenario
        vp, f, sens = sc.vehicle, sc.faults, sc.sensors
        self.dock = Dock(sc.dock, vp.contact_offset_m)
        st = sc.start
        self.plant = DiffDrivePlant(vp, self.dock, Floor(sc.floor.slope), st.x_m, st.y_m,
                                    math.radians(st.yaw_deg), self.h_s,
                                    streams.get("slip_left"), streams.get("slip_right"))
        wire = Wire()
        self.encoders = Encoders(vp, f, sens.encoder.rate_hz)
        self.imu = Imu(sens.imu, f, streams.get("imu"), wire)
        self.camera = DockCamera(sens.dock, sc.dock, vp.camera_offset_m, f,
                                 streams.get("dock"), wire)
        self.battery = Battery(sc.battery, sens.battery, f, streams.get("battery"))
        self.ahrs = Ahrs(sc.autopilot, self.h_s, streams.get("ahrs"))

    def _init_mavlink(self, signing_key: bytes | None,
                      unix_time_s: Callable[[], float] | None) -> None:
        """Encoders (autopilot, camera), the parser, the signer and the command handler."""
        sysid = self.system_id
        ap = self.scenario.autopilot
        params = {"SYSID_THISMAV": float(sysid), "FRAME_CLASS": 1.0,
                  "CRUISE_SPEED": ap.cruise_speed_mps, "ATC_ACCEL_MAX": ap.accel_max_mps2}
        self.commands = CommandHandler(self.autopilot, self.streams, sysid, params,
                                       self._request_message)
        self._sink = PacketSink()
        self._mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=AUTOPILOT_COMPONENT)
        self._cam_mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=CAMERA_COMPONENT)
        self._parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPONENT)
        self._parser.robust_parsing = True
        clock = unix_time_s or (lambda: SIGNING_EPOCH_UNIX_S + self._t_us * 1e-6)
        self.signer = Signer(signing_key, unix_time_s=clock) if signing_key is not None else None

    # ------------------------------------------------------------------ side API
    @property
    def truth(self) -> Truth:
        """Ground truth now (state WATCHDOG while the guided target has timed out)."""
        return self._truth(FirmwareState.WATCHDOG if self.autopilot.timed_out
                           else FirmwareState.OK)

    def stats(self) -> dict[str, int]:
        """Counters: packets, rejections by class, command handling, fault injection."""
        out = dict(self.counts)
        out.update(self.commands.counts)
        ap = self.autopilot
        out.update(targets_accepted=ap.targets_accepted, targets_ignored=ap.targets_ignored,
                   guided_timeouts=ap.guided_timeouts,
                   framing_skipped_bytes=sum(f.skipped_bytes for f in self._framers),
                   framing_crc_errors=sum(f.crc_errors for f in self._framers))
        for prefix, ff in (("tx", self.tx_faults), ("rx", self.rx_faults)):
            for name in ("lost", "busoff_dropped", "corrupted", "duplicated", "reordered"):
                out[f"{prefix}_{name}"] = getattr(ff.stats, name)
        return out

    # ------------------------------------------------------------------ lockstep
    def _read_inputs(self) -> None:
        """Frame every byte waiting on the transports into packets for the rx fault injector."""
        t_us = self._t_us
        sources = [self.transport]
        if self.camera_transport is not None:
            sources.append(self.camera_transport)
        for framer, transport in zip(self._framers, sources, strict=False):
            data = transport.read()
            if not data:
                continue
            for packet in framer.feed(data):
                if self.rx_faults.passthrough:
                    self._rx_direct.append(packet)
                else:
                    self.rx_faults.push(t_us, 0, packet)

    def _tick(self, t_us: int) -> None:
        """Autopilot tick at grid time t_us [us]: due packets handled, then the rate loops."""
        if self._rx_direct:
            packets, self._rx_direct = self._rx_direct, []
            for packet in packets:
                self._receive(packet, t_us)
        if self.rx_faults.pending:
            for _, packet in self.rx_faults.pop_due(t_us):
                self._receive(packet, t_us)
        self.autopilot.tick(t_us, self.tracker.rim_left_mps, self.tracker.rim_right_mps)
        self.plant.begin_substep()
        self._next_tick_us = t_us + self.h_us

    def _receive(self, packet: bytes, t_us: int) -> None:
        """Parse one packet (CRC), check its signature, act on it and send the replies."""
        self.counts["packets_received"] += 1
        try:
            msg = self._parser.parse_char(packet)
        except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on bad input
            msg = None
        self._parser.buf = bytearray()  # one packet per call: nothing carries over
        self._parser.buf_index = 0
        if msg is None or msg.get_type() == "BAD_DATA":
            self.counts["bad_packets"] += 1
            return
        if msg.get_type().startswith("UNKNOWN"):
            self.counts["unknown_messages"] += 1
            return
        if self.signer is not None:
            verdict = self.signer.check(packet)
            if verdict is not SigCheck.OK:
                self.counts[verdict.name.lower()] += 1
                return
        for reply in self.commands.handle(msg, t_us):
            self._send(reply, t_us)

    def _advance(self, h_us: int, t_end_us: int) -> None:
        """Plant, dock contact, charging and battery over h_us [us] (a substep or part of one)."""
        ap = self.autopilot
        h_s = self.h_s if h_us == self.h_us else h_us * 1e-6
        self.plant.advance(ap.setpoint_left_mps, ap.setpoint_right_mps, h_s, ap.brake_engaged)
        self._t_us = t_end_us
        self.tracker.advanced(t_end_us, h_s, ap.driving)

    def _at_grid(self, t_us: int) -> None:
        """End of a substep at t_us [us]: rim speeds, sensors, AHRS, due telemetry, tx release."""
        self.tracker.at_grid()
        s = self.plant.s
        t_s = t_us * 1e-6
        if t_us >= self._imu_due_us:
            self._imu_due_us = next(self._imu_times)
            self._imu_sample = self.imu.values(t_s, s)
        self.ahrs.update(s)
        for name in self.streams.due(t_us):
            if name == "HEARTBEAT" and not self._heartbeat_on(t_us):
                continue
            msg = self._build(name, t_us)
            if msg is not None:
                self._send(msg, t_us)
        self._camera(t_us, t_s)
        self._flush(t_us)

    def _heartbeat_on(self, t_us: int) -> bool:
        """False while heartbeat_enabled is off or t_us lies in a faults.heartbeat_loss window."""
        if not self.heartbeat_enabled:
            return False
        return not any(a <= t_us < b for a, b in self._hb_loss)

    def _camera(self, t_us: int, t_s: float) -> None:
        """Dock camera: images on its schedule, LANDING_TARGET latency_s later, 1 Hz heartbeat."""
        if t_us >= self._cam_hb_due_us:
            self._cam_hb_due_us = next(self._cam_hb_times)
            self._send(msgs.camera_heartbeat(), t_us, camera=True)
        pending = self._dock_pending
        if t_us >= self._dock_due_us:
            self._dock_due_us = next(self._dock_times)
            image = self.camera.sample(t_s, self.plant.s)
            pending.append((t_us + self._dock_latency_us, t_us, image))
        while pending and pending[0][0] <= t_us:
            _, t_image_us, sig = pending.popleft()
            if sig["Valid"]:
                msg = msgs.landing_target(t_image_us + self._clock_offset_us, sig["X"], sig["Y"],
                                          sig["Yaw"], self.scenario.dock.fiducial_x_m)
                self._send(msg, t_us, camera=True)

    # ------------------------------------------------------------------ outgoing
    def _build(self, name: str, t_us: int) -> Any:
        """One telemetry message by name, or None when it has nothing to say yet."""
        boot_us = t_us + self._clock_offset_us
        ap = self.autopilot
        if name == "HEARTBEAT":
            return msgs.heartbeat(ap)
        if name == "ATTITUDE":
            return msgs.attitude(boot_us, self.ahrs, self._imu_sample)
        if name == "LOCAL_POSITION_NED":
            return msgs.local_position_ned(boot_us, self.ahrs) if ap.has_position(t_us) else None
        if name == "SCALED_IMU":
            return msgs.scaled_imu(boot_us, self._imu_sample)
        if name == "RAW_IMU":
            return msgs.raw_imu(boot_us, self._imu_sample)
        if name == "WHEEL_DISTANCE":
            return msgs.wheel_distance(boot_us, self.encoders, self.plant.s, self.scenario.vehicle)
        if name == "VFR_HUD":
            return msgs.vfr_hud(self.ahrs, ap, self.scenario.vehicle)
        voltage = self.battery.measure(t_us * 1e-6)
        if name == "SYS_STATUS":
            return msgs.sys_status(ap, voltage, msgs.battery_percent(self.battery.p, voltage),
                                   t_us)
        if name == "BATTERY_STATUS":
            return msgs.battery_status(self.battery, voltage, self.charging)
        return None

    def _request_message(self, msg_id: int, t_us: int) -> Any:
        """MAV_CMD_REQUEST_MESSAGE: one message by id now (None if not sent by this vehicle)."""
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return msgs.autopilot_version(self.system_id)
        for name, mid in MESSAGE_IDS.items():
            if mid == msg_id:  # a heartbeat-loss fault silences requested HEARTBEATs too
                return None if name == "HEARTBEAT" and not self._heartbeat_on(t_us) \
                    else self._build(name, t_us)
        return None

    def _send(self, msg: Any, t_us: int, camera: bool = False) -> None:
        """Pack (and sign) one message from the autopilot or the camera; offer it to tx faults."""
        (self._cam_mav if camera else self._mav).send(msg)
        for packet in self._sink.take():
            if self.signer is not None:
                packet = self.signer.sign(packet)
            self.tx_faults.push(t_us, CAMERA_COMPONENT if camera else AUTOPILOT_COMPONENT,
                                packet)

    def _flush(self, t_us: int) -> None:
        """Write the packets released at t_us to their transports (camera's own link if any)."""
        packets = self.tx_faults.pop_due(t_us)
        if not packets:
            return
        main: list[bytes] = []
        cam: list[bytes] = []
        own_link = self.camera_transport is not None
        tap = self.tap
        for comp, packet in packets:
            (cam if own_link and comp == CAMERA_COMPONENT else main).append(packet)
            if tap is not None:
                tap(t_us * 1e-6, packet)
        self.counts["packets_sent"] += len(packets)
        if main:
            self.transport.write(b"".join(main))
        if cam and self.camera_transport is not None:
            self.camera_transport.write(b"".join(cam))


def signing_time_unix_s(sim_t_s: float) -> float:
    """The default signing clock [Unix s] at sim time sim_t_s [s] (for a lockstep peer)."""
    return SIGNING_EPOCH_UNIX_S + sim_t_s



def status_line(vehicle: MavlinkVehicle, loop: Any) -> str:
    """One-line real-time status: sim time, mode, armed, pose, speed, dock, packet counters."""
    t = vehicle.truth
    ap = vehicle.autopilot
    s = vehicle.stats()
    refused = s["unsigned"] + s["bad_signature"] + s["replayed"] + s["stale_stream"]
    return (
        f"t={t.t_s:7.1f}s mode={ap.mode.name:<8} armed={int(ap.armed)} x={t.x_m:+7.3f} "
        f"y={t.y_m:+7.3f} yaw={math.degrees(t.yaw_rad):+7.1f}deg v={t.v_mps:+6.3f}m/s "
        f"docked={int(t.docked)} charging={int(t.charging)} tx={s['packets_sent']} "
        f"rx={s['packets_received']} bad={s['bad_packets']} refused={refused} "
        f"timeouts={s['guided_timeouts']} missed={getattr(loop, 'missed', 0)}"
    )
