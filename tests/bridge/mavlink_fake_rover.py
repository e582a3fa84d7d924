"""A tiny ArduPilot-Rover-like MAVLink peer for the link's unit tests (not the emulator).

It answers DO_SET_MODE / COMPONENT_ARM_DISARM with COMMAND_ACK (or a configured refusal),
reports mode and arming in its 1 Hz HEARTBEAT, streams ATTITUDE and LOCAL_POSITION_NED at
25 Hz once asked, and integrates the last body-NED velocity / yaw-rate target kinematically
(stopping 3 s after the last one, as ArduPilot does). firmware_sim is the real emulator.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_frames import MavlinkFramer


class FakeRover:
    """Rover peer on one byte-pipe end; step(t) advances it to time t [s]."""

    def __init__(self, end, *, sysid: int = 1, refuse_mode: int | None = None,
                 refuse_arm: int | None = None, signer=None) -> None:
        self.end = end
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.framer = MavlinkFramer(signer)
        self.signer = signer
        self.refuse_mode = refuse_mode
        self.refuse_arm = refuse_arm
        self.mode = 0  # MANUAL
        self.armed = False
        self.heartbeat_on = True
        self.streaming = False
        self.north = self.east = 0.0
        self.yaw = 0.0
        self.v = self.yaw_rate = 0.0
        self.last_target_s = -math.inf
        self.targets = 0
        self.t = 0.0
        self._next_hb = 0.0
        self._next_tel = 0.0

    def _send(self, msg) -> None:
        pkt = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        if self.signer is not None:
            pkt = self.signer.sign(pkt)
        self.end.write(pkt)

    def step(self, t: float) -> None:
        """Handle what arrived, integrate to t, send what is due."""
        dt = t - self.t
        self.t = t
        for m in self.framer.feed(self.end.read()):
            self._handle(m)
        if t - self.last_target_s > 3.0 or self.mode != 15 or not self.armed:
            self.v = self.yaw_rate = 0.0
        self.yaw += self.yaw_rate * dt
        self.north += self.v * math.cos(self.yaw) * dt
        self.east += self.v * math.sin(self.yaw) * dt
        if self.heartbeat_on and t >= self._next_hb:
            self._next_hb += 1.0
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if self.armed else 0)
            self._send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER,
                                                     mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                     self.mode, mav.MAV_STATE_ACTIVE, 3))
        if self.streaming and t >= self._next_tel:
            self._next_tel += 0.04
            ms = int(t * 1000)
            self._send(mav.MAVLink_attitude_message(ms, 0.0, 0.0, self.yaw, 0.0, 0.0,
                                                    self.yaw_rate))
            self._send(mav.MAVLink_local_position_ned_message(
                ms, self.north, self.east, 0.0, self.v * math.cos(self.yaw),
                self.v * math.sin(self.yaw), 0.0))
            self._send(mav.MAVLink_sys_status_message(0, 0, 0, 0, 12600, 0, 90, 0, 0, 0, 0,
                                                      0, 0))

    def _ack(self, command: int, result: int) -> None:
        self._send(mav.MAVLink_command_ack_message(command, result, 0, 0, 0, 0))

    def _handle(self, m) -> None:
        name = m.get_type()
        if name == "COMMAND_LONG":
            if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.streaming = True
                self._ack(m.command, mav.MAV_RESULT_ACCEPTED)
            elif m.command == mav.MAV_CMD_DO_SET_MODE:
                if self.refuse_mode is not None and int(m.param2) == 15:
                    self._ack(m.command, self.refuse_mode)
                else:
                    self.mode = int(m.param2)
                    self._ack(m.command, mav.MAV_RESULT_ACCEPTED)
            elif m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                if self.refuse_arm is not None and m.param1 == 1:
                    self._ack(m.command, self.refuse_arm)
                else:
                    self.armed = m.param1 == 1
                    self._ack(m.command, mav.MAV_RESULT_ACCEPTED)
        elif name == "SET_POSITION_TARGET_LOCAL_NED":
            if m.type_mask == 1479 and m.coordinate_frame == mav.MAV_FRAME_BODY_NED:
                self.targets += 1
                self.last_target_s = self.t
                self.v, self.yaw_rate = m.vx, m.yaw_rate
