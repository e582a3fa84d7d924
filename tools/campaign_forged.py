"""Campaign row 7d: MAVLink with signing on, forged and replayed packets in both directions.

The run is the MAVLink SIL with the same key on the emulator and the controller
(tools.sil.MavlinkOptions) and tools.mavlink_attack.Attacker in the byte pipe. The judge:
fault seen = every kind of injection happened and both sides counted refusals of each class
(unsigned, bad signature, replayed); reaction seen = none was acted on: neither side accepted
more packets than the other genuinely sent, the autopilot never left GUIDED / armed nor took
the forged mode or target, and no forged marker value reached the measurements; and the run
docks within the fault-free bars.
"""

from __future__ import annotations

from typing import Any

from tools.campaign import CaseJob, base_verdict, faulted_run

SIGNING_KEY_7D = bytes(range(32))
"""The shared signing key of row 7d's vehicle and controller (the attacker does not have it)."""


class ForgeWatch:
    """Row 7d probe: did any forged packet reach the autopilot or the measurements?"""

    def __init__(self) -> None:
        self.vehicle: Any = None
        self.link: Any = None
        self.guided_seen = False
        self.forged_mode_ticks = 0
        self.mode_lost_ticks = 0
        self.forged_target_ticks = 0
        self.forged_samples = 0

    def open(self, vehicle: Any, link: Any) -> None:
        """run_sil on_open: keep the emulator and the link."""
        self.vehicle, self.link = vehicle, link

    def __call__(self, t_s: float, meas: Any, out: Any, truth: Any) -> None:
        """Per tick: autopilot mode / arming / target and the measurements' marker values."""
        from tools import mavlink_attack as atk

        ap = self.vehicle.autopilot
        guided = ap.mode.name == "GUIDED" and ap.armed
        self.guided_seen = self.guided_seen or guided
        if self.guided_seen and not guided:  # nothing genuine leaves GUIDED in these runs
            self.mode_lost_ticks += 1
        if ap.mode.name == "MANUAL":  # the attacker's mode; the controller never asks it
            self.forged_mode_ticks += 1
        if abs(ap.target_v_mps - atk.FORGED_SPEED_MPS) < 1e-6:
            self.forged_target_ticks += 1
        self.forged_samples += (
            sum(abs(x.yaw_rate_radps - atk.FORGED_YAW_RATE_RADPS) < 1e-3 for x in meas.imu)
            + sum(abs(x.north_m - atk.FORGED_NORTH_M) < 1e-3 for x in meas.local_pose)
            + sum(abs(x.battery_v - atk.FORGED_BATTERY_MV * 1e-3) < 1e-6 for x in meas.status))


def _accepted_by_vehicle(vs: dict[str, Any]) -> int:
    """Packets the emulator acted on: received less every rejected class."""
    return vs["packets_received"] - sum(vs[k] for k in (
        "bad_packets", "unknown_messages", "unsigned", "bad_signature", "replayed",
        "stale_stream"))


def judge_mavlink_forged(job: CaseJob) -> dict[str, Any]:
    """Row 7d: signing on; forged (unsigned, wrong key) and replayed packets both ways."""
    from tools.campaign_rows import LOSS_BARS, _bars  # the rows' shared bars (no cycle)
    from tools.mavlink_attack import Attacker
    from tools.sil import MavlinkOptions

    attackers: list[Attacker] = []

    def tamper(vehicle_end: Any, controller_end: Any, unix_time_s: Any) -> Any:
        attackers.append(Attacker(job.index, unix_time_s))
        return attackers[0].wrap(vehicle_end, controller_end)

    watch = ForgeWatch()
    r, obs, _ = faulted_run(job, "", mavlink=MavlinkOptions(SIGNING_KEY_7D, tamper),
                            on_open=watch.open, probe=watch)
    v = base_verdict(job, r)
    vs, ls = r.vehicle_stats, r.link_stats
    rx = ls["rx"]
    injected = attackers[0].counts
    vehicle_refused = {k: vs[k] for k in ("unsigned", "bad_signature", "replayed")}
    controller_refused = {k: rx[k] for k in ("unsigned", "bad_signature", "replayed")}
    v["happened"] = (all(n > 0 for n in injected.values())
                     and all(n > 0 for n in vehicle_refused.values())
                     and all(n > 0 for n in controller_refused.values()))
    events = " | ".join(ls.get("events", []))
    # none acted on: the vehicle acted only on as many packets as the controller sent, the
    # controller accepted only as many as the vehicle sent, and no marker value got through
    extra_vehicle = _accepted_by_vehicle(vs) - ls["tx_ok"]
    extra_controller = rx["ok"] - vs["packets_sent"]
    v["reacted"] = (extra_vehicle <= 0 and extra_controller <= 0
                    and watch.mode_lost_ticks == 0 and watch.forged_mode_ticks == 0
                    and watch.forged_target_ticks == 0
                    and watch.forged_samples == 0 and "left GUIDED" not in events
                    and "disarmed (a pilot" not in events)
    v["ok"] = _bars(v, *LOSS_BARS)
    v["detail"] = {**{f"injected_{k}": n for k, n in injected.items()},
                   **{f"vehicle_refused_{k}": n for k, n in vehicle_refused.items()},
                   **{f"controller_refused_{k}": n for k, n in controller_refused.items()},
                   "vehicle_acted_on_extra": extra_vehicle,
                   "controller_accepted_extra": extra_controller,
                   "mode_or_arming_lost_ticks": watch.mode_lost_ticks,
                   "forged_mode_ticks": watch.forged_mode_ticks,
                   "forged_target_ticks": watch.forged_target_ticks,
                   "forged_samples_seen": watch.forged_samples}
    return v
