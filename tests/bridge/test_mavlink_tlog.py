"""Acceptance 3 (our half): pymavlink's mavlogdump.py reads the .tlog the link writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from bridge.byte_pipe import BytePipe
from bridge.links import open_link
from bridge.mavlink_session import SessionConfig
from controller.clock import SimClock
from controller.types import DriveMode, TwistCommand
from tests.bridge.mavlink_fake_rover import FakeRover


def test_mavlogdump_reads_our_tlog(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    pipe = BytePipe()
    clock = SimClock()
    rover = FakeRover(pipe.a)
    link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b, tlog_path=path,
                     session=SessionConfig(heartbeat_timeout_s=5.0))
    for _ in range(150):
        clock.advance(0.02)
        rover.step(clock.now())
        link.read()
        link.write(TwistCommand(DriveMode.DRIVE, 0.2, 0.0))
    link.close()
    packets = link.stats()["tlog_packets"]
    script = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(script), str(path)],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    lines = [ln for ln in out.splitlines() if ln.strip()]
    types = {ln.split(": ", 1)[1].split(" ", 1)[0] for ln in lines}  # "DATE TIME: TYPE {...}"
    assert len(lines) == packets
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "COMMAND_LONG", "COMMAND_ACK",
            "SET_POSITION_TARGET_LOCAL_NED"} <= types
    assert any("type_mask : 1479" in ln for ln in lines)
