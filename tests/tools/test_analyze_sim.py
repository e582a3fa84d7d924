"""`dockpilot analyze` of `dockpilot sim --log`: the sim's own figures back, plots, Parquet,
several logs compared."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.tools.analyze_fixtures import analyze, sim_run

DOCKING_KEYS = ("final_position_error_m", "final_lateral_error_m", "final_heading_error_deg",
                "final_x_m", "time_to_dock_s")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    d = tmp_path_factory.mktemp("sim")
    return [sim_run(d, seed=1), sim_run(d, seed=2, extra=("--faults", "loss=0.05"))]


def test_analyze_json_reproduces_sim_json(runs: list[dict]) -> None:
    for run in runs:
        sim = run["summary"]
        proc = analyze(str(run["log"]), "--json")
        assert proc.returncode == 0, proc.stderr
        got = json.loads(proc.stdout)
        assert got["docked"] == sim["docked"] and got["retries"] == sim["retries"]
        assert got["reason"] == sim["reason"] and got["seed"] == sim["seed"]
        for key in DOCKING_KEYS + ("est_error_final_approach_rms_m",
                                   "est_error_final_approach_max_m", "sim_time_s"):
            assert got[key] == pytest.approx(sim[key], abs=1e-6), key
        assert got["phase_times_s"].keys() == sim["phase_times_s"].keys()
        for phase, t in sim["phase_times_s"].items():
            assert got["phase_times_s"][phase] == pytest.approx(t, abs=1e-6), phase
        assert got["final_errors_from"] == "ground truth"
        assert got["ticks"] == round(sim["sim_time_s"] * 100) + 1
        assert got["nees_mean"] > 0 and got["nis_mean"] > 0
        assert 0.0 <= got["command_saturation_share"] <= 1.0
        assert any("DOCKED" in e["event"] for e in got["events"]) == sim["docked"]


def test_several_logs_compare_with_config_differences(runs: list[dict], tmp_path: Path) -> None:
    proc = analyze(str(runs[0]["log"]), str(runs[1]["log"]), "--json", "--plots",
                   str(tmp_path / "png"))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert [r["seed"] for r in doc["logs"]] == [1, 2]
    diff = doc["comparison"]["config_differences"]
    assert diff["seed"] == [1, 2]
    text = analyze(str(runs[0]["log"]), str(runs[1]["log"])).stdout
    assert "configuration differences" in text and "seed: 1 | 2" in text
    for name in ("trajectory", "errors", "speed", "yaw_rate", "lateness"):
        assert (tmp_path / "png" / f"{name}.png").stat().st_size > 10_000, name


def test_convert_parquet_one_table_per_channel(runs: list[dict], tmp_path: Path) -> None:
    proc = analyze(str(runs[0]["log"]), "--convert", "parquet", "--out-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    tick = pq.read_table(tmp_path / "tick.parquet")
    assert tick.num_rows == round(runs[0]["summary"]["sim_time_s"] * 100) + 1
    assert {"t_s", "phase", "est.x_m", "truth.y_m", "cmd.left_mps"} <= set(tick.column_names)
    assert tick.column("phase")[tick.num_rows - 1].as_py() == "DOCKED"
    events = pq.read_table(tmp_path / "event.parquet")
    assert "event" in events.column_names and events.num_rows >= 1
