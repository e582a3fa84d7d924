"""A small lockstep ground station for the MAVLink vehicle tests: pymavlink over a BytePipe."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.byte_pipe import BytePipe
from bridge.mavlink_signing import Signer
from firmware_sim.mavlink_vehicle import MavlinkVehicle, signing_time_unix_s
from firmware_sim.scenario import Scenario

MASK_VEL_YAWRATE = 1479
"""SET_POSITION_TARGET_LOCAL_NED type_mask: velocity + yaw rate (position/accel/yaw ignored)."""


class _Out:
    """pymavlink `file` of the client: packets go to the pipe (signed when a signer is set)."""

    def __init__(self, client: Client) -> None:
        self.client = client

    def write(self, data: bytes) -> None:
        signer = self.client.signer
        self.client.pipe.b.write(signer.sign(bytes(data)) if signer is not None else data)


class Client:
    """Vehicle + GCS in one thread: `run(seconds)` steps the vehicle and collects its messages."""

    def __init__(self, scenario: Scenario | None = None, seed: int = 0, *,
                 vehicle_key: bytes | None = None, client_key: bytes | None = None,
                 camera_link: bool = False, dt_s: float = 0.01) -> None:
        self.pipe = BytePipe()
        self.cam_pipe = BytePipe() if camera_link else None
        self.sent_bytes: list[bytes] = []
        self.vehicle = MavlinkVehicle(
            scenario or Scenario(), seed, self.pipe.a,
            camera_transport=self.cam_pipe.a if self.cam_pipe else None,
            signing_key=vehicle_key, tap=lambda t, p: self.sent_bytes.append(p))
        self.signer = (Signer(client_key, unix_time_s=lambda: signing_time_unix_s(self.vehicle.t_s))
                       if client_key is not None else None)
        self.mav = mavlink.MAVLink(_Out(self), srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.cam_parser = mavlink.MAVLink(None)
        self.cam_parser.robust_parsing = True
        self.dt_s = dt_s
        self.log: list[tuple[float, Any]] = []
        self.cam_log: list[tuple[float, Any]] = []

    def run(self, seconds: float) -> list[tuple[float, Any]]:
        """Step the vehicle `seconds` of sim time; the (t_s, message) pairs received meanwhile."""
        out: list[tuple[float, Any]] = []
        for _ in range(round(seconds / self.dt_s)):
            self.vehicle.step(self.dt_s)
            t = self.vehicle.t_s
            data = self.pipe.b.read()
            if data:
                out += [(t, m) for m in self.parser.parse_buffer(data) or []]
            if self.cam_pipe is not None:
                data = self.cam_pipe.b.read()
                if data:
                    self.cam_log += [(t, m) for m in self.cam_parser.parse_buffer(data) or []]
        self.log += out
        return out

    def command(self, command: int, *params: float, target: tuple[int, int] = (1, 1)) -> None:
        """Send COMMAND_LONG (params padded to 7)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(target[0], target[1], command, 0, *p)

    def ack(self, command: int, seconds: float = 0.1) -> int | None:
        """Run and return the result of the first COMMAND_ACK for `command` (None if none)."""
        for _, m in self.run(seconds):
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return int(m.result)
        return None

    def set_mode(self, mode: int) -> int | None:
        """DO_SET_MODE (custom mode) -> ACK result."""
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        return self.ack(mavlink.MAV_CMD_DO_SET_MODE)

    def arm(self, arm: bool = True) -> int | None:
        """COMPONENT_ARM_DISARM -> ACK result."""
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)
        return self.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)

    def twist(self, vx_mps: float, yaw_rate_frd_radps: float, mask: int = MASK_VEL_YAWRATE,
              frame: int = mavlink.MAV_FRAME_BODY_NED) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with body velocity and FRD yaw rate."""
        self.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, mask, 0, 0, 0, vx_mps, 0, 0, 0, 0, 0, 0, yaw_rate_frd_radps)

    def drive(self, vx_mps: float, yaw_rate_frd_radps: float, seconds: float,
              period_s: float = 0.05, **kw: Any) -> None:
        """Stream a twist target every period_s for `seconds`."""
        for _ in range(round(seconds / period_s)):
            self.twist(vx_mps, yaw_rate_frd_radps, **kw)
            self.run(period_s)

    def guided_armed(self) -> None:
        """Wait for the position estimate, then GUIDED and armed (asserted)."""
        self.run(max(0.0, self.vehicle.autopilot.ap.position_ready_s - self.vehicle.t_s) + 0.05)
        assert self.set_mode(15) == mavlink.MAV_RESULT_ACCEPTED
        assert self.arm() == mavlink.MAV_RESULT_ACCEPTED


def of_type(log: list[tuple[float, Any]], kind: str) -> list[tuple[float, Any]]:
    """The (t_s, message) pairs of one message type."""
    return [(t, m) for t, m in log if m.get_type() == kind]
