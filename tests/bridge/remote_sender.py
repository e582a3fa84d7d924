"""Subprocess for the cross-process test: send N ODOM frames at RATE Hz over a can: link.

VehicleTime carries the send time on CLOCK_MONOTONIC (shared by all processes of the machine,
0.1 ms LSB) and LeftTicks/RightTicks the frame's sequence number, so the receiver can measure
one-way latency and count losses. Prints one JSON line {"sent": n, "send_errors": n}.
Usage: python remote_sender.py LINK N RATE_HZ
"""

from __future__ import annotations

import json
import sys
import time

import can

from bridge.bus import open_bus
from bridge.wire import Wire, wrap_vehicle_time_s


def main(argv: list[str]) -> int:
    """Send the frames with absolute deadlines; return the exit code."""
    link, n, rate_hz = argv[0], int(argv[1]), float(argv[2])
    bus = open_bus(link)
    sender = Wire().sender()
    errors = 0
    period = 1.0 / rate_hz
    t0 = time.monotonic() + 0.05
    for i in range(n):
        deadline = t0 + i * period
        while (rest := deadline - time.monotonic()) > 0:
            time.sleep(rest)
        t = time.monotonic()
        arb_id, data = sender.encode("ODOM", {"VehicleTime": wrap_vehicle_time_s(t),
                                              "LeftTicks": i % 65536, "RightTicks": i // 65536})
        try:
            bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False),
                     timeout=0.01)
        except can.CanError:
            errors += 1
    time.sleep(0.2)  # let the websocket drain before closing
    bus.shutdown()
    print(json.dumps({"sent": n, "send_errors": errors}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
