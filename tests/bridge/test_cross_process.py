"""Acceptance 3: two processes over python-can-remote on 127.0.0.1, received through CanLink.

A sender process emits 1000 ODOM frames at 100 Hz (10 s) over the remote server's virtual bus;
this process receives them through CanLink (notifier mode, can:remote:ws://...). Zero frames
may be lost; the one-way latency (sender's CLOCK_MONOTONIC in the frame -> the link's receive
stamp, and -> the return of a 100 Hz read loop) is printed as p50/p99.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bridge.links import open_link
from bridge.wire import VEHICLE_TIME_PERIOD_S

N = 1000
RATE_HZ = 100.0


def _pct(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]


def test_cross_process_100hz_zero_loss_and_latency(can_remote_url: str) -> None:
    link = open_link(f"can:remote:{can_remote_url}", clock_now=time.monotonic, mode="notifier")
    sender = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("remote_sender.py")),
         f"can:remote:{can_remote_url}", str(N), str(RATE_HZ)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seqs: list[int] = []
    lat_rx_ms: list[float] = []
    lat_read_ms: list[float] = []
    try:
        deadline = time.monotonic() + N / RATE_HZ + 20.0
        next_read = time.monotonic()
        while len(seqs) < N and time.monotonic() < deadline:
            next_read += 0.01  # a 100 Hz consumer, like the control loop
            m = link.read(until_s=next_read)
            t_read = m.t_s
            for o in m.odometry:
                seqs.append(o.left_ticks + 65536 * o.right_ticks)
                sent = o.t_vehicle_s % VEHICLE_TIME_PERIOD_S
                lat_rx_ms.append(1e3 * ((o.t_s - sent) % VEHICLE_TIME_PERIOD_S))
                lat_read_ms.append(1e3 * ((t_read - sent) % VEHICLE_TIME_PERIOD_S))
            if sender.poll() is not None and not m.odometry and len(seqs) < N:
                # sender done: give in-flight frames a last moment
                tail = link.read(until_s=time.monotonic() + 1.0)
                if not tail.odometry:
                    break
                for o in tail.odometry:
                    seqs.append(o.left_ticks + 65536 * o.right_ticks)
        out, err = sender.communicate(timeout=30)
        assert sender.returncode == 0, err
        report = json.loads(out.strip().splitlines()[-1])
        health = link.health
        counts = link.e2e_counts
    finally:
        if sender.poll() is None:
            sender.kill()
        link.close()
    lost = N - len(set(seqs))
    print(f"\ncross-process over can_remote: sent {report['sent']} "
          f"(send errors {report['send_errors']}), received {len(seqs)}, lost {lost}, "
          f"e2e {counts}")
    print(f"one-way latency send -> link receive stamp: p50 {_pct(lat_rx_ms, 50):.3f} ms, "
          f"p99 {_pct(lat_rx_ms, 99):.3f} ms, max {max(lat_rx_ms):.3f} ms")
    print(f"one-way latency send -> 100 Hz read() return: p50 {_pct(lat_read_ms, 50):.3f} ms, "
          f"p99 {_pct(lat_read_ms, 99):.3f} ms")
    assert report == {"sent": N, "send_errors": 0}
    assert sorted(seqs) == list(range(N))  # zero lost, no duplicates delivered
    assert counts["ok"] == N and health.rx_rejected == 0 and health.up
    assert all(0.0 <= x < 1000.0 for x in lat_rx_ms)
