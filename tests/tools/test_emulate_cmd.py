"""Acceptance 6: `dockpilot emulate` as its own process on a python-can-remote virtual bus.

The python-can-remote server on 127.0.0.1 is the shared `can_remote_url` fixture
(tests/conftest.py).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import can
import pytest

from bridge.e2e import E2EStatus
from bridge.wire import Wire
from tools.cli import main

ROOT = Path(__file__).resolve().parents[2]


class _Emulator:
    """`python -m tools.cli emulate ...` with its stdout collected by a thread."""

    def __init__(self, url: str, *extra: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "emulate", "--link", f"can:remote:{url}",
             "--seed", "1", *extra],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, prefix: str, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(line.startswith(prefix) for line in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"no line starting {prefix!r}; output: {self.lines}")

    def stop(self, signum: int) -> int:
        self.proc.send_signal(signum)
        try:
            rc = self.proc.wait(timeout=15)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        self._reader.join(timeout=5)
        return rc


def test_emulate_process_serves_frames_and_stops_cleanly_on_sigint_and_sigterm(
    can_remote_url: str,
) -> None:
    """Frames for 3 s through a plain python-can remote client; exit 0 on SIGINT and SIGTERM."""
    wire = Wire()
    emu = _Emulator(can_remote_url)
    client = can.Bus(interface="remote", channel=can_remote_url)
    try:
        emu.wait_for("dockpilot emulate:")
        rx = wire.receiver("VEH")
        sender = wire.sender()
        counts: Counter[str] = Counter()
        statuses: Counter[E2EStatus] = Counter()
        first_ticks = last_ticks = None
        t_end = time.monotonic() + 3.0
        next_cmd = time.monotonic()
        while time.monotonic() < t_end:
            if time.monotonic() >= next_cmd:  # drive the wheels at 100 Hz
                arb_id, data = sender.encode("DD_CMD",
                                             {"Mode": 1, "LeftSpeed": 0.2, "RightSpeed": 0.2})
                client.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))
                next_cmd += 0.01
            msg = client.recv(timeout=0.002)
            if msg is None:
                continue
            res = rx.receive(msg.arbitration_id, bytes(msg.data))
            statuses[res.status] += 1
            if res.name:
                counts[res.name] += 1
            if res.name == "ODOM" and res.signals is not None:
                first_ticks = first_ticks if first_ticks is not None else res.signals["LeftTicks"]
                last_ticks = res.signals["LeftTicks"]
        rc = emu.stop(signal.SIGINT)
    finally:
        client.shutdown()
        if emu.proc.poll() is None:
            emu.proc.kill()
    print(f"\n3 s of frames: {dict(counts)}; E2E {dict(statuses)}; exit {rc}")
    assert rc == 0, emu.lines
    assert counts["ODOM"] >= 240 and counts["IMU"] >= 240  # 100 Hz (startup/websocket slack)
    assert counts["VEH_STATUS"] >= 24 and counts["DOCK_POSE"] >= 36
    assert statuses[E2EStatus.CRC_ERROR] == 0
    assert first_ticks is not None and last_ticks != first_ticks  # the commands drove it
    status_lines = [line for line in emu.lines if line.startswith("t=")]
    assert len(status_lines) >= 2
    assert "cmd_ok=0 " not in status_lines[-1]

    emu2 = _Emulator(can_remote_url, "--vehicle", "ackermann")
    try:
        emu2.wait_for("t=")
        rc2 = emu2.stop(signal.SIGTERM)
    finally:
        if emu2.proc.poll() is None:
            emu2.proc.kill()
    assert rc2 == 0, emu2.lines
    assert any("stopped at" in line for line in emu2.lines)


def test_emulate_configuration_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             ) -> None:
    """A bad scenario, fault SPEC or link is a clear error with exit code 2."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\ntrack_width_m = 50.0\n")
    assert main(["emulate", "--scenario", str(bad), "--link", "can:virtual:x"]) == 2
    assert "vehicle.track_width_m = 50.0 is out of range" in capsys.readouterr().err
    assert main(["emulate", "--faults", "loss=2", "--link", "can:virtual:x"]) == 2
    assert "faults.loss = 2.0 is out of range" in capsys.readouterr().err
    assert main(["emulate", "--link", "can:nosuchbus:x"]) == 2
    assert "nosuchbus" in capsys.readouterr().err
    assert main(["emulate", "--rate", "5000", "--link", "can:virtual:x"]) == 2
    assert "rate = 5000.0 Hz" in capsys.readouterr().err


def test_emulate_runs_for_a_duration_in_process_and_prints_schema(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--duration ends a run by itself (exit 0) with status lines; --print-schema lists keys."""
    assert main(["emulate", "--link", "can:virtual:emulate-test", "--duration", "1.0",
                 "--rate", "200"]) == 0
    out = capsys.readouterr().out
    assert "t=    1.0s state=OK" in out
    assert main(["emulate", "--print-schema"]) == 0
    out = capsys.readouterr().out
    assert "vehicle.track_width_m" in out and "faults.busoff" in out
