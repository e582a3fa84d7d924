"""`dockpilot analyze` of wire logs: a MAVLink .tlog (written like an autopilot's, and one
written by pymavlink's own logger on a live UDP link) and the CAN SIL's candump .log."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.tools.analyze_fixtures import analyze, autopilot_messages, sim_run, write_tlog


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_autopilot_tlog_modes_tracking_rates_and_plots(tmp_path: Path) -> None:
    tlog = write_tlog(tmp_path / "rover.tlog", seconds=6.0, rate_hz=20.0)
    proc = analyze(str(tlog), "--json", "--plots", str(tmp_path / "png"))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["format"] == "tlog" and doc["bad_packets"] == 0
    assert [m["mode"] for m in doc["modes"]] == ["MANUAL", "GUIDED"]
    assert doc["modes"][1]["t_start_s"] == pytest.approx(2.0, abs=0.01)
    rates = doc["message_rates"]
    assert rates["LOCAL_POSITION_NED"]["rate_hz"] == pytest.approx(20.0, rel=1e-6)
    assert rates["HEARTBEAT"]["rate_hz"] == pytest.approx(2.0, rel=1e-6)
    assert rates["LOCAL_POSITION_NED"]["gaps"] == 0
    yaws = [(i / 20.0, 0.2 * (1 - math.cos(i / 20.0))) for i in range(120)]
    pts = [(0.5 * t * math.cos(yaw), 0.5 * t * math.sin(yaw)) for t, yaw in yaws]
    length = sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))
    assert doc["trajectory"]["distance_m"] == pytest.approx(length, rel=1e-4)
    # commanded 0.52 m/s vs measured 0.5 m/s; yaw rate commanded 0.01 rad/s above the measured
    assert doc["speed_tracking_rms_mps"] == pytest.approx(0.02, abs=1e-4)
    assert doc["yaw_rate_tracking_rms_radps"] == pytest.approx(0.01, abs=2e-3)
    for name in ("trajectory", "speed", "yaw_rate", "message_intervals"):
        assert (tmp_path / "png" / f"{name}.png").stat().st_size > 10_000, name


def test_tlog_gap_is_counted(tmp_path: Path) -> None:
    tlog = write_tlog(tmp_path / "gap.tlog", seconds=4.0)
    data = tlog.read_bytes()
    gap = write_tlog(tmp_path / "late.tlog", seconds=4.0, t0_us=1_700_000_010_000_000)
    (tmp_path / "both.tlog").write_bytes(data + gap.read_bytes())  # a 6 s silence between
    doc = json.loads(analyze(str(tmp_path / "both.tlog"), "--json").stdout)
    assert doc["message_rates"]["ATTITUDE"]["gaps"] == 1
    assert doc["message_rates"]["ATTITUDE"]["max_interval_s"] == pytest.approx(6.05, abs=0.01)


def test_tlog_written_by_pymavlink_own_logger(tmp_path: Path) -> None:
    port = _free_tcp_port()
    tlog = tmp_path / "gcs.tlog"
    gcs = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=255)
    gcs.setup_logfile(str(tlog))  # pymavlink's own .tlog writer, as MAVProxy uses it
    vehicle = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=1)
    received = 0
    for i in range(60):
        t = i * 0.05
        for msg in autopilot_messages(vehicle.mav, t, i):
            vehicle.mav.send(msg)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            m = gcs.recv_match(blocking=True, timeout=0.05)
            if m is None:
                break
            received += m.get_type() != "BAD_DATA"
    vehicle.close()
    gcs.close()
    gcs.logfile.close()  # pymavlink leaves its log file open on close()
    assert received > 100
    proc = analyze(str(tlog), "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["messages"] == received
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE"} <= set(doc["message_rates"])
    assert "GUIDED" in [m["mode"] for m in doc["modes"]]


def test_can_sil_candump_decoded_and_plotted(tmp_path: Path) -> None:
    run = sim_run(tmp_path, seed=4)
    proc = analyze(str(run["can_log"]), "--json", "--plots", str(tmp_path / "png"))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["format"] == "can" and doc["decode_errors"] == 0 and doc["unknown_ids"] == {}
    msgs = doc["messages"]
    assert len(msgs) >= 3
    busiest = max(msgs.values(), key=lambda m: m["count"])
    assert busiest["rate_hz"] == pytest.approx(100.0, rel=0.05)
    assert all(m["signals"] for m in msgs.values())
    pngs = sorted((tmp_path / "png").glob("can_*.png"))
    assert len(pngs) == len(msgs) and all(p.stat().st_size > 10_000 for p in pngs)
    text = analyze(str(run["can_log"])).stdout
    assert "frames" in text and "Hz" in text


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_can_log_formats_python_can_reads(tmp_path: Path, suffix: str) -> None:
    import can

    run = sim_run(tmp_path, seed=7, extra=("--max-time", "4"))
    other = tmp_path / f"bus{suffix}"
    with can.Logger(str(other)) as out:  # the same frames in Vector's ASCII / binary format
        frames = 0
        for msg in can.LogReader(str(run["can_log"])):
            msg.channel = 0  # BLF numbers its channels; candump names them
            out.on_message_received(msg)
            frames += 1
    ref = json.loads(analyze(str(run["can_log"]), "--json").stdout)
    proc = analyze(str(other), "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["frames"] == frames == ref["frames"] and doc["decode_errors"] == 0
    assert {k: v["count"] for k, v in doc["messages"].items()} == {
        k: v["count"] for k, v in ref["messages"].items()}


def test_mavlink_sil_tlog_and_its_run_log(tmp_path: Path) -> None:
    tlog, log = tmp_path / "sil.tlog", tmp_path / "sil.mcap"
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "sim", "--wire", "mavlink",
                           "--json", "--can-log", str(tlog), "--log", str(log), "--plot", "none"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode in (0, 1), proc.stderr
    sim = json.loads(proc.stdout)
    out = analyze(str(tlog), "--json", "--plots", str(tmp_path / "png"))
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    modes = [m["mode"] for m in doc["modes"]]  # the autopilot's only, not the companion's
    assert "GUIDED" in modes and not any(m.startswith("Mode(") for m in modes)
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE",
            "SET_POSITION_TARGET_LOCAL_NED"} <= set(doc["message_rates"])
    assert doc["speed_tracking_rms_mps"] is not None
    assert (tmp_path / "png" / "speed.png").stat().st_size > 10_000
    run = json.loads(analyze(str(log), "--json").stdout)  # the same run's MCAP log
    for key in ("final_position_error_m", "final_lateral_error_m", "final_heading_error_deg",
                "time_to_dock_s"):
        assert run[key] == pytest.approx(sim[key], abs=1e-6), key
