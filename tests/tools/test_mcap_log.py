"""MCAP log: round trip from a producer thread, non-blocking put with counted drops, schemas."""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from controller.types import Phase, Pose2D
from tools import mcap_log
from tools.mcap_log import McapLogWriter, infer_schema, read_log, read_schemas, to_jsonable

CONFIG = {"vehicle": "diffdrive", "rate_hz": 100.0, "seed": 1, "nested": {"a": [1, 2, 3]}}


def tick_record(i: int) -> dict:
    """A /tick-like record with every kind of value the loop logs."""
    return {
        "t_s": i * 0.01,
        "phase": Phase.FINAL_APPROACH if i % 2 else Phase.NAVIGATE,
        "estimate": Pose2D(-1.0 + i * 1e-4, 0.001 * (i % 7), 0.01),
        "truth": {"x_m": np.float64(-1.0), "y_m": 0.5, "yaw_rad": np.float32(0.25)},
        "command": [0.1 * (i % 5), -0.1],
        "stale": ("imu",) if i % 100 == 0 else (),
        "lateness_us": float(i % 13),
        "count": np.int64(i),
        "ok": bool(i % 3),
        "age_s": math.inf if i % 50 == 0 else 0.01,
    }


def test_round_trip_from_a_thread(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    log = McapLogWriter(path, CONFIG)
    n = 4000
    accepted: list[bool] = []

    def producer() -> None:
        for i in range(n):
            accepted.append(log.put("/tick", tick_record(i)))
            if i % 500 == 0:
                accepted.append(log.put("/event", {"t_s": i * 0.01, "event": f"e{i}"}))

    th = threading.Thread(target=producer)
    th.start()
    th.join()
    stats = log.close()
    assert all(accepted) and stats == {"written": n + 8 + 1, "dropped": 0, "errors": 0}
    data = read_log(path)
    assert data["/config"] == [to_jsonable(CONFIG)] and data["/config"][0] == CONFIG
    assert len(data["/tick"]) == n
    assert data["/tick"] == [to_jsonable(tick_record(i)) for i in range(n)]
    first = data["/tick"][0]
    assert first["phase"] == int(Phase.NAVIGATE)
    assert first["estimate"] == {"x_m": -1.0, "y_m": 0.0, "yaw_rad": 0.01}
    assert first["age_s"] is None  # inf written as null
    assert first["truth"]["yaw_rad"] == 0.25 and first["count"] == 0
    assert [e["event"] for e in data["/event"]] == [f"e{i}" for i in range(0, n, 500)]
    assert read_log(path, topics=["/event"]).keys() == {"/event"}


def test_config_first_and_log_times_from_records(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with McapLogWriter(path, CONFIG) as log:
        log.put("/tick", {"t_s": 1.5, "x": 1})
        log.put("/event", {"what": "no time"})  # inherits the last time
        log.put("/tick", {"x": 2}, log_time_s=2.25)
    with open(path, "rb") as f:
        reader = make_reader(f)
        own = ["/config", "/tick", "/event"]  # the derived foxglove.* /log message aside
        msgs = list(reader.iter_messages(topics=own, log_time_order=False))
        summary = reader.get_summary()
    assert [c.topic for _, c, _ in msgs] == ["/config", "/tick", "/event", "/tick"]
    assert [m.log_time for _, _, m in msgs] == [0, 1_500_000_000, 1_500_000_000, 2_250_000_000]
    assert [m.publish_time for _, _, m in msgs] == [m.log_time for _, _, m in msgs]
    assert [m.sequence for _, _, m in msgs] == [1, 1, 1, 2]  # per channel (the SDK counts from 1)
    assert summary is not None and summary.statistics is not None
    counts = summary.statistics.channel_message_counts
    assert sum(counts[cid] for cid, c in summary.channels.items() if c.topic in own) == 4


def test_put_never_blocks_when_queue_full_and_counts_drops(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    gate = threading.Event()
    entered = threading.Event()
    real_write = McapLogWriter._write_one

    def slow_write(self: McapLogWriter, topic: str, record: object, t: float | None) -> None:
        entered.set()
        gate.wait()  # the writer thread is stuck (e.g. a slow disk)
        real_write(self, topic, record, t)

    monkeypatch.setattr(McapLogWriter, "_write_one", slow_write)
    path = tmp_path / "full.mcap"
    log = McapLogWriter(path, CONFIG, queue_size=10)
    assert entered.wait(5.0)  # /config taken off the queue, writer blocked on it
    results = [log.put("/tick", {"t_s": 0.01 * i, "i": i}) for i in range(100)]
    assert results == [True] * 10 + [False] * 90
    assert log.dropped == 90 and log.queued == 10
    gate.set()
    stats = log.close()
    assert stats == {"written": 11, "dropped": 90, "errors": 0}
    assert [r["i"] for r in read_log(path)["/tick"]] == list(range(10))
    assert log.put("/tick", {"i": 1}) is False and log.dropped == 91  # after close


def test_schemas_are_json_schema_on_json_channels(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    with McapLogWriter(path, CONFIG, compression="lz4") as log:
        log.put("/tick", tick_record(1))
    schemas = read_schemas(path)
    assert set(schemas) == {"/config", "/tick"}
    tick = schemas["/tick"]
    assert tick["type"] == "object" and tick["title"] == "/tick"
    assert tick["properties"]["estimate"]["properties"]["x_m"] == {"type": ["number", "null"]}
    assert tick["properties"]["ok"] == {"type": "boolean"}
    assert tick["properties"]["command"]["items"] == {"type": ["number", "null"]}
    assert "description" in tick
    json.dumps(tick)  # plain JSON


def test_bad_record_is_counted_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    log = McapLogWriter(path, CONFIG)
    log.put("/tick", {"t_s": 0.0, "obj": object()})
    log.put("/tick", {"t_s": 0.01, "x": 1})
    stats = log.close()
    assert stats["errors"] == 1 and stats["written"] == 2
    assert "cannot log" in log.last_error
    assert read_log(path)["/tick"] == [{"t_s": 0.01, "x": 1}]


def test_arguments_validated(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="queue_size"):
        McapLogWriter(tmp_path / "a.mcap", {}, queue_size=0)
    with pytest.raises(ValueError, match="compression"):
        McapLogWriter(tmp_path / "b.mcap", {}, compression="gzip")
    with pytest.raises(TypeError, match="cannot log"):
        McapLogWriter(tmp_path / "c.mcap", {"bad": object()})


def test_infer_schema_of_empty_and_null() -> None:
    assert infer_schema([]) == {"type": "array"}
    assert infer_schema(None) == {}
    assert infer_schema({"a": "x"})["properties"]["a"] == {"type": "string"}
    assert mcap_log.TICK_TOPIC == "/tick"
