"""`dockpilot analyze` speed on a 1-hour 100 Hz SIL-like log (360,000 ticks; target >= 0.5x),
and the logging cost that chose the writer (Foxglove SDK vs the `mcap` package).

The log is generated synthetically through the real writer (tools.log_writer: /tick records
shaped like the SIL's, events, config, and the derived foxglove.* channels), then read twice
side by side in this process: the baseline is the bare `mcap` reader reading the same file
and json-decoding every dockpilot message; the figure is the full analysis (read, columns,
every metric). Ratio = analysis message rate / bare reader message rate.

    .venv/bin/python -m bench.bench_analyze [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

TARGET_RATIO = 0.5
RATE_HZ = 100.0
PHASES = ("IDLE", "NAVIGATE", "WAIT_DETECTION", "FINAL_APPROACH", "DOCKED")


def _config() -> dict[str, Any]:
    """A run configuration like the SIL's (what the metrics read from it)."""
    return {"scenario": "<synthetic bench>", "seed": 1,
            "controller": {"vehicle": "diffdrive", "rate_hz": RATE_HZ,
                           "max_wheel_speed_mps": 1.0,
                           "mission": {"staging_pose_dock": [-0.7, 0.0, 0.0],
                                       "dock_pose_dock": [0.0, 0.0, 0.0]}}}


def _tick(i: int, n: int) -> dict[str, Any]:
    """The i-th of n synthetic /tick records, shaped like tools.sil._record's."""
    t = i / RATE_HZ
    s = i / n
    x, y, yaw = -4.0 * (1 - s), 1.5 * (1 - s) ** 2, 0.3 * (1 - s)
    wob = 0.002 * math.sin(0.37 * i)
    return {
        "t_s": t, "phase": PHASES[min(int(s * len(PHASES)), len(PHASES) - 1)],
        "est": {"x_m": x + wob, "y_m": y - wob, "yaw_rad": yaw, "v_mps": 0.2, "omega_radps": wob,
                "gyro_bias_radps": 1e-4, "std_x_m": 0.01, "std_y_m": 0.01, "std_yaw_rad": 0.01,
                "valid": True, "nis_last": 1.0 + wob, "outliers_rejected": 0,
                "dock_age_s": 0.05},
        "twist": {"v_mps": 0.2, "omega_radps": 0.0}, "fault": "", "reason": "", "retries": 0,
        "cmd": {"mode": "DRIVE", "left_mps": 0.2 - wob, "right_mps": 0.2 + wob},
        "truth": {"x_m": x, "y_m": y, "yaw_rad": yaw, "v_mps": 0.2, "omega_radps": 0.0},
        "truth_docked": False,
    }


def make_log(path: Path, ticks: int) -> float:
    """Write a synthetic run log of `ticks` ticks at path; return the wall time [s] it took."""
    from tools.log_writer import McapLogWriter

    t0 = time.perf_counter()
    writer = McapLogWriter(path, _config(), queue_size=ticks + 64)  # as tools.sil.write_log
    per_phase = ticks // len(PHASES)
    for i in range(ticks):
        rec = _tick(i, ticks)
        writer.put("/tick", rec)
        if i % per_phase == 0 and i:
            writer.put("/event", {"t_s": i / RATE_HZ, "event": "phase change",
                                  "phase": rec["phase"], "reason": ""})
    stats = writer.close()
    assert stats["dropped"] == 0 and stats["errors"] == 0, stats
    return time.perf_counter() - t0


def bare_read(path: Path) -> tuple[int, float]:
    """Baseline: the mcap package reads and json-decodes every dockpilot message."""
    t0 = time.perf_counter()
    n = 0
    with open(path, "rb") as f:
        for _s, _c, m in make_reader(f).iter_messages(topics=["/config", "/tick", "/event"],
                                                      log_time_order=False):
            json.loads(m.data)
            n += 1
    return n, time.perf_counter() - t0


def analyse(path: Path) -> tuple[int, float, dict[str, Any]]:
    """Figure: the full `dockpilot analyze` work (read, columns, every metric), no plots."""
    from tools.analyze.metrics_run import run_metrics
    from tools.analyze.sources import load_log

    t0 = time.perf_counter()
    data = load_log(str(path))
    metrics = run_metrics(data)
    return data.messages, time.perf_counter() - t0, metrics


