"""Shared fixtures: a python-can-remote server on 127.0.0.1 with a virtual bus."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

# CI runs the property tests on a fixed, reproducible set of examples (a red CI must mean a
# real regression, not a new random draw); local runs keep exploring with random examples.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def can_remote_url(tmp_path: Path) -> Iterator[str]:
    """Start `python -m can_remote -i virtual -c dock0 -H 127.0.0.1 -p PORT`; yield its ws URL."""
    port = free_port()
    log = (tmp_path / "can_remote.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "can_remote", "-i", "virtual", "-c", "dock0",
         "-H", "127.0.0.1", "-p", str(port)],
        stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 15.0
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"can_remote exited with {proc.returncode}: "
                                   f"{(tmp_path / 'can_remote.log').read_text()[-2000:]}")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError("can_remote server did not start within 15 s") from None
                time.sleep(0.05)
        yield f"ws://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
