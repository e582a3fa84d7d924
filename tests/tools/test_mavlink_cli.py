"""`dockpilot sim --wire mavlink` and `dockpilot sweep --wire mavlink` from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

CLI = [sys.executable, "-m", "tools.cli"]


def test_sim_wire_mavlink_docks_and_writes_a_tlog(tmp_path: Path) -> None:
    tlog = tmp_path / "sim.tlog"
    r = subprocess.run([*CLI, "sim", "--wire", "mavlink", "--json", "--log", "none", "--plot",
                        "none", "--can-log", str(tlog)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    print(f"\nsim --wire mavlink: lateral {out['final_lateral_error_m'] * 1e3:.2f} mm, heading "
          f"{out['final_heading_error_deg']:.3f} deg, tlog {tlog.stat().st_size} bytes")
    assert out["docked"] and out["final_lateral_error_m"] <= 0.005
    assert tlog.stat().st_size > 10_000


def test_sweep_wire_mavlink(tmp_path: Path) -> None:
    r = subprocess.run([*CLI, "sweep", "--wire", "mavlink", "--runs", "2", "--seed", "3",
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stdout + r.stderr
    out = json.loads(r.stdout)
    print(f"\nsweep --wire mavlink --runs 2: {out['docked']}/{out['runs']} docked")
    assert out["runs"] == 2 and out["docked"] == 2


def test_wire_choice_is_checked() -> None:
    r = subprocess.run([*CLI, "sim", "--wire", "serial"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "--wire" in r.stderr and "Traceback" not in r.stderr
