"""Acceptance 7 of issue 9: bad input to `dockpilot run --link mavlink:...` is one clear line,
exit code 2 (1 for a vehicle refusing GUIDED or arming at run time), never a traceback."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav


def _run(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tools.cli", "run", *args],
                          capture_output=True, text=True, timeout=timeout)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line_error(r: subprocess.CompletedProcess[str], code: int, *words: str) -> str:
    err = r.stderr.strip()
    assert r.returncode == code, r.stdout + r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    last = err.splitlines()[-1]
    for w in words:
        assert w in last, last
    return last


@pytest.mark.parametrize("link,words", [
    ("mavlink:serialx:127.0.0.1:5760", ("serialx", "expected tcp, tcpin, udpin, udpout")),
    ("mavlink:tcp:127.0.0.1", ("tcp:HOST:PORT",)),
    ("mavlink:tcp:127.0.0.1:5760?baud=fast", ("baud", "expected an integer")),
])
def test_wrong_link_string(link: str, words: tuple[str, ...]) -> None:
    r = _run("--link", link)
    print(_one_line_error(r, 2, link, *words))
    assert len(r.stderr.strip().splitlines()) == 1


def test_unreachable_port() -> None:
    port = _free_port()
    r = _run("--link", f"mavlink:tcp:127.0.0.1:{port}")
    print(_one_line_error(r, 2, f"127.0.0.1:{port}", "refused"))


def test_missing_signing_key_file(tmp_path) -> None:
    missing = tmp_path / "nokey.bin"
    r = _run("--link", "mavlink:udpin:127.0.0.1:0", "--signing-key-file", str(missing))
    print(_one_line_error(r, 2, "--signing-key-file", "nokey.bin", "cannot read"))


def test_no_heartbeat() -> None:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        port = server.getsockname()[1]
        r = _run("--link", f"mavlink:tcp:127.0.0.1:{port}", "--heartbeat-timeout", "1")
    print(_one_line_error(r, 2, "no HEARTBEAT", f"127.0.0.1:{port}"))


@pytest.mark.parametrize("flag,result,words", [
    ("--refuse-mode", mav.MAV_RESULT_DENIED, ("refused GUIDED", "MAV_RESULT_DENIED")),
    ("--refuse-arm", mav.MAV_RESULT_FAILED, ("refused arming", "MAV_RESULT_FAILED")),
])
def test_vehicle_refusal_is_exit_1_with_the_mav_result(flag, result, words) -> None:
    server = subprocess.Popen([sys.executable, "-m", "tests.tools.mavlink_rover_server", flag,
                               str(result)], stdout=subprocess.PIPE, text=True)
    try:
        port = int(server.stdout.readline().split()[1])
        r = _run("--link", f"mavlink:tcp:127.0.0.1:{port}", "--json", "--max-time", "20")
    finally:
        server.kill()
        server.wait()
    print(_one_line_error(r, 1, *words))
