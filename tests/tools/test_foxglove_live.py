"""Live view: a plain WebSocket client speaking Foxglove's protocol watches
`dockpilot sim --realtime --foxglove` on 127.0.0.1 while the run goes on."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import websockets

from tools.cli import main

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""The SDK server speaks foxglove.sdk.v1 (the successor of foxglove.websocket.v1)."""
MESSAGE_DATA = 0x01  # binary opcode of a message on a subscribed channel


async def _watch(port: int, proc: subprocess.Popen[str]) -> tuple[dict, dict, list[float]]:
    """Subscribe to every advertised channel; count messages per topic until 2 s of /tick."""
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    tick_times: list[float] = []
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        subs: dict[int, str] = {}
        while len(tick_times) < 200:
            assert proc.poll() is None, "the run ended before the viewer saw 2 s of it"
            frame = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(frame, str):
                doc = json.loads(frame)
                if doc["op"] == "advertise":
                    new = [c for c in doc["channels"] if c["id"] not in topics]
                    for c in new:
                        topics[c["id"]] = c["topic"]
                        subs[len(subs) + 1] = c["topic"]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": sid, "channelId": cid} for sid, cid in
                        zip(range(len(subs) - len(new) + 1, len(subs) + 1),
                            [c["id"] for c in new], strict=True)]}))
            elif frame[0] == MESSAGE_DATA:
                sub_id, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                topic = subs[sub_id]
                counts[topic] = counts.get(topic, 0) + 1
                if topic == "/tick":
                    record = json.loads(frame[13:])
                    assert abs(record["t_s"] * 1e9 - log_time_ns) <= 1
                    tick_times.append(record["t_s"])
    return topics, counts, tick_times


def test_live_view_of_a_realtime_sim(tmp_path: Path) -> None:
    log = tmp_path / "live.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "sim", "--realtime",
                             "--foxglove", "0", "--log", str(log), "--plot", "none", "--json",
                             "--max-time", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", line).group(1))
        topics, counts, ticks = asyncio.run(_watch(port, proc))
        assert proc.poll() is None  # still running: the view is live
    finally:
        proc.terminate()
        proc.communicate(timeout=60)
    assert {"/config", "/tick", "/event", "/tf", "/pose/estimate", "/pose/truth"} <= set(
        topics.values())
    assert counts["/tick"] >= 200 and counts["/tf"] >= counts["/tick"]
    assert all(b > a for a, b in zip(ticks, ticks[1:], strict=False))
    assert log.stat().st_size > 0  # the same channels went to the file


def test_foxglove_needs_realtime_and_a_valid_port(capsys) -> None:
    assert main(["sim", "--foxglove", "0", "--log", "none", "--plot", "none"]) == 2
    err = capsys.readouterr().err
    assert "--foxglove" in err and "--realtime" in err and len(err.strip().splitlines()) == 1
