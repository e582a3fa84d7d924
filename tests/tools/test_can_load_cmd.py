"""`dockpilot can-load`: worst-case frame bits, schedule sums, the 15 % of 500k budget."""

from __future__ import annotations

import json

import pytest

from tools.can_load_cmd import bus_load, frame_bits_worst_case
from tools.cli import main


@pytest.mark.parametrize("dlc", range(9))
def test_worst_case_frame_bits_match_the_closed_forms(dlc: int) -> None:
    # Davis et al. 2007: 55 + 10 n (standard ID), 80 + 10 n (extended ID), IFS included
    assert frame_bits_worst_case(dlc) == 55 + 10 * dlc
    assert frame_bits_worst_case(dlc, extended=True) == 80 + 10 * dlc


def test_bad_dlc_is_refused() -> None:
    with pytest.raises(ValueError, match="dlc = 9"):
        frame_bits_worst_case(9)


def test_json_full_schedule_is_at_most_15_percent_of_500k(capsys: pytest.CaptureFixture) -> None:
    """Acceptance 4: `dockpilot can-load --json` full schedule <= 15 % of 500 kbit/s."""
    assert main(["can-load", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    print(f"\ncan-load full: {out['bits_per_s']} bit/s = {out['load_percent_500k']} % of 500k")
    assert out["schedule"] == "full" and out["worst_case_bit_stuffing"] is True
    names = [f["name"] for f in out["frames"]]
    assert names == ["DD_CMD", "ACK_CMD", "CTRL_HB", "ODOM", "IMU", "DOCK_POSE", "STEER_FB",
                     "VEH_STATUS"]
    assert out["bits_per_s"] == pytest.approx(sum(f["bits_per_s"] for f in out["frames"]))
    assert out["bits_per_s"] == pytest.approx(135 * (5 * 100 + 2 * 10 + 1000 / 67), rel=1e-4)
    assert out["load_percent_500k"] == pytest.approx(100 * out["bits_per_s"] / 500_000, abs=1e-3)
    assert out["load_percent_250k"] == pytest.approx(2 * out["load_percent_500k"], abs=1e-3)
    assert out["load_percent_500k"] <= 15.0
    assert set(out["schedules"]) == {"full", "diffdrive", "ackermann"}


def test_per_vehicle_schedules_count_one_drive_type() -> None:
    from bridge.wire import Wire

    wire = Wire()
    dd = {f["name"] for f in bus_load(wire, "diffdrive")["frames"]}
    ack = {f["name"] for f in bus_load(wire, "ackermann")["frames"]}
    assert "DD_CMD" in dd and not {"ACK_CMD", "STEER_FB"} & dd
    assert {"ACK_CMD", "STEER_FB"} <= ack and "DD_CMD" not in ack
    with pytest.raises(ValueError, match="schedule = 'x'"):
        bus_load(wire, "x")


def test_text_output_says_which_schedule_it_counts(capsys: pytest.CaptureFixture) -> None:
    assert main(["can-load", "--schedule", "diffdrive"]) == 0
    text = capsys.readouterr().out
    assert "schedule 'diffdrive'" in text and "% of 500k" in text and "DOCK_POSE" in text
