"""`dockpilot track`: the acceptance figures (via the module function) and the CLI surface."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tools import track_cmd
from tools.cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "courses" / "lane_change.csv"


def test_acceptance_circle_5_at_1_5_mps_settled_rms() -> None:
    r = track_cmd.run_track("circle:5", 1.5)
    print(f"track circle:5 @1.5 m/s: settled_rms_m={r.settled_rms_m:.3e} "
          f"cross_track_rms_m={r.cross_track_rms_m:.3e} max={r.cross_track_max_m:.3e} "
          f"duration_s={r.duration_s:.2f}")
    assert r.reached_end and r.duration_s > 40.0  # two laps
    assert r.settled_rms_m is not None and r.settled_rms_m <= 0.01


def test_acceptance_scurve_at_1_5_mps_rms() -> None:
    r = track_cmd.run_track("scurve", 1.5)
    print(f"track scurve @1.5 m/s: cross_track_rms_m={r.cross_track_rms_m:.4f} "
          f"max={r.cross_track_max_m:.4f} settled={r.settled_rms_m:.4f} "
          f"duration_s={r.duration_s:.2f}")
    assert r.reached_end
    assert r.cross_track_rms_m <= 0.03


def test_reverse_and_csv_courses_track_too() -> None:
    r = track_cmd.run_track("scurve", -1.5)
    assert r.reached_end and r.cross_track_rms_m <= 0.03
    r = track_cmd.run_track(str(EXAMPLE), 1.5)
    assert r.reached_end and r.cross_track_rms_m <= 0.03


def test_json_output_has_the_agreed_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--course", "circle:5:0.25", "--speed", "1.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("cross_track_rms_m", "cross_track_max_m", "settled_rms_m", "duration_s"):
        assert key in out
    assert out["settled_rms_m"] is None  # the quarter lap ends before the 10 s settling time
    assert out["reached_end"] is True
    assert 0.0 < out["duration_s"] < 10.0
    assert math.isfinite(out["cross_track_rms_m"])


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--course", "circle:3:0.5", "--dt", "0.02"]) == 0
    text = capsys.readouterr().out
    assert "cross-track RMS" in text and "end reached" in text


def test_csv_course_with_initial_heading(tmp_path: Path) -> None:
    course = tmp_path / "c.csv"
    course.write_text("# initial_yaw_rad: 0.2\nx_m,y_m\n0,0\n10,0\n20,0\n", encoding="utf-8")
    r = track_cmd.run_track(str(course), 1.0)
    assert r.reached_end
    # Starting 0.2 rad off the path heading gives a real transient that pure pursuit removes.
    assert 0.05 < r.cross_track_max_m < 1.0


@pytest.mark.parametrize(
    ("course", "fragment"),
    [
        ("circle:abc", "'circle:abc'"),
        ("circle:-2", "radius -2.0 m"),
        ("circle:5:0", "laps 0.0"),
        ("circle", "'circle'"),
        ("lemniscate", "unknown course"),
        ("no/such/file.csv", "no such file"),
    ],
)
def test_bad_course_names_the_value_and_the_accepted_forms(
        course: str, fragment: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--course", course]) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert "circle:R" in err and "scurve" in err and "CSV" in err


def test_bad_speed_and_dt_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--course", "scurve", "--speed", "0"]) == 2
    assert "--speed 0.0" in capsys.readouterr().err
    assert main(["track", "--course", "scurve", "--dt", "-1"]) == 2
    assert "--dt -1.0" in capsys.readouterr().err
    assert main(["track", "--course", "scurve", "--lookahead-min", "0"]) == 2
    assert "lookahead_min_m" in capsys.readouterr().err
