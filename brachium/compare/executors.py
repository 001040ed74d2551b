"""Executors for sweeps: a local process pool or a Dask distributed cluster, both behind the
``concurrent.futures.Executor`` interface.

``local`` / ``local:N`` is a :class:`brachium.compare.pool.WorkerPool` of N worker processes
(default: the machine's cores; a ``concurrent.futures`` executor in which a killed worker costs
only its own job, where :class:`~concurrent.futures.ProcessPoolExecutor` can hang), started by
``forkserver`` (``spawn`` where there is none) so that no CasADi state is inherited from the
parent; ``dask://HOST:PORT`` connects a
:class:`distributed.Client` to a running scheduler and uses
:meth:`distributed.Client.get_executor`. Jobs are plain data (task specs, numbers); each worker
rebuilds its tasks.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import re
from dataclasses import dataclass, field
from typing import Any

from brachium.compare.pool import WorkerPool
from brachium.errors import MissingExtraError, ParameterError

_LOCAL = re.compile(r"^local(?::(\d+))?$")
_DASK = re.compile(r"^dask://([^:/]+):(\d+)$")


@dataclass(frozen=True)
class ExecutorSpec:
    """A parsed ``--executor`` value: ``kind`` ``local`` (``workers`` processes) or ``dask``
    (``address`` ``tcp://HOST:PORT``)."""

    kind: str
    workers: int = 1
    address: str = ""

    def __str__(self) -> str:
        return f"local:{self.workers}" if self.kind == "local" else self.address


def parse_executor(text: str) -> ExecutorSpec:
    """Parse ``local``, ``local:N`` (N >= 1) or ``dask://HOST:PORT``; ParameterError naming
    ``--executor`` otherwise."""
    text = str(text).strip()
    local = _LOCAL.match(text)
    if local:
        workers = int(local.group(1)) if local.group(1) else (os.cpu_count() or 1)
        if workers < 1:
            raise ParameterError(f"--executor local:N needs N >= 1, got {text!r}")
        return ExecutorSpec("local", workers=workers)
    dask = _DASK.match(text)
    if dask:
        return ExecutorSpec("dask", address=f"tcp://{dask.group(1)}:{dask.group(2)}")
    raise ParameterError(f"--executor must be local, local:N or dask://HOST:PORT, got {text!r}")


def require_distributed() -> Any:
    """The ``distributed`` module, or MissingExtraError naming the extra to install."""
    try:
        import distributed
    except ImportError as exc:
        raise MissingExtraError("dask executors need the distributed extra: pip install "
                                "'brachium[distributed]'") from exc
    return distributed


@dataclass
class Runner:
    """An open executor: ``executor`` to submit to, :meth:`close` to release it (cancelling
    what has not run when asked)."""

    spec: ExecutorSpec
    connect_timeout_s: float = 10.0
    executor: cf.Executor = field(init=False)
    _client: Any = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.executor = self._open()

    def _open(self) -> cf.Executor:
        if self.spec.kind == "local":
            if "forkserver" in multiprocessing.get_all_start_methods():
                context = multiprocessing.get_context("forkserver")
                context.set_forkserver_preload(["brachium.compare.sweep"])
            else:  # Windows
                context = multiprocessing.get_context("spawn")
            return WorkerPool(self.spec.workers, context)
        distributed = require_distributed()
        try:
            self._client = distributed.Client(self.spec.address,
                                              timeout=self.connect_timeout_s)
        except OSError as exc:
            raise ParameterError(f"--executor {self.spec.address}: no Dask scheduler answers "
                                 f"there ({exc})") from exc
        return self._client.get_executor(pure=False)

    def close(self, cancel: bool = False) -> None:
        """Shut the executor down; ``cancel`` drops the jobs that have not started and
        interrupts the running ones: the pool's workers get SIGTERM, so that a job finalises
        what it writes as an interrupted command would (a training run keeps its checkpoint),
        and are killed if still running after :data:`~brachium.compare.pool.INTERRUPT_GRACE_S`
        seconds."""
        if isinstance(self.executor, WorkerPool):
            if cancel:
                self.executor.interrupt()
            else:
                self.executor.shutdown()
        else:
            self.executor.shutdown(wait=not cancel)
            if self._client is not None:
                self._client.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, kind: Any, value: Any, tb: Any) -> None:
        self.close(cancel=kind is not None)


__all__ = ["ExecutorSpec", "Runner", "parse_executor", "require_distributed"]
