"""`dockpilot sweep` on Dask distributed: a LocalCluster of 2 worker processes on 127.0.0.1 gives
the process pool's rows for the same seed, also when a worker is killed mid-sweep."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from distributed import Client, LocalCluster

from firmware_sim.scenario import load_scenario
from tools.cli import main
from tools.executor import ExecutorSpec, run_indexed
from tools.sweep_cmd import TIMING_KEYS, make_jobs, run_one

RUNS, SEED = 20, 7
RUNS_KILL = 12  # the lost-worker sweep: the first 12 runs of the same seed


def _seeded(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the keys that depend on the machine (wall time)."""
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def _sweep_rows(tmp_path: Path, capsys, *options: str) -> list[dict[str, Any]]:
    path = tmp_path / "runs.jsonl"
    rc = main(["sweep", "--runs", str(RUNS), "--seed", str(SEED), "--json",
               "--runs-json", str(path), *options])
    stats = json.loads(capsys.readouterr().out)
    assert rc == 0 and stats["docked"] == RUNS
    return [json.loads(line) for line in path.read_text().splitlines()]


def _busy_worker(client: Client) -> tuple[str, list]:
    """(address, task keys) of a worker that has tasks assigned (waits until one has)."""
    for _ in range(200):
        busy = {addr: list(keys) for addr, keys in client.processing().items() if keys}
        if busy:
            return next(iter(busy.items()))
        time.sleep(0.01)
    raise AssertionError("no worker holds a task mid-sweep")


@pytest.fixture(scope="module")
def cluster() -> Iterator[LocalCluster]:
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory) -> list[dict[str, Any]]:
    """The process-pool sweep of the same seed (what every other path must reproduce)."""
    rows = run_indexed(run_one, make_jobs(load_scenario(None), SEED, RUNS, 90.0),
                       spec=ExecutorSpec(workers=2), progress=False)
    assert [r["index"] for r in rows] == list(range(RUNS))
    return rows


def test_dask_sweep_rows_equal_the_process_pool_rows(
        reference_rows: list, cluster: LocalCluster, tmp_path: Path, capsys) -> None:
    rows = _sweep_rows(tmp_path, capsys, "--dask", cluster.scheduler_address)
    assert [r["index"] for r in rows] == list(range(RUNS))
    assert _seeded(rows) == _seeded(reference_rows)
    assert len({r["sim_seed"] for r in rows}) == RUNS  # each run has its own seed


def test_sweep_survives_a_worker_killed_mid_sweep(
        reference_rows: list, cluster: LocalCluster) -> None:
    seen: list[int] = []
    lost: dict[str, Any] = {}
    with Client(cluster) as client:
        pids = client.run(os.getpid)
        assert len(pids) == 2

        def on_result(index: int, row: dict) -> None:
            seen.append(index)
            if len(seen) == 3:  # kill a worker while it holds tasks: a lost machine
                addr, keys = _busy_worker(client)
                lost.update(pid=pids[addr], keys=keys)
                os.kill(pids[addr], signal.SIGKILL)

        # run i's row depends only on (seed, i): a shorter sweep gives the reference's first rows
        rows = run_indexed(run_one, make_jobs(load_scenario(None), SEED, RUNS_KILL, 90.0),
                           spec=ExecutorSpec(dask=cluster.scheduler_address), progress=False,
                           on_result=on_result)
        client.wait_for_workers(2, timeout=60)  # the nanny brought a fresh worker up
        assert lost["keys"] and lost["pid"] not in client.run(os.getpid).values()
    assert sorted(seen) == list(range(RUNS_KILL))
    assert _seeded(rows) == _seeded(reference_rows[:RUNS_KILL])
