"""A MAVLink attacker in the lockstep SIL byte pipe (campaign row 7d: signing on).

`Attacker.wrap(vehicle_end, controller_end)` returns the two pipe ends the emulator and the
controller then use: each read() returns the genuine bytes plus, every `every_reads` reads,
three attack packets in that direction:

- forged unsigned: a MAVLink 2 packet with no signature;
- forged with a wrong key: signed with another key (its timestamp one day ahead, which must
  not poison the genuine stream's timestamp);
- replayed: a genuine signed packet of this direction captured at least `replay_age_reads`
  reads earlier and sent again unchanged.

What is forged, spoofing the other side's system and component ids:

- to the vehicle (as the controller): DO_SET_MODE MANUAL, a forced disarm (COMPONENT_ARM_DISARM
  0 / 21196), SET_MODE MANUAL, and a GUIDED target of FORGED_SPEED_MPS;
- to the controller (as the autopilot): a HEARTBEAT in MANUAL and disarmed, ATTITUDE with a
  yaw rate of FORGED_YAW_RATE_RADPS, LOCAL_POSITION_NED at FORGED_NORTH_M, and a SYS_STATUS
  with a battery of FORGED_BATTERY_MV.

The marker values are what nothing genuine sends, so a judge can tell whether any forged
packet was acted on. The attacker is seeded and counts what it injected (`counts`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_signing import Signer, key_from_passphrase
from firmware_sim.mavlink_io import PacketFramer

FORGED_SPEED_MPS = 1.75
FORGED_YAW_RATE_RADPS = 2.345
FORGED_NORTH_M = 321.0
FORGED_BATTERY_MV = 5123
MANUAL = 0
FORCE_DISARM = 21196.0
WRONG_KEY = key_from_passphrase("not the dock's key")


def _to_vehicle(i: int, target: int) -> Any:
    """Forged message i (rotating) to the vehicle: mode, disarm, SET_MODE, a GUIDED target."""
    kind = i % 4
    if kind == 0:
        return mav.MAVLink_command_long_message(target, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                                mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL,
                                                0, 0, 0, 0, 0)
    if kind == 1:
        return mav.MAVLink_command_long_message(target, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                0, FORCE_DISARM, 0, 0, 0, 0, 0)
    if kind == 2:
        return mav.MAVLink_set_mode_message(target, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                            MANUAL)
    return mav.MAVLink_set_position_target_local_ned_message(
        0, target, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, FORGED_SPEED_MPS, 0, 0, 0, 0, 0,
        0, 0)


def _to_controller(i: int) -> Any:
    """Forged message i (rotating) to the controller: HEARTBEAT, ATTITUDE, position, battery."""
    kind = i % 4
    if kind == 0:
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER,
                                             mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL,
                                             mav.MAV_STATE_ACTIVE, 3)
    if kind == 1:
        return mav.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, -FORGED_YAW_RATE_RADPS)
    if kind == 2:
        return mav.MAVLink_local_position_ned_message(0, FORGED_NORTH_M, 0.0, 0.0, 0.0, 0.0,
                                                      0.0)
    return mav.MAVLink_sys_status_message(0, 0, 0, 0, FORGED_BATTERY_MV, 0, 5, 0, 0, 0, 0, 0,
                                          0)


class _Direction:
    """One direction of the attack: captures genuine packets, builds the injected ones."""

    def __init__(self, name: str, forge: Callable[[int], Any], src: tuple[int, int],
                 attacker: Attacker) -> None:
        self.name = name
        self._forge = forge
        self._mav = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        self._framer = PacketFramer()
        self._captured: deque[tuple[int, bytes]] = deque(maxlen=256)
        self._att = attacker
        self._reads = 0
        self._n = 0

    def inject(self, genuine: bytes) -> bytes:
        """Attack bytes to append to this read of genuine bytes."""
        self._reads += 1
        a = self._att
        for packet in self._framer.feed(genuine):
            if packet[2] & 1:  # signed: a replay candidate
                self._captured.append((self._reads, packet))
        if self._reads % a.every_reads:
            return b""
        msg = self._forge(self._n)
        self._n += 1
        unsigned = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        out = [unsigned, a.wrong_signer.sign(unsigned)]
        old = [p for r, p in self._captured if self._reads - r >= a.replay_age_reads]
        if old:
            out.append(old[int(a.rng.integers(len(old)))])
            a.counts[f"{self.name}_replayed"] += 1
        a.counts[f"{self.name}_unsigned"] += 1
        a.counts[f"{self.name}_wrong_key"] += 1
        return b"".join(out)


class AttackEnd:
    """A pipe end whose read() also returns the attacker's packets; write() passes through."""

    def __init__(self, inner: Any, direction: _Direction) -> None:
        self._inner = inner
        self._dir = direction

    def read(self) -> bytes:
        """Genuine bytes, then the attack packets of this read (if any)."""
        data = self._inner.read()
        return data + self._dir.inject(data)

    def write(self, data: bytes) -> int:
        """Send bytes to the peer unchanged."""
        return self._inner.write(data)

    def pending(self) -> int:
        """Bytes waiting (genuine only)."""
        return self._inner.pending()

    def close(self) -> None:
        """Close the inner end."""
        self._inner.close()


class Attacker:
    """Forged (unsigned, wrong key) and replayed packets into both directions of a byte pipe."""

    def __init__(self, seed: int, unix_time_s: Callable[[], float], *, system_id: int = 1,
                 every_reads: int = 7, replay_age_reads: int = 50) -> None:
        """unix_time_s: the signing clock [s] (the wrong key's stamps run one day ahead)."""
        self.rng = np.random.default_rng([seed, 0x7D])
        self.every_reads = every_reads
        self.replay_age_reads = replay_age_reads
        self.system_id = system_id
        self.wrong_signer = Signer(WRONG_KEY, unix_time_s=lambda: unix_time_s() + 86400.0)
        self.counts = {f"{d}_{k}": 0 for d in ("to_vehicle", "to_controller")
                       for k in ("unsigned", "wrong_key", "replayed")}

    def wrap(self, vehicle_end: Any, controller_end: Any) -> tuple[AttackEnd, AttackEnd]:
        """(the vehicle's end, the controller's end) with the attack in both directions."""
        sysid = self.system_id
        to_vehicle = _Direction("to_vehicle", lambda i: _to_vehicle(i, sysid),
                                (sysid, mav.MAV_COMP_ID_ONBOARD_COMPUTER), self)
        to_controller = _Direction("to_controller", _to_controller,
                                   (sysid, mav.MAV_COMP_ID_AUTOPILOT1), self)
        return AttackEnd(vehicle_end, to_vehicle), AttackEnd(controller_end, to_controller)
