"""The main job's commands: `dockpilot sim`, `dockpilot sweep`, and `dockpilot run` against
`dockpilot emulate` in a second process over python-can-remote on loopback."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

from tools.cli import main
from tools.mcap_log import read_log


def test_sim_json_log_and_plot(tmp_path: Path, capsys) -> None:
    log, png = tmp_path / "run.mcap", tmp_path / "run.png"
    rc = main(["sim", "--json", "--log", str(log), "--plot", str(png)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["docked"] is True
    for key in ("docked", "final_position_error_m", "final_lateral_error_m",
                "final_heading_error_deg", "time_to_dock_s", "direction_changes", "sim_time_s",
                "wall_time_s", "retries", "lateness_p99_us", "tick_compute_p99_us"):
        assert key in out, key
    print(f"\nsim: {out['sim_time_s']:.1f} s simulated in {out['wall_time_s']:.2f} s "
          f"({out['speedup']:.0f}x real time)")
    assert png.stat().st_size > 20_000  # a real picture, not an empty canvas
    topics = read_log(log)
    ticks = topics["/tick"]
    assert len(ticks) == round(out["sim_time_s"] * 100) + 1
    assert ticks[-1]["phase"] == "DOCKED"
    assert {"est", "truth", "cmd", "phase", "t_s"} <= set(ticks[0])
    assert any("DOCKED" in e["event"] for e in topics["/event"])
    assert topics["/config"][0]["seed"] == 1


def test_sim_readable_summary_and_bad_scenario(tmp_path: Path, capsys) -> None:
    rc = main(["sim", "--log", "none", "--plot", "none", "--max-time", "5"])
    text = capsys.readouterr().out
    assert rc == 1 and "NOT DOCKED" in text and "loop:" in text
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\ntrack_width_m = -1.0\n")
    rc = main(["sim", "--scenario", str(bad), "--log", "none", "--plot", "none"])
    err = capsys.readouterr().err  # user-input errors go to stderr (issue 11)
    assert rc == 2 and "track_width_m" in err and "-1" in err


def test_sim_realtime_streams_the_log_from_the_tick(tmp_path: Path, capsys) -> None:
    log, png = tmp_path / "rt.mcap", tmp_path / "rt.png"
    rc = main(["sim", "--realtime", "--max-time", "1.0", "--json", "--log", str(log),
               "--plot", str(png)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1 and out["docked"] is False  # 1 s is not enough to dock: a clean "no"
    ticks = read_log(log)["/tick"]
    # one record per tick that ran (a loaded machine may skip late deadlines, never burst)
    assert 10 <= len(ticks) <= 101 and ticks[-1]["phase"] == "NAVIGATE"
    assert all(b["t_s"] > a["t_s"] for a, b in zip(ticks, ticks[1:], strict=False))
    assert png.stat().st_size > 20_000


def test_sweep_json(capsys) -> None:
    rc = main(["sweep", "--runs", "2", "--seed", "3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert out["runs"] == 2 and out["docked"] == 2 and out["success_rate"] == 1.0
    for key in ("position_error_p95_m", "lateral_error_p95_m", "heading_error_p95_deg",
                "time_to_dock_p95_s", "max_direction_changes"):
        assert out[key] is not None


def test_run_docks_the_emulator_in_another_process(can_remote_url: str, tmp_path: Path) -> None:
    emu_log = (tmp_path / "emulate.log").open("w")
    emu = subprocess.Popen([sys.executable, "-m", "tools.cli", "emulate", "--link",
                            f"can:remote:{can_remote_url}"], stdout=emu_log,
                           stderr=subprocess.STDOUT)
    try:
        run = subprocess.run(
            [sys.executable, "-m", "tools.cli", "run", "--link", f"can:remote:{can_remote_url}",
             "--realtime", "--json", "--max-time", "55"],
            capture_output=True, text=True, timeout=90)
    finally:
        emu.send_signal(signal.SIGINT)
        emu_rc = emu.wait(timeout=10)
        emu_log.close()
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    print(f"\nrun over can_remote: docked in {out['time_to_dock_s']:.1f} s, lateness p99 "
          f"{out['lateness_p99_us']:.0f} us, tick compute p99 {out['tick_compute_p99_us']:.0f} us,"
          f" {out['realtime']}")
    assert out["docked"] is True and out["time_to_dock_s"] < 60.0
    assert out["est_final_lateral_error_m"] < 0.005
    assert emu_rc == 0
