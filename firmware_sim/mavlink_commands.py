"""What the emulated Rover does with each received MAVLink message (after framing and signing).

Handled (everything else is counted in `ignored` and dropped):

- COMMAND_LONG / COMMAND_INT, answered with COMMAND_ACK to the sender:
  MAV_CMD_DO_SET_MODE (param1 base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the
  Rover mode number), MAV_CMD_COMPONENT_ARM_DISARM (param1 1/0, param2 21196 forces),
  MAV_CMD_SET_MESSAGE_INTERVAL (see mavlink_telemetry), MAV_CMD_REQUEST_MESSAGE (one
  message now), MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (AUTOPILOT_VERSION); any other
  command: MAV_RESULT_UNSUPPORTED. A refused arm also sends STATUSTEXT "PreArm: ...".
- SET_MODE (MAVProxy's `mode` may use it): like DO_SET_MODE, acknowledged as DO_SET_MODE.
- SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED / BODY_OFFSET_NED with type_mask
  1479 semantics: position, acceleration and yaw ignored, velocity and yaw rate used ->
  GUIDED twist (vx forward, negative backwards; yaw_rate FRD, clockwise +). A mask without
  all three acceleration-ignore bits is ignored, as ArduPilot Rover does; other masks
  (position targets, heading from the velocity vector) and other frames are not emulated
  (ignored, counted).
- SET_ATTITUDE_TARGET with the attitude ignored, thrust and body yaw rate used -> GUIDED
  twist (thrust in [-1, 1] x cruise speed; body_yaw_rate FRD).
- REQUEST_DATA_STREAM (stream groups), PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET
  (a small read-only parameter table answered with PARAM_VALUE), HEARTBEAT (counted).

Targeted messages for another system, or for another component than the autopilot (1) and
broadcast (0), are counted in `wrong_target` and dropped.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_sim.autopilot import FORCE_ARM_MAGIC, MAV_RESULT_ACCEPTED, Autopilot
from firmware_sim.mavlink_telemetry import StreamScheduler

AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
POS_IGNORE = 0b111
VEL_IGNORE = 0b111000
ACC_IGNORE = 0b111000000
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
ATT_YAW_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
ATT_THRUST_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATT_ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
BODY_FRAMES = (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)


class CommandHandler:
    """Dispatches received messages to the autopilot and the stream scheduler; builds replies."""

    def __init__(self, autopilot: Autopilot, streams: StreamScheduler, system_id: int,
                 params: dict[str, float], request_message: Any) -> None:
        self.autopilot = autopilot
        self.streams = streams
        self.system_id = system_id
        self.params = params
        self._request_message = request_message
        """callable(name, t_us) -> message or None: builds one telemetry message now."""
        self.counts: dict[str, int] = {"handled": 0, "ignored": 0, "wrong_target": 0,
                                       "masks_ignored": 0, "gcs_heartbeats": 0}
        self._handlers = {
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "SET_MODE": self._set_mode_msg,
            "SET_POSITION_TARGET_LOCAL_NED": self._position_target,
            "SET_ATTITUDE_TARGET": self._attitude_target,
            "REQUEST_DATA_STREAM": self._request_data_stream,
            "PARAM_REQUEST_LIST": self._param_list,
            "PARAM_REQUEST_READ": self._param_read,
            "PARAM_SET": self._param_read,
        }

    def handle(self, msg: Any, t_us: int) -> list[Any]:
        """Act on one received message at t_us [us]; returns the reply messages to send."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.counts["gcs_heartbeats"] += 1
            return []
        handler = self._handlers.get(kind)
        if handler is None:
            self.counts["ignored"] += 1
            return []
        if not self._for_us(msg):
            self.counts["wrong_target"] += 1
            return []
        self.counts["handled"] += 1
        return handler(msg, t_us)

    def _for_us(self, msg: Any) -> bool:
        """True if the message targets this system (and its autopilot or every component)."""
        if getattr(msg, "target_system", self.system_id) != self.system_id:
            return False
        return getattr(msg, "target_component", 0) in (0, AUTOPILOT_COMPONENT)

    # ------------------------------------------------------------------ commands
    def _command_long(self, msg: Any, t_us: int) -> list[Any]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._command(msg, msg.command, p, t_us)

    def _command_int(self, msg: Any, t_us: int) -> list[Any]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        return self._command(msg, msg.command, p, t_us)

    def _command(self, msg: Any, command: int, p: tuple[float, ...], t_us: int) -> list[Any]:
        """Run one MAV_CMD; the COMMAND_ACK (and any extra reply) goes back to the sender."""
        ap = self.autopilot
        extra: list[Any] = []
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(int(p[0]), p[1], t_us)
        elif command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = p[0] == 1.0
            result = ap.arm(t_us, arm, force=round(p[1]) == FORCE_ARM_MAGIC)
            if arm and result != MAV_RESULT_ACCEPTED:
                extra.append(mavlink.MAVLink_statustext_message(
                    mavlink.MAV_SEVERITY_CRITICAL, b"PreArm: Need Position Estimate", 0, 0))
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.streams.set_message_interval(int(p[0]), p[1], t_us)
        elif command in (mavlink.MAV_CMD_REQUEST_MESSAGE,
                         mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                      if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else int(p[0]))
            reply = self._request_message(msg_id, t_us)
            result = MAV_RESULT_ACCEPTED if reply is not None else mavlink.MAV_RESULT_UNSUPPORTED
            if reply is not None:
                extra.append(reply)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        src = msg.get_srcSystem(), msg.get_srcComponent()
        ack = mavlink.MAVLink_command_ack_message(command, result, 0, 0, *src)
        return [ack, *extra]

    def _set_mode(self, base_mode: int, custom_mode: float, t_us: int) -> int:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return self.autopilot.set_mode(t_us, int(custom_mode))

    def _set_mode_msg(self, msg: Any, t_us: int) -> list[Any]:
        result = self._set_mode(msg.base_mode, msg.custom_mode, t_us)
        src = msg.get_srcSystem(), msg.get_srcComponent()
        return [mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, result, 0, 0,
                                                    *src)]

    # ------------------------------------------------------------------ guided targets
    def _position_target(self, msg: Any, t_us: int) -> list[Any]:
        mask = msg.type_mask
        usable = (
            msg.coordinate_frame in BODY_FRAMES
            and mask & ACC_IGNORE == ACC_IGNORE
            and mask & POS_IGNORE == POS_IGNORE
            and not mask & VEL_IGNORE
            and not mask & YAW_RATE_IGNORE
        )
        if not usable:
            self.counts["masks_ignored"] += 1
            return []
        self.autopilot.guided_twist(t_us, msg.vx, -msg.yaw_rate)
        return []

    def _attitude_target(self, msg: Any, t_us: int) -> list[Any]:
        mask = msg.type_mask
        if mask & (ATT_YAW_RATE_IGNORE | ATT_THRUST_IGNORE) or not mask & ATT_ATTITUDE_IGNORE:
            self.counts["masks_ignored"] += 1
            return []
        thrust = msg.thrust if math.isfinite(msg.thrust) else math.nan
        thrust = min(max(thrust, -1.0), 1.0)
        self.autopilot.guided_twist(t_us, thrust * self.autopilot.ap.cruise_speed_mps,
                                    -msg.body_yaw_rate)
        return []

    # ------------------------------------------------------------------ streams, params
    def _request_data_stream(self, msg: Any, t_us: int) -> list[Any]:
        if not self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate,
                                                bool(msg.start_stop), t_us):
            self.counts["ignored"] += 1
        return []

    def _param_value(self, name: str) -> Any:
        names = list(self.params)
        return mavlink.MAVLink_param_value_message(
            name.encode(), float(self.params[name]), mavlink.MAV_PARAM_TYPE_REAL32, len(names),
            names.index(name))

    def _param_list(self, msg: Any, t_us: int) -> list[Any]:
        return [self._param_value(name) for name in self.params]

    def _param_read(self, msg: Any, t_us: int) -> list[Any]:
        """PARAM_REQUEST_READ / PARAM_SET: the current value (the table is read-only)."""
        raw = msg.param_id
        name = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
        if name not in self.params:
            index = getattr(msg, "param_index", -1)
            if not 0 <= index < len(self.params):
                return []
            name = list(self.params)[index]
        return [self._param_value(name)]
