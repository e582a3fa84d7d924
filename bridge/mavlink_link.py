"""MavlinkLink: the VehicleLink seam over MAVLink 2 to an autopilot (ArduPilot Rover GUIDED).

read(): drain the transport(s) -> MavlinkFramer (CRC, signature, counters) -> messages of the
target vehicle -> samples (bridge.mavlink_decode) -> Measurements; then Session.tick(now) sends
our HEARTBEAT, stream requests and mode/arm commands as due. All timing comes from clock_now()
(the control loop's Clock), so a lockstep run on a SimClock is deterministic; no thread.

write(TwistCommand): while the session is ACTIVE (GUIDED confirmed from the HEARTBEAT, armed,
vehicle heard within 3 s) one SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED with
type_mask 1479 (vx and yaw rate used; position, acceleration and yaw ignored), or with
command="attitude" one SET_ATTITUDE_TARGET (thrust = v / cruise_speed_mps in [-1, 1], body yaw
rate). Otherwise nothing is sent and write returns False: the controller stops commanding.
ControllerHeartbeat is accepted and dropped (our 1 Hz HEARTBEAT is the session's).

Sources: messages from other system ids are counted (`other_system`) and ignored; from the
target system, LANDING_TARGET is taken from any component (a camera node), everything else
from the autopilot's component only. A second link (dock_transport, `--dock-link`) carries
LANDING_TARGET only, from any system.

Health: up = session ACTIVE; detail = the session's reason (e.g. "vehicle lost: no HEARTBEAT
for more than 3 s") and every non-zero error counter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_decode import MavlinkDecoder, VehicleClock
from bridge.mavlink_frames import MavlinkFramer
from bridge.mavlink_session import Session, SessionConfig, State
from bridge.mavlink_signing import Signer
from bridge.mavlink_tlog import TlogWriter
from controller.types import (
    ControllerHeartbeat,
    DriveMode,
    LinkHealth,
    Measurements,
    Pose2D,
    TwistCommand,
    VehicleState,
    VehicleStatus,
)

TYPE_MASK_VELOCITY_YAW_RATE = 1479
"""SET_POSITION_TARGET_LOCAL_NED: position (1 + 2 + 4), acceleration (64 + 128 + 256) and yaw
(1024) ignored; velocity and yaw rate used. ArduPilot ignores a mask without the acceleration
bits."""
ATTITUDE_TYPE_MASK = 0b10000011
"""SET_ATTITUDE_TARGET: ignore roll and pitch rate and the attitude; use yaw rate, thrust."""
COMMANDS = ("position_target", "attitude")
"""Command encodings for TwistCommand."""
_LINK_STREAMS = ("imu", "dock_pose", "status", "body_velocity", "local_pose",
                 "wheel_distance")
_CHARGING = mav.MAV_BATTERY_CHARGE_STATE_CHARGING
_LOW_CHARGE_STATES = frozenset((
    mav.MAV_BATTERY_CHARGE_STATE_LOW, mav.MAV_BATTERY_CHARGE_STATE_CRITICAL,
    mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY, mav.MAV_BATTERY_CHARGE_STATE_FAILED))
_FAULT_STATES = (mav.MAV_STATE_CRITICAL, mav.MAV_STATE_EMERGENCY)


class MavlinkLink:
    """VehicleLink over MAVLink 2 (see the module docstring)."""

    def __init__(self, transport: Any, *, clock_now: Callable[[], float],
                 source_system: int | None = None, source_component: int = 191,
                 target_system: int | None = None, target_component: int | None = None,
                 signer: Signer | None = None, session: SessionConfig | None = None,
                 dock_transport: Any = None, fiducial_dock: Pose2D | None = None,
                 command: str = "position_target", cruise_speed_mps: float = 1.0,
                 tlog_path: str | None = None, fiducial_id: int | None = None,
                 unix_time_s: Callable[[], float] = time.time) -> None:
        """transport: read() -> bytes, write(bytes); clock_now() [s] times everything.

        source_system: our system id (default: the vehicle's, as a companion computer shares
        its autopilot's); source_component: ours (191, MAV_COMP_ID_ONBOARD_COMPUTER);
        target_system/component: the autopilot (default: the first autopilot HEARTBEAT);
        signer: sign what we send and accept only signed input; dock_transport: a second
        link carrying LANDING_TARGET; fiducial_dock: the target frame's pose in the dock frame;
        command: "position_target" or "attitude"; tlog_path: raw .tlog of all traffic;
        fiducial_id: accept only LANDING_TARGET of this target_num (None: any).
        """
        if command not in COMMANDS:
            raise ValueError(f"command={command!r}: expected one of {COMMANDS}")
        if not (math.isfinite(cruise_speed_mps) and cruise_speed_mps > 0):
            raise ValueError(f"cruise_speed_mps={cruise_speed_mps!r}: expected > 0 m/s")
        self.transport = transport
        self.dock_transport = dock_transport
        self._now = clock_now
        self._t0 = clock_now()
        self.signer = signer
        self.framer = MavlinkFramer(signer)
        self.dock_framer = MavlinkFramer(signer) if dock_transport is not None else None
        self._mav = mav.MAVLink(None, srcSystem=source_system or target_system or 0,
                                srcComponent=source_component)
        self._fixed_source = source_system is not None
        self.session = Session(self._send, session or SessionConfig(), target_system=target_system,
                               target_component=target_component, start_s=self._t0)
        self.decoder = MavlinkDecoder(fiducial_dock or Pose2D(0.0, 0.0, 0.0),
                                      unix_time_s=unix_time_s)
        self._dock_clocks: dict[tuple[int, int], VehicleClock] = {}
        self.command = command
        self.cruise_speed_mps = float(cruise_speed_mps)
        self.tlog = TlogWriter(tlog_path, unix_time_s) if tlog_path else None
        self._last_t = dict.fromkeys(_LINK_STREAMS, -math.inf)
        self._battery_v = math.nan
        self._charging = False
        self._battery_low = False
        self.fiducial_id = fiducial_id
        self.counts = {"other_system": 0, "other_component": 0, "other_target": 0,
                       "tx_suppressed": 0}
        self._tx_ok = 0
        self._tx_errors = 0
        self._closed = False
        self._detail_key: tuple[Any, ...] | None = None
        self._detail_text = ""
        self.events: list[str] = []

    # ------------------------------------------------------------------ receive
    def read(self, until_s: float | None = None) -> Measurements:
        """Measurements received since the previous read; runs the session's tick. Never
        waits (until_s is accepted for the VehicleLink seam and ignored)."""
        now = self._now()
        b: dict[str, list[Any]] = {s: [] for s in _LINK_STREAMS}
        if not self._closed:
            for m in self.framer.feed(self.transport.read()):
                self._log(m)
                self._dispatch(m, now, b)
            if self.dock_framer is not None:
                for m in self.dock_framer.feed(self.dock_transport.read()):
                    self._log(m)
                    if m.get_type() == "LANDING_TARGET":
                        self._dock_pose(m, now, b, dock_link=True)
            self.session.tick(now)
        if self.session.events:
            self.events.extend(self.session.events)
            self.session.events.clear()
        for name, items in b.items():
            if items:
                self._last_t[name] = now
        lt = self._last_t
        ages = {s: now - lt[s] for s in _LINK_STREAMS}
        return Measurements(now, (), tuple(b["imu"]), tuple(b["dock_pose"]), (),
                            tuple(b["status"]), ages, self.health, tuple(b["body_velocity"]),
                            tuple(b["local_pose"]), tuple(b["wheel_distance"]))

    def _dispatch(self, m: Any, now: float, b: dict[str, list[Any]]) -> None:
        """Route one accepted message of the vehicle link."""
        hdr = m.get_header()
        src_sys, src_comp = hdr.srcSystem, hdr.srcComponent
        name = m.get_type()
        s = self.session
        if name == "HEARTBEAT":
            if s.on_heartbeat(m, src_sys, src_comp, now):
                self._adopt_system_id()
                self._status(now, b)
            elif s.target_system is not None and src_sys != s.target_system:
                self.counts["other_system"] += 1
            return
        if s.target_system is None or src_sys != s.target_system:
            self.counts["other_system"] += 1
            return
        if name == "LANDING_TARGET":
            self._dock_pose(m, now, b, dock_link=False)
            return
        if src_comp != s.target_component:
            self.counts["other_component"] += 1
            return
        s.on_message(name, now)
        dec = self.decoder
        if name == "ATTITUDE":
            sample = dec.attitude(m, now)
            if sample is not None:
                b["imu"].append(sample)
        elif name == "LOCAL_POSITION_NED":
            pair = dec.local_position(m, now)
            if pair is not None:
                b["local_pose"].append(pair[0])
                b["body_velocity"].append(pair[1])
        elif name == "WHEEL_DISTANCE":
            wd = dec.wheel_distance(m, now)
            if wd is not None:
                b["wheel_distance"].append(wd)
        elif name == "COMMAND_ACK":
            s.on_ack(m, now)
        elif name == "SYS_STATUS":
            if m.voltage_battery != 0xFFFF:
                self._battery_v = m.voltage_battery * 1e-3
            self._status(now, b)
        elif name == "BATTERY_STATUS":
            charge_state = getattr(m, "charge_state", 0)
            self._charging = charge_state == _CHARGING
            self._battery_low = charge_state in _LOW_CHARGE_STATES
            if m.voltages[0] != 0xFFFF:
                self._battery_v = m.voltages[0] * 1e-3
            self._status(now, b)
        elif name == "STATUSTEXT":
            self.events.append(f"vehicle says: {m.text}")

    def _dock_pose(self, m: Any, now: float, b: dict[str, list[Any]], dock_link: bool) -> None:
        """LANDING_TARGET -> DockPoseSample; a detector on another system keeps its own clock."""
        if self.fiducial_id is not None and m.target_num != self.fiducial_id:
            self.counts["other_target"] += 1
            return
        clock = None  # on the vehicle's system: the autopilot's boot clock
        hdr = m.get_header()
        if dock_link and hdr.srcSystem != self.session.target_system:
            # another system: its own clock (min offset: the latency is underestimated)
            clock = self._dock_clocks.setdefault((hdr.srcSystem, hdr.srcComponent),
                                                 VehicleClock())
            if m.time_usec:
                clock.observe(now, m.time_usec * 1e-6)
        sample = self.decoder.landing_target(m, now, clock)
        if sample is not None:
            b["dock_pose"].append(sample)

    def _status(self, now: float, b: dict[str, list[Any]]) -> None:
        """A VehicleStatus while the session is ACTIVE (dock contact = charging)."""
        s = self.session
        if not s.active:
            return
        state = VehicleState.FAULT if s.system_status in _FAULT_STATES else VehicleState.OK
        b["status"].append(VehicleStatus(now, state, self._charging, self._charging,
                                         self._battery_v, 0, self._battery_low))

    def _adopt_system_id(self) -> None:
        """Share the vehicle's system id once known (unless source_system was given)."""
        if not self._fixed_source and self.session.target_system is not None:
            self._mav.srcSystem = self.session.target_system

    # ------------------------------------------------------------------ send
    def write(self, cmd: Any) -> bool:
        """Send a TwistCommand while ACTIVE (True if it went out); see the module docstring."""
        if isinstance(cmd, ControllerHeartbeat):
            return True
        if not isinstance(cmd, TwistCommand):
            raise ValueError(f"cmd of type {type(cmd).__name__}: a MAVLink vehicle takes "
                             "TwistCommand (the controller's twist output stage)")
        if self._closed or not self.session.active:
            self.counts["tx_suppressed"] += 1
            return False
        v, w = cmd.v_mps, cmd.omega_radps
        if cmd.mode != DriveMode.DRIVE or not (math.isfinite(v) and math.isfinite(w)):
            v = w = 0.0
        return self._send(self._twist_message(v, w))

    def _twist_message(self, v_mps: float, omega_radps: float) -> Any:
        """The command message of one twist (yaw rate: dock frame CCW + -> NED/FRD CW +)."""
        s = self.session
        t_ms = int((self._now() - self._t0) * 1000) & 0xFFFFFFFF
        if self.command == "attitude":
            thrust = max(-1.0, min(1.0, v_mps / self.cruise_speed_mps))
            return mav.MAVLink_set_attitude_target_message(
                t_ms, s.target_system or 0, s.target_component or 0, ATTITUDE_TYPE_MASK,
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, -omega_radps, thrust)
        return mav.MAVLink_set_position_target_local_ned_message(
            t_ms, s.target_system or 0, s.target_component or 0, mav.MAV_FRAME_BODY_NED,
            TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, v_mps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            -omega_radps)

    def _send(self, msg: Any) -> bool:
        """Pack (and sign), write, tlog; errors counted, never raised."""
        packet = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        if self.signer is not None:
            packet = self.signer.sign(packet)
        ok = self.transport.write(packet)
        if ok:
            self._tx_ok += 1
            if self.tlog is not None:
                self.tlog.write(packet)
        else:
            self._tx_errors += 1
        return bool(ok)

    def _log(self, m: Any) -> None:
        if self.tlog is not None:
            self.tlog.write(bytes(m.get_msgbuf()))

    # ------------------------------------------------------------------ lifecycle
    @property
    def failure(self) -> str:
        """Why the session failed ("" if it has not): a refusal or no vehicle."""
        return self.session.failure

    def shutdown(self) -> None:
        """Start the exit sequence: a zero twist now, then HOLD and disarm (pumped by read)."""
        if self.session.active:
            self._send(self._twist_message(0.0, 0.0))
        self.session.shutdown(self._now())

    @property
    def shutdown_done(self) -> bool:
        """The exit sequence has finished (or there was nothing to do)."""
        return self.session.state is State.STOPPED or (
            self.session.state is State.FAILED and self.session.target_system is None)

    # ------------------------------------------------------------------ health
    @property
    def health(self) -> LinkHealth:
        """up = session ACTIVE; detail: the session's reason and the error counters."""
        c = self.framer.counts
        ok = c["ok"]
        rejected = sum(c.values()) - ok - c["garbage_bytes"] - c["seq_lost"]
        s = self.session
        n = self.counts
        key = (s.state, s.reason, rejected, c["garbage_bytes"], c["seq_lost"],
               n["other_system"], n["other_component"], n["other_target"],
               self.decoder.implausible)
        if key != self._detail_key:  # rebuilt only when the state or an error count changed
            self._detail_key = key
            self._detail_text = self._detail()
        return LinkHealth(s.active, ok, rejected, self._tx_ok, self._tx_errors,
                          self._detail_text)

    def _detail(self) -> str:
        s = self.session
        parts = [] if s.active else [s.reason]
        for counts in (self.framer.counts, self.counts, {"implausible": self.decoder.implausible}):
            parts.extend(f"{k}={v}" for k, v in counts.items()
                         if v and k not in ("ok", "tx_suppressed"))
        return " ".join(parts)

    def stats(self) -> dict[str, Any]:
        """All counters and the session state as a plain dict (for JSON summaries)."""
        s = self.session
        return {
            "state": s.state.name, "reason": s.reason, "failure": s.failure,
            "mode": s.custom_mode, "armed": s.armed, "target_system": s.target_system,
            "target_component": s.target_component, "rx": dict(self.framer.counts),
            "dock_rx": dict(self.dock_framer.counts) if self.dock_framer else None,
            "signing": dict(self.signer.counts) if self.signer else None,
            "tx_ok": self._tx_ok, "tx_errors": self._tx_errors, **self.counts,
            "implausible": self.decoder.implausible, "refusals": list(s.refusals),
            "events": list(self.events), "tlog_packets": self.tlog.packets if self.tlog else 0,
        }

    def close(self) -> None:
        """Best effort if shutdown() was not pumped: zero twist, HOLD, disarm; then release."""
        if self._closed:
            return
        s = self.session
        if s.active or s.state is State.STOPPING:
            if s.active:
                self._send(self._twist_message(0.0, 0.0))
            self._send(mav.MAVLink_command_long_message(
                s.target_system or 0, s.target_component or 0, mav.MAV_CMD_DO_SET_MODE, 0,
                mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0, 0, 0, 0, 0))
            if not s.cfg.stay_armed:
                self._send(mav.MAVLink_command_long_message(
                    s.target_system or 0, s.target_component or 0,
                    mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0))
        self._closed = True
        if self.signer is not None:
            self.signer.close()
        if self.tlog is not None:
            self.tlog.close()
        self.transport.close()
        if self.dock_transport is not None:
            self.dock_transport.close()
