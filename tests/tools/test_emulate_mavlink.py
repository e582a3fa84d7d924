"""`dockpilot emulate --link mavlink:...` as its own process; MAVProxy interoperability.

The emulator listens on tcpin 127.0.0.1 port 0 (a free port, printed in its banner); MAVProxy
(PyPI MAVProxy, the dev extra) connects as a ground station, sees a rover, switches it to
GUIDED and arms it with its own `mode GUIDED` / `arm throttle` commands; the emulator's
per-second status line shows the result.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.mavlink_transport import TcpTransport
from tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


class _Proc:
    """A subprocess whose stdout lines are collected by a thread."""

    def __init__(self, args: list[str], cwd: Path, env: dict[str, str] | None = None,
                 stdin: bool = False) -> None:
        self.proc = subprocess.Popen(args, cwd=cwd, env=env, text=True,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout_s: float = 30.0) -> re.Match[str]:
        """The first output line matching the regex (AssertionError after timeout_s)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = rx.search(line)
                if m:
                    return m
            if self.proc.poll() is not None and not any(rx.search(x) for x in self.lines):
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r}; output: {self.lines[-30:]}")

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stop(self, signum: int = signal.SIGINT, timeout_s: float = 15.0) -> int | None:
        """Send signum; the exit code, or None if it had to be killed after timeout_s."""
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signum)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            return None


def _emulator(tmp_path: Path, *extra: str) -> tuple[_Proc, int]:
    emu = _Proc([sys.executable, "-m", "tools.cli", "emulate", "--link",
                 "mavlink:tcpin:127.0.0.1:0", "--seed", "1", *extra], cwd=ROOT)
    m = emu.wait_for(r"link mavlink:tcpin:127\.0\.0\.1:(\d+)")
    return emu, int(m.group(1))


def test_mavproxy_switches_the_emulated_rover_to_guided_and_arms_it(tmp_path: Path) -> None:
    emu, port = _emulator(tmp_path)
    env = dict(os.environ, HOME=str(tmp_path))
    mp = _Proc([str(MAVPROXY), "--master", f"tcp:127.0.0.1:{port}", "--no-state"],
               cwd=tmp_path, env=env, stdin=True)
    try:
        mp.wait_for(r"Detected vehicle 1:1")  # MAVProxy saw our autopilot's heartbeat
        mp.wait_for(r"Mode HOLD")  # ...and decoded the Rover mode number
        emu.wait_for(r"t=\s*[1-9]")  # the position estimate is there after 1 s
        mp.send("mode GUIDED")
        emu.wait_for(r"mode=GUIDED\s+armed=0")
        mp.send("arm throttle")
        emu.wait_for(r"mode=GUIDED\s+armed=1")
        mp.wait_for(r"GUIDED")
    finally:
        mp.stop(signal.SIGTERM, timeout_s=3.0)  # MAVProxy's threads may outlive SIGTERM
        rc = emu.stop(signal.SIGINT)
    assert rc == 0
    assert emu.lines[-1].startswith("dockpilot emulate: stopped at")


def _messages(read, until_s: float, want) -> list:
    """Parse what read() returns until want(messages) or until_s of wall time pass."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    got: list = []
    deadline = time.monotonic() + until_s
    while not want(got) and time.monotonic() < deadline:
        got += parser.parse_buffer(read()) or []
        time.sleep(0.05)
    return got


def test_signed_rover_on_tcp_and_its_camera_on_the_dock_link(tmp_path: Path) -> None:
    scenario = tmp_path / "in_view.toml"
    scenario.write_text("[start]\nx_m = -1.5\ny_m = 0.1\nyaw_deg = 3.0\n")
    cam = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cam.bind(("127.0.0.1", 0))
    cam.setblocking(False)

    def cam_read() -> bytes:
        try:
            return cam.recv(65536)
        except BlockingIOError:
            return b""

    emu, port = _emulator(tmp_path, "--signing-passphrase", "dock", "--scenario", str(scenario),
                          "--dock-link", f"mavlink:udpout:127.0.0.1:{cam.getsockname()[1]}")
    try:
        link = TcpTransport("127.0.0.1", port)
        main_msgs = _messages(link.read, 20.0, lambda ms: any(
            m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 for m in ms))
        cam_msgs = _messages(cam_read, 20.0, lambda ms: any(
            m.get_type() == "LANDING_TARGET" for m in ms))
        link.close()
    finally:
        rc = emu.stop(signal.SIGTERM)
        cam.close()
    heartbeat = [m for m in main_msgs if m.get_type() == "HEARTBEAT"][0]
    assert heartbeat.type == mavlink.MAV_TYPE_GROUND_ROVER
    assert heartbeat._msgbuf[2] & 1  # signed (MAVLink 2 incompat flag)
    assert not [m for m in main_msgs if m.get_type() == "LANDING_TARGET"]
    target = [m for m in cam_msgs if m.get_type() == "LANDING_TARGET"][0]
    assert target.get_srcComponent() == mavlink.MAV_COMP_ID_CAMERA and target._msgbuf[2] & 1
    assert target.x == pytest.approx(2.0, abs=0.05) and target.y == pytest.approx(0.2, abs=0.05)
    assert rc == 0
    assert any("signing on" in line for line in emu.lines)


@pytest.mark.parametrize("argv, needle", [
    (["--link", "mavlink:tcpx:127.0.0.1:1"], "unknown MAVLink transport 'tcpx'"),
    (["--link", "mavlink:tcpin:127.0.0.1:1", "--signing-key-file", "/nonexistent/key"],
     "--signing-key-file='/nonexistent/key': cannot read it"),
    (["--link", "mavlink:pipe"], "'pipe' is for in-process lockstep runs only"),
    (["--link", "mavlink:tcpin:127.0.0.1:0", "--vehicle", "ackermann"],
     "vehicle.type = 'ackermann'"),
    (["--link", "can:virtual:x", "--dock-link", "mavlink:udpout:127.0.0.1:1"],
     "need a mavlink: --link"),
])
def test_bad_mavlink_options_exit_2_with_one_line(argv: list[str], needle: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["emulate", *argv, "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
