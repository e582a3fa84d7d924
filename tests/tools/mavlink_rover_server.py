"""A stand-alone fake rover on a TCP port (tests of `dockpilot run` refusals, run as a process).

    python -m tests.tools.mavlink_rover_server [--refuse-mode RESULT] [--refuse-arm RESULT]

Prints "port N" once listening on 127.0.0.1 (a free port), then serves for at most 60 s.
"""

from __future__ import annotations

import argparse
import time

from bridge.mavlink_transport import TcpInTransport
from tests.bridge.mavlink_fake_rover import FakeRover


def main() -> None:
    """Serve one fake rover in real time."""
    p = argparse.ArgumentParser()
    p.add_argument("--refuse-mode", type=int, default=None)
    p.add_argument("--refuse-arm", type=int, default=None)
    args = p.parse_args()
    transport = TcpInTransport("127.0.0.1", 0)
    print(f"port {transport.port}", flush=True)
    rover = FakeRover(transport, refuse_mode=args.refuse_mode, refuse_arm=args.refuse_arm)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60.0:
        rover.step(time.monotonic() - t0)
        time.sleep(0.01)
    transport.close()


if __name__ == "__main__":
    main()
