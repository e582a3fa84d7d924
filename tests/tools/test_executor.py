"""tools/executor.py: one executor, three paths (in-process, process pool, Dask), same results;
bad options give one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import socket
import time

import numpy as np
import pytest

from tools.cli import main
from tools.executor import ExecutorError, ExecutorSpec, add_executor_args, run_indexed


def _draw(job: tuple[int, np.random.SeedSequence]) -> tuple[int, list[float]]:
    """A seeded job whose runs take different times, so they finish out of order."""
    index, seed_seq = job
    draws = np.random.default_rng(seed_seq).random(3)
    time.sleep(0.02 * (index % 3))
    return index, draws.tolist()


def _fail_on_three(index: int) -> int:
    if index == 3:
        raise RuntimeError("run 3 failed")
    return index


def _jobs(n: int) -> list[tuple[int, np.random.SeedSequence]]:
    return list(enumerate(np.random.SeedSequence(42).spawn(n)))


def test_every_path_gives_the_same_results_in_index_order() -> None:
    jobs = _jobs(8)
    seen: list[int] = []
    inproc = run_indexed(_draw, jobs, progress=False, on_result=lambda i, r: seen.append(i))
    pool = run_indexed(_draw, jobs, spec=ExecutorSpec(workers=2), progress=False)
    dask = run_indexed(_draw, jobs, spec=ExecutorSpec(dask="local:2"), progress=False)
    assert [r[0] for r in inproc] == list(range(8))
    assert sorted(seen) == list(range(8))
    assert pool == inproc and dask == inproc
    # distinct streams per run: no two runs drew the same numbers
    assert len({tuple(r[1]) for r in inproc}) == 8


def test_a_failing_run_raises_on_the_pool_path() -> None:
    with pytest.raises(RuntimeError, match="run 3 failed"):
        run_indexed(_fail_on_three, list(range(6)), spec=ExecutorSpec(workers=2),
                    progress=False)


def _parse(argv: list[str]) -> ExecutorSpec:
    p = argparse.ArgumentParser()
    add_executor_args(p)
    return ExecutorSpec.from_args(p.parse_args(argv))


def test_spec_from_the_shared_options() -> None:
    assert _parse([]) == ExecutorSpec()
    assert _parse(["--workers", "3"]).describe() == "process pool of 3"
    assert _parse(["--dask", "local:3"]).local_workers() == 3
    assert _parse(["--dask", "tcp://10.1.2.3:8786"]).local_workers() is None
    assert _parse(["--dask", "local"]).local_workers() >= 1
    for argv, words in ((["--workers", "0"], ("--workers=0", ">= 1")),
                        (["--workers", "two"], ("--workers=two", "integer")),
                        (["--dask", "nonsense"], ("--dask=nonsense", "tcp://HOST:PORT")),
                        (["--dask", "local:0"], ("--dask=local:0", "local:N")),
                        (["--dask", "local:2", "--workers", "2"], ("--workers=2", "--dask")),
                        (["--dask-timeout", "0"], ("--dask-timeout=0", "> 0"))):
        with pytest.raises(ExecutorError) as err:
            _parse(argv)
        assert all(w in str(err.value) for w in words), (argv, str(err.value))


@pytest.mark.parametrize("argv, words", [
    (["--workers", "0"], ("--workers=0", "expected")),
    (["--workers", "x"], ("--workers=x", "expected")),
    (["--dask", "nonsense"], ("--dask=nonsense", "expected")),
    (["--runs", "0"], ("--runs=0", "expected")),
    (["--seed", "-1"], ("--seed=-1", "expected")),
    (["--plot", "out.pdf"], ("--plot=out.pdf", ".png")),
])
def test_sweep_bad_option_is_one_line_on_stderr(argv: list[str], words: tuple, capsys) -> None:
    rc = main(["sweep", "--runs", "1", *argv])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert rc == 2 and captured.out == ""
    assert len(lines) == 1 and lines[0].startswith("dockpilot sweep: error: ")
    assert all(w in lines[0] for w in words), lines[0]


def test_unreachable_scheduler_gives_up_after_the_timeout(capsys) -> None:
    with socket.socket() as s:  # a port that was free a moment ago: nobody listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    rc = main(["sweep", "--runs", "1", "--dask", address, "--dask-timeout", "1"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, lines
    assert f"--dask={address}" in lines[0] and "no Dask scheduler answered within 1 s" in lines[0]
