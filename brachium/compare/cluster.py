"""A Dask scheduler and workers on this machine as separate processes (``dask scheduler`` /
``dask worker`` on 127.0.0.1), for tests, benchmarks and trying ``--executor dask://`` without
a cluster. A real cluster is started by its administrator the same way on many machines."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from brachium.compare.executors import require_distributed
from brachium.errors import BrachiumError


@dataclass
class SubprocessCluster:
    """A running scheduler (``address``, ``tcp://127.0.0.1:PORT``) and its worker processes
    (``workers``, one single-threaded worker each, no nanny: a killed worker stays dead)."""

    address: str
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen] = field(default_factory=list)

    @property
    def executor(self) -> str:
        """The ``--executor`` value for this cluster (``dask://127.0.0.1:PORT``)."""
        return "dask://" + self.address.removeprefix("tcp://")


def _dask_command() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [shutil.which("dask") or "dask"]


def wait_for_workers(address: str, n: int, timeout_s: float = 60.0) -> None:
    """Block until the scheduler at ``address`` has ``n`` workers (BrachiumError after
    ``timeout_s``)."""
    distributed = require_distributed()
    with distributed.Client(address, timeout=timeout_s) as client:
        client.wait_for_workers(n, timeout=timeout_s)


@contextlib.contextmanager
def subprocess_cluster(n_workers: int = 1, env: Mapping[str, str] | None = None,
                       timeout_s: float = 60.0) -> Iterator[SubprocessCluster]:
    """Start ``dask scheduler`` and ``n_workers`` × ``dask worker`` on 127.0.0.1 (random
    port, no dashboard), wait until all workers have joined, yield the cluster, and stop
    every process it started. ``env`` extends the processes' environment (e.g. PYTHONPATH)."""
    require_distributed()
    environment = {**os.environ, **dict(env or {})}
    tmp = Path(tempfile.mkdtemp(prefix="brachium-dask-"))
    started: list[subprocess.Popen] = []
    try:
        scheduler_file = tmp / "scheduler.json"
        scheduler = subprocess.Popen(
            [*_dask_command(), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--no-show", "--scheduler-file", str(scheduler_file)],
            env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        started.append(scheduler)
        deadline = time.monotonic() + timeout_s
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            if scheduler.poll() is not None or time.monotonic() > deadline:
                raise BrachiumError("the Dask scheduler did not start")
            time.sleep(0.05)
        time.sleep(0.05)  # the file is written in one go; let it be complete
        address = json.loads(scheduler_file.read_text())["address"]
        cluster = SubprocessCluster(address, scheduler)
        for i in range(n_workers):
            worker = subprocess.Popen(
                [*_dask_command(), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                 "--no-nanny", "--no-dashboard", "--name", f"w{i}", "--local-directory",
                 str(tmp / f"w{i}"), "--death-timeout", str(int(timeout_s))],
                env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            started.append(worker)
            cluster.workers.append(worker)
        wait_for_workers(address, n_workers, timeout_s)
        yield cluster
    finally:
        for process in reversed(started):
            if process.poll() is None:
                process.terminate()
        for process in reversed(started):
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        shutil.rmtree(tmp, ignore_errors=True)


__all__ = ["SubprocessCluster", "subprocess_cluster", "wait_for_workers"]
