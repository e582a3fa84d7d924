"""One executor for many independent seeded runs (`dockpilot sweep`, `dockpilot faults`).

`run_indexed(fn, jobs, spec=...)` calls a picklable top-level `fn(job)` once per job and returns
the results ordered by job index, whatever order they finish in. Three paths, chosen by
`ExecutorSpec` (built from the shared `--workers` / `--dask` options):

- in-process (`workers=1`, the default): a plain loop, easiest to debug;
- a process pool (`--workers W`): `concurrent.futures.ProcessPoolExecutor` on this machine;
- Dask distributed (`--dask tcp://HOST:PORT` of a running `dask scheduler`, or `--dask local`
  / `local:N` for a LocalCluster of N worker processes on 127.0.0.1): one task per job, the
  task key ends in the job index, submitted with `retries=`; a task lost with a worker is
  recomputed by the scheduler from the same job, so it gives the same result.

Results stream back as they finish (tqdm bar on stderr, and an optional `on_result(index,
result)` callback). A job must carry everything its run needs (e.g. its own seed), so every path
gives identical results for the same jobs. Typical use in a command:

    add_executor_args(parser)                 # in configure()
    spec = ExecutorSpec.from_args(args)       # in run(); ExecutorError -> print, exit 2
    rows = run_indexed(one_run, jobs, spec=spec, desc="faults")
"""

from __future__ import annotations

import argparse
import gc
import os
import re
import sys
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

DEFAULT_CONNECT_TIMEOUT_S = 10.0
_ADDRESS_RE = re.compile(r"^(tcp|tls|ws|wss|ucx)://[^\s/:]+:\d{1,5}$")
_LOCAL_RE = re.compile(r"^local(?::(\d+))?$")
_DASK_EXPECTED = "expected tcp://HOST:PORT of a running `dask scheduler`, local or local:N"


class ExecutorError(ValueError):
    """Bad executor option or an unreachable scheduler; str() is one line for stderr."""


@dataclass(frozen=True)
class ExecutorSpec:
    """Where runs go: `workers` local processes, or a Dask scheduler address / `local[:N]`."""

    workers: int = 1
    dask: str | None = None
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ExecutorError(f"--workers={self.workers}: expected an integer >= 1")
        if self.dask is not None:
            local = _LOCAL_RE.match(self.dask)
            if not (_ADDRESS_RE.match(self.dask) or (local and int(local[1] or 1) >= 1)):
                raise ExecutorError(f"--dask={self.dask}: {_DASK_EXPECTED}")
            if self.workers != 1:
                raise ExecutorError(f"--workers={self.workers}: not used with --dask (the "
                                    "cluster's workers run the jobs; use --dask local:N)")
        if not self.connect_timeout_s > 0:
            raise ExecutorError(f"--dask-timeout={self.connect_timeout_s}: expected seconds > 0")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> ExecutorSpec:
        """Spec from the options `add_executor_args` added; raises ExecutorError if bad."""
        workers = _parse_number(args.workers, "--workers", int, "an integer >= 1")
        timeout = _parse_number(args.dask_timeout, "--dask-timeout", float, "seconds > 0")
        return cls(workers=workers, dask=args.dask, connect_timeout_s=timeout)

    def local_workers(self) -> int | None:
        """Worker processes of a `local[:N]` cluster (N defaults to the CPU count), else None."""
        local = _LOCAL_RE.match(self.dask or "")
        if not local:
            return None
        return int(local[1]) if local[1] else (os.cpu_count() or 1)

    def describe(self) -> str:
        """Short human description of the path, e.g. 'process pool of 2'."""
        if self.dask is not None:
            return f"Dask {self.dask}"
        return "in-process" if self.workers == 1 else f"process pool of {self.workers}"


def _parse_number(text: Any, option: str, kind: type, expected: str) -> Any:
    """`kind(text)`, or ExecutorError naming the option, the value and what was expected."""
    try:
        return kind(text)
    except (TypeError, ValueError):
        raise ExecutorError(f"{option}={text}: expected {expected}") from None


