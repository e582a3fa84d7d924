"""Acceptance 2 of issue 9: `dockpilot emulate` (MAVLink) and `dockpilot run` in two processes
over loopback TCP dock the vehicle: GUIDED confirmed from the HEARTBEAT, armed, docked,
disarmed on exit; and again with the dock detections on --dock-link through a third process."""

from __future__ import annotations

import hashlib
import json
import re
import socket
import subprocess
import sys

CLI = [sys.executable, "-m", "tools.cli"]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _emulator(*extra: str) -> tuple[subprocess.Popen[str], int]:
    emu = subprocess.Popen([*CLI, "emulate", "--link", "mavlink:tcpin:127.0.0.1:0",
                            "--duration", "150", *extra],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = emu.stdout.readline()
    m = re.search(r"link mavlink:tcpin:127\.0\.0\.1:(\d+)", first)
    assert m, first
    return emu, int(m.group(1))


def _stop(p: subprocess.Popen[str]) -> str:
    p.terminate()
    try:
        out, _ = p.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate()
    return out or ""


def _dock_run(port: int, *extra: str) -> tuple[dict, str]:
    r = subprocess.run([*CLI, "run", "--link", f"mavlink:tcp:127.0.0.1:{port}", "--realtime",
                        "--json", "--max-time", "100", *extra],
                       capture_output=True, text=True, timeout=160)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr


def _check(out: dict, err: str) -> None:
    link = out["link"]
    print(f"\ndocked {out['docked']} in {out['time_to_dock_s']:.1f} s; link state "
          f"{link['state']}, mode {link['mode']}, armed {link['armed']}; rx {link['rx']}")
    assert out["docked"]
    assert "GUIDED confirmed by HEARTBEAT, armed" in err
    assert link["state"] == "STOPPED" and link["mode"] == 4 and link["armed"] is False


def test_emulate_and_run_dock_over_tcp() -> None:
    emu, port = _emulator()
    try:
        out, err = _dock_run(port)
    finally:
        log = _stop(emu)
    _check(out, err)
    assert "armed=0" in log.strip().splitlines()[-1]


def test_dock_detections_on_a_dock_link_from_a_third_process() -> None:
    p_emu, p_run = _free_udp_port(), _free_udp_port()
    relay = subprocess.Popen([sys.executable, "-m", "tests.tools.mavlink_relay",
                              f"mavlink:udpin:127.0.0.1:{p_emu}",
                              f"mavlink:udpout:127.0.0.1:{p_run}", "--seconds", "150"],
                             stdout=subprocess.PIPE, text=True)
    assert relay.stdout.readline().strip() == "relaying"
    emu, port = _emulator("--dock-link", f"mavlink:udpout:127.0.0.1:{p_emu}")
    try:
        out, err = _dock_run(port, "--dock-link", f"mavlink:udpin:127.0.0.1:{p_run}")
    finally:
        _stop(emu)
        _stop(relay)
    _check(out, err)
    assert out["link"]["dock_rx"]["ok"] > 0


def test_signed_emulate_and_run(tmp_path) -> None:
    """Both processes sign with sha256(passphrase); the run's timestamp is persisted."""
    key = tmp_path / "mavlink.key"
    key.write_bytes(hashlib.sha256(b"dock-secret").digest())  # the key of the passphrase
    emu, port = _emulator("--signing-passphrase", "dock-secret")
    try:
        out, err = _dock_run(port, "--signing-key-file", str(key))
    finally:
        _stop(emu)
    _check(out, err)
    signing = out["link"]["signing"]
    assert signing["ok"] > 100 and signing["unsigned"] == 0 and signing["bad_signature"] == 0
    assert int((tmp_path / "mavlink.key.timestamp").read_text()) > 0


def _interrupted_run(*extra: str) -> str:
    """Start a run, SIGINT it once GUIDED is confirmed; the emulator's last status line."""
    import signal
    import time

    emu, port = _emulator()
    try:
        run = subprocess.Popen([*CLI, "run", "--link", f"mavlink:tcp:127.0.0.1:{port}",
                                "--json", *extra], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        for line in run.stderr:
            if "GUIDED confirmed" in line:
                break
        time.sleep(1.0)
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=30)
        assert run.returncode == 1, out + err
        assert "interrupted by SIGINT" in json.loads(out.strip().splitlines()[-1])["reason"]
        time.sleep(2.5)  # two more status lines from the emulator
    finally:
        log = _stop(emu)
    return [ln for ln in log.splitlines() if ln.startswith("t=")][-1]


def test_interrupted_run_leaves_the_vehicle_in_hold_disarmed() -> None:
    last = _interrupted_run()
    print("\n" + last)
    assert "mode=HOLD" in last and "armed=0" in last


def test_stay_armed_leaves_it_armed_in_hold() -> None:
    last = _interrupted_run("--stay-armed")
    print("\n" + last)
    assert "mode=HOLD" in last and "armed=1" in last
