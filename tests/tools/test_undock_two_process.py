"""`dockpilot emulate --start docked` and `dockpilot run --undock` in two processes, on both
wires: CAN over python-can-remote on 127.0.0.1 and MAVLink over loopback TCP. The run adopts
the docked vehicle, backs it out and exits 0; the emulator's own status line (ground truth)
then shows it standing at the staging pose. A vehicle that is not on the dock: exit 1, reason."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "tools.cli"]
STAGING = (-0.7, 0.0, 0.0)
"""The default staging pose (x [m], y [m], yaw [deg]) in the dock frame."""
_POSE = re.compile(r"x=\s*([-+.\d]+) y=\s*([-+.\d]+) yaw=\s*([-+.\d]+)deg")


class Emulator:
    """`dockpilot emulate ...` as its own process, its output lines collected by a thread."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([*CLI, "emulate", "--duration", "120", *args], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout_s: float = 30.0) -> re.Match[str]:
        """The first output line matching pattern (AssertionError after timeout_s)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r}: {self.lines}")

    def stop(self) -> int:
        """SIGINT, wait, the exit code (killed if it does not stop)."""
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=15)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self._reader.join(timeout=5)

    def final_pose(self) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [deg]) of the last status line (the emulator's ground truth)."""
        poses = [m for m in map(_POSE.search, self.lines) if m]
        assert poses, self.lines
        return tuple(float(v) for v in poses[-1].groups())  # type: ignore[return-value]


def _run_undock(link: str, *extra: str) -> tuple[int, dict, str]:
    r = subprocess.run([*CLI, "run", "--undock", "--link", link, "--realtime", "--json",
                        "--max-time", "60", *extra], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    return r.returncode, json.loads(r.stdout.strip().splitlines()[-1]), r.stderr


def _undock_and_check(emu: Emulator, link: str, wire: str) -> None:
    try:
        code, out, err = _run_undock(link)
        time.sleep(1.5)  # one more status line of the vehicle standing where it stopped
    finally:
        rc = emu.stop()
    x, y, yaw = emu.final_pose()
    err_m = math.hypot(x - STAGING[0], y - STAGING[1])
    print(f"\n{wire}: run --undock exit {code}, adopted at {out['t_adopted_s']:.2f} s; final "
          f"pose (emulator truth) x={x:+.3f} m y={y:+.3f} m yaw={yaw:+.1f} deg: {err_m * 1e3:.0f} "
          f"mm, {abs(yaw):.1f} deg from staging")
    assert code == 0, (out, err)
    assert out["undocked"] and out["adopted"] and out["reason"] == "" and not out["safe_stops"]
    assert "IDLE->DOCKED: adopted" in err and "UNDOCK->IDLE: undocked: staging reached" in err
    # staging tolerance 2 cm / 2 deg, the status line's resolution 1 mm / 0.1 deg
    assert err_m <= 0.022 and abs(yaw) <= 2.2
    assert rc == 0


def test_undock_over_can_remote_in_two_processes(can_remote_url: str) -> None:
    link = f"can:remote:{can_remote_url}"
    emu = Emulator("--link", link, "--start", "docked")
    emu.wait_for(r"docked=1")
    _undock_and_check(emu, link, "CAN")
    assert "docked=1" in next(line for line in emu.lines if line.startswith("t="))


def test_undock_over_mavlink_tcp_in_two_processes() -> None:
    emu = Emulator("--link", "mavlink:tcpin:127.0.0.1:0", "--start", "docked")
    port = emu.wait_for(r"link mavlink:tcpin:127\.0\.0\.1:(\d+)").group(1)
    _undock_and_check(emu, f"mavlink:tcp:127.0.0.1:{port}", "MAVLink")
    first = next(line for line in emu.lines if line.startswith("t="))
    assert "docked=1 charging=1" in first
    assert "armed=0" in emu.lines[-1]  # disarmed on the way out


def test_undock_refused_over_mavlink_when_not_on_the_dock() -> None:
    emu = Emulator("--link", "mavlink:tcpin:127.0.0.1:0")
    port = emu.wait_for(r"link mavlink:tcpin:127\.0\.0\.1:(\d+)").group(1)
    try:
        code, out, err = _run_undock(f"mavlink:tcp:127.0.0.1:{port}", "--wait-s", "4")
    finally:
        emu.stop()
    print(f"\nMAVLink, vehicle 4 m from the dock: exit {code}, {out['reason']}")
    assert code == 1 and not out["undocked"] and not out["adopted"]
    assert out["reason"] == ("refused after 4 s: undock refused: not docked (phase IDLE); "
                             "adopt refused: the vehicle reports no dock contact (nor charging)")
    assert "IDLE->DOCKED" not in err
