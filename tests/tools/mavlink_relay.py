"""A byte relay between two MAVLink links, run as its own process (a detector node's stand-in).

    python -m tests.tools.mavlink_relay FROM_LINK TO_LINK [--seconds S]

Forwards whatever arrives on either link to the other (no parsing), for at most S seconds.
"""

from __future__ import annotations

import argparse
import time

from bridge.mavlink_transport import open_transport, parse_mavlink_link


def main() -> None:
    """Relay until the time is up."""
    p = argparse.ArgumentParser()
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--seconds", type=float, default=120.0)
    args = p.parse_args()
    a = open_transport(parse_mavlink_link(args.src))
    b = open_transport(parse_mavlink_link(args.dst))
    print("relaying", flush=True)
    t_end = time.monotonic() + args.seconds
    while time.monotonic() < t_end:
        data = a.read()
        if data:
            b.write(data)
        back = b.read()
        if back:
            a.write(back)
        time.sleep(0.002)
    a.close()
    b.close()


if __name__ == "__main__":
    main()
