"""tools.mavlink_attack and row 7d's watch: without signing the forged packets are acted on
(so the row's judge can see an attack that gets through); with signing none is."""

from __future__ import annotations

from firmware_sim.scenario import load_scenario
from tools.campaign_forged import SIGNING_KEY_7D, ForgeWatch
from tools.mavlink_attack import Attacker
from tools.sil import MavlinkOptions, run_sil


def _attacked_run(key: bytes | None) -> tuple[ForgeWatch, Attacker, object]:
    attackers: list[Attacker] = []

    def tamper(vehicle_end, controller_end, unix_time_s):
        attackers.append(Attacker(0, unix_time_s))
        return attackers[0].wrap(vehicle_end, controller_end)

    watch = ForgeWatch()
    r = run_sil(load_scenario(None), seed=3, max_time_s=6.0, record=False, wire="mavlink",
                on_open=watch.open, probe=watch, mavlink=MavlinkOptions(key, tamper))
    return watch, attackers[0], r


def test_without_signing_the_forged_packets_are_acted_on_and_seen() -> None:
    watch, attacker, r = _attacked_run(None)
    assert all(n > 0 for k, n in attacker.counts.items() if "replayed" not in k)
    assert watch.forged_samples > 0  # forged ATTITUDE / position / battery reached the loop
    assert watch.forged_mode_ticks > 0  # the forged DO_SET_MODE / SET_MODE MANUAL took hold
    assert "vehicle refused GUIDED" in r.reason or not watch.link.session.been_active


def test_with_signing_none_is_acted_on_and_every_one_is_counted() -> None:
    watch, attacker, r = _attacked_run(SIGNING_KEY_7D)
    c = attacker.counts
    vs, rx = r.vehicle_stats, r.link_stats["rx"]
    assert vs["unsigned"] == c["to_vehicle_unsigned"] > 0
    assert vs["bad_signature"] == c["to_vehicle_wrong_key"] > 0
    assert vs["replayed"] == c["to_vehicle_replayed"] > 0
    assert rx["unsigned"] == c["to_controller_unsigned"] > 0
    assert rx["bad_signature"] == c["to_controller_wrong_key"] > 0
    assert rx["replayed"] == c["to_controller_replayed"] > 0
    assert watch.forged_samples == watch.forged_target_ticks == 0
    assert watch.mode_lost_ticks == watch.forged_mode_ticks == 0
    assert watch.link.session.been_active