def write_cost_us(path: Path, ticks: int, sdk: bool) -> float:
    """Per-tick cost [us] of logging a /tick record and its foxglove.* messages, in one thread.

    sdk=True: the Foxglove SDK's MCAP sink (what tools.log_writer uses); False: the `mcap`
    package's Writer with the same schemas (the SDK's protobuf descriptors and encode()).
    """
    import foxglove
    from foxglove import channels as fox_channels
    from mcap.writer import CompressionType, Writer

    from tools import log_schemas

    records = [_tick(i, ticks) for i in range(ticks)]
    t0 = time.perf_counter()
    if sdk:
        ctx = foxglove.Context()
        sink = foxglove.open_mcap(path, allow_overwrite=True, context=ctx)
        tick_ch = foxglove.Channel("/tick", schema={"type": "object"}, context=ctx)
        chans = {t: getattr(fox_channels, c.__name__ + "Channel")(t, context=ctx)
                 for t, c in log_schemas.FOXGLOVE_TOPICS.items()}
        for rec in records:
            ns = int(rec["t_s"] * 1e9)
            tick_ch.log(json.dumps(rec, separators=(",", ":")).encode(), log_time=ns)
            for topic, msg in log_schemas.tick_messages(rec, rec["t_s"]):
                chans[topic].log(msg, log_time=ns)
        sink.close()
    else:
        with open(path, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="", library="bench")
            ids = {}
            for topic, cls in log_schemas.FOXGLOVE_TOPICS.items():
                sc = cls.get_schema()
                sid = w.register_schema(sc.name, sc.encoding, bytes(sc.data))
                ids[topic] = w.register_channel(topic, "protobuf", sid)
            sid = w.register_schema("dockpilot.tick", "jsonschema", b"{}")
            ids["/tick"] = w.register_channel("/tick", "json", sid)
            for i, rec in enumerate(records):
                ns = int(rec["t_s"] * 1e9)
                w.add_message(ids["/tick"], ns, json.dumps(rec, separators=(",", ":")).encode(),
                              ns, i)
                for topic, msg in log_schemas.tick_messages(rec, rec["t_s"]):
                    w.add_message(ids[topic], ns, msg.encode(), ns, i)
            w.finish()
    return (time.perf_counter() - t0) / ticks * 1e6


def measure(ticks: int, write_ticks: int, verbose: bool = True) -> list[dict[str, Any]]:
    """The two rows: analysis vs bare mcap reader on a `ticks` log; SDK vs mcap writer."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.mcap"
        gen_s = make_log(path, ticks)
        size_mb = path.stat().st_size / 1e6
        n_bare, t_bare = bare_read(path)
        n_an, t_an, metrics = analyse(path)
        n_bare2, t_bare2 = bare_read(path)  # again after: neither side gets the warm cache only
        assert metrics["ticks"] == ticks and n_an == n_bare == n_bare2
        costs = {sdk: min(write_cost_us(Path(tmp) / f"w{sdk}{k}.mcap", write_ticks, sdk)
                          for k in range(2)) for sdk in (True, False)}
    t_bare = min(t_bare, t_bare2)
    rate_an, rate_bare = n_an / t_an, n_bare / t_bare
    if verbose:
        print(f"  generated the log in {gen_s:.1f} s; bare mcap read+decode {t_bare:.2f} s, "
              f"analyze {t_an:.2f} s; log write {costs[True]:.0f} us/tick (SDK) vs "
              f"{costs[False]:.0f} us/tick (mcap package)")
    hours = ticks / RATE_HZ / 3600
    write_sdk, write_mcap = 1e6 / costs[True], 1e6 / costs[False]
    return [
        {"name": f"analyze a {hours:.2f} h 100 Hz log ({ticks} ticks, {size_mb:.0f} MB) vs the "
                 "bare mcap reader", "figure": rate_an, "unit": "msg/s", "baseline": rate_bare,
         "ratio": rate_an / rate_bare, "target": f"ratio >= {TARGET_RATIO}",
         "meets": rate_an / rate_bare >= TARGET_RATIO},
        {"name": "log writing: Foxglove SDK vs mcap package, same schemas", "figure": write_sdk,
         "unit": "ticks/s", "baseline": write_mcap, "ratio": write_sdk / write_mcap,
         "target": "ratio >= 1.0", "meets": write_sdk >= write_mcap},
    ]


def results(quick: bool) -> list[dict[str, Any]]:
    """Benchmark rows for `make bench`: analysis rate vs the bare reader's; writer cost."""
    return measure(36_000, 5_000) if quick else measure(360_000, 20_000)


def main(argv: list[str] | None = None) -> int:
    """Print the benchmark rows; exit 1 if a target is missed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 6-minute log instead of 1 hour")
    args = ap.parse_args(argv)
    rows = results(args.quick)
    for r in rows:
        print(f"  {r['name']}: {r['figure']:.0f} {r['unit']} vs {r['baseline']:.0f} "
              f"{r['unit']}: ratio {r['ratio']:.3f} ({r['target']}: "
              f"{'meets' if r['meets'] else 'MISSES'})")
    return 0 if all(r["meets"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