def add_executor_args(parser: argparse.ArgumentParser) -> None:
    """Add the shared `--workers`, `--dask` and `--dask-timeout` options to parser."""
    parser.add_argument("--workers", default="1", metavar="W",
                        help="parallel processes on this machine (default 1: in-process)")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run on Dask distributed: tcp://HOST:PORT of a `dask scheduler`, "
                             "or local[:N] for a local cluster of N worker processes")
    parser.add_argument("--dask-timeout", default=str(DEFAULT_CONNECT_TIMEOUT_S), metavar="S",
                        help="give up connecting to the Dask scheduler after S seconds "
                             f"(default {DEFAULT_CONNECT_TIMEOUT_S:g})")


def run_indexed(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    *,
    spec: ExecutorSpec | None = None,
    progress: bool = True,
    desc: str = "",
    retries: int = 2,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """[fn(job) for job in jobs] on the path `spec` names, streamed as they finish, in order.

    fn is a top-level function (picklable by reference); on_result(index, result) is called in
    this process as each run arrives; a Dask task that raises is retried `retries` times (a task
    lost with its worker is recomputed regardless); the first error is raised here.
    """
    from tqdm import tqdm

    spec = spec or ExecutorSpec()
    client, cluster = _connect(spec) if spec.dask is not None else (None, None)
    results: list[Any] = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc=desc or None, unit="run", file=sys.stderr,
               disable=None if progress else True)

    def done(index: int, result: Any) -> None:
        results[index] = result
        bar.update()
        if on_result is not None:
            on_result(index, result)

    try:
        if client is not None:
            _run_dask(client, fn, jobs, done, retries, desc or getattr(fn, "__name__", "run"))
        elif spec.workers == 1 or len(jobs) <= 1:
            for index, job in enumerate(jobs):
                done(index, fn(job))
        else:
            _run_pool(fn, jobs, spec.workers, done)
    finally:
        bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return results


def _run_pool(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int,
              done: Callable[[int, Any], None]) -> None:
    """Run the jobs on a local process pool, reporting each as it finishes.

    The parent's objects are frozen out of the collector while the workers fork (gc.freeze),
    so a worker's collections do not walk, and copy-on-write, the heap it inherited.
    """
    gc.collect()
    gc.freeze()
    try:
        _run_frozen_pool(fn, jobs, workers, done)
    finally:
        gc.unfreeze()


def _run_frozen_pool(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int,
                     done: Callable[[int, Any], None]) -> None:
    """_run_pool's pool itself."""
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        index_of = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        try:
            for fut in as_completed(index_of):
                done(index_of[fut], fut.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(client: Any, fn: Callable[[Any], Any], jobs: Sequence[Any],
              done: Callable[[int, Any], None], retries: int, name: str) -> None:
    """Run the jobs as Dask tasks keyed `NAME-TOKEN-INDEX`, reporting each as it finishes."""
    from distributed import as_completed as dask_as_completed

    token = uuid.uuid4().hex[:8]  # one sweep's keys never collide with another's
    futures = [client.submit(fn, job, key=f"{name}-{token}-{i}", retries=retries, pure=False)
               for i, job in enumerate(jobs)]
    index_of = {fut.key: i for i, fut in enumerate(futures)}
    for fut in dask_as_completed(futures):
        result = fut.result()
        fut.release()  # the result is here: the cluster may forget it
        done(index_of[fut.key], result)


def _connect(spec: ExecutorSpec) -> tuple[Any, Any]:
    """(Client, LocalCluster or None) for spec.dask; ExecutorError if no scheduler answers."""
    from distributed import Client, LocalCluster

    n_local = spec.local_workers()
    if n_local is not None:
        cluster = LocalCluster(n_workers=n_local, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(spec.dask, timeout=spec.connect_timeout_s), None
    except (OSError, TimeoutError):
        raise ExecutorError(f"--dask={spec.dask}: no Dask scheduler answered within "
                            f"{spec.connect_timeout_s:g} s; expected the address of a running "
                            "`dask scheduler`") from None
