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
from distributed import LocalCluster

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


def _worker_pids(cluster: LocalCluster) -> dict[str, int]:
    """Address -> process id of every worker the (in-process) scheduler knows."""
    return {addr: ws.pid for addr, ws in dict(cluster.scheduler.workers).items()}


def _busy_worker(cluster: LocalCluster) -> tuple[str, list]:
    """(address, task keys) of a worker that has tasks assigned (waits until one has).

    Read from the LocalCluster's in-process scheduler, not through a second Client: two
    Clients in one process share distributed's event loop badly while a worker is lost.
    """
    for _ in range(200):
        busy = {addr: [ts.key for ts in ws.processing]
                for addr, ws in dict(cluster.scheduler.workers).items() if ws.processing}
        if busy:
            return next(iter(busy.items()))
        time.sleep(0.01)
    raise AssertionError("no worker holds a task mid-sweep")


def _wait_for_workers(cluster: LocalCluster, n: int, timeout_s: float) -> None:
    """Wait until the scheduler knows n workers (the nanny restarts a killed one)."""
    deadline = time.monotonic() + timeout_s
    while len(cluster.scheduler.workers) < n:
        assert time.monotonic() < deadline, "the nanny did not bring a fresh worker up"
        time.sleep(0.1)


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
    pids = _worker_pids(cluster)
    assert len(pids) == 2

    def on_result(index: int, row: dict) -> None:
        seen.append(index)
        if len(seen) == 3:  # kill a worker while it holds tasks: a lost machine
            addr, keys = _busy_worker(cluster)
            lost.update(pid=pids[addr], keys=keys)
            os.kill(pids[addr], signal.SIGKILL)

    # run i's row depends only on (seed, i): a shorter sweep gives the reference's first rows
    rows = run_indexed(run_one, make_jobs(load_scenario(None), SEED, RUNS_KILL, 90.0),
                       spec=ExecutorSpec(dask=cluster.scheduler_address), progress=False,
                       on_result=on_result)
    _wait_for_workers(cluster, 2, timeout_s=60)
    assert lost["keys"] and lost["pid"] not in _worker_pids(cluster).values()
    assert sorted(seen) == list(range(RUNS_KILL))
    assert _seeded(rows) == _seeded(reference_rows[:RUNS_KILL])
