"""A process pool in which a lost worker costs only its own job.

:class:`concurrent.futures.ProcessPoolExecutor` sends every worker's results through one
shared pipe with a write lock. A worker killed in the middle of writing a result (the kernel's
OOM killer, a ``kill -9``) leaves the lock held and half a message in the pipe: the pool's
manager thread waits for the rest of the message for ever and the other workers for the lock,
so the run hangs instead of reporting a broken pool (CPython 3.11; measured in
``tests/test_executors.py``). Here each worker has a pipe of its own, so a death is seen as the
end of that pipe (or the worker's sentinel): the job running there fails with
:class:`WorkerDied` (a :class:`~concurrent.futures.process.BrokenProcessPool`, so callers that
retry broken pools retry it), a new worker is started for the next job, and the other workers
go on.

A job runs in its worker as a command runs in its own process: under
:func:`brachium.interrupts.handling_interrupts`, so SIGINT or SIGTERM raises
:class:`~brachium.errors.Interrupted` in it and a run directory it writes is finalised as
interrupted (a training run saves its checkpoint). :meth:`WorkerPool.interrupt` uses that: it
sends SIGTERM to the running workers and waits for their jobs to end before it kills what is
left, so that Ctrl-C on ``train --seeds`` leaves every seed resumable and marked interrupted.
"""

from __future__ import annotations

import atexit
import collections
import concurrent.futures as cf
import os
import signal
import threading
import time
import traceback
import weakref
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, Pipe, wait
from typing import Any

from brachium import interrupts

#: seconds a worker gets to exit after it was told to, before it is killed
EXIT_GRACE_S = 5.0
#: seconds :meth:`WorkerPool.interrupt` waits for interrupted jobs to finalise, by default
INTERRUPT_GRACE_S = 60.0

_live: weakref.WeakSet[WorkerPool] = weakref.WeakSet()


class WorkerDied(BrokenProcessPool):
    """The worker running a job ended before it returned the job's whole result."""


class RemoteError(Exception):
    """The traceback of an exception raised in a worker (its ``__cause__``)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return f'\n"""\n{self.text}"""'


def _rebuild(exc: BaseException, text: str) -> BaseException:
    exc.__cause__ = RemoteError(text)
    return exc


def _serve(conn: Connection) -> None:
    """A worker's loop: receive ``(fn, args, kwargs)``, send back ``(True, result)`` or
    ``(False, exception)``; ``None`` or the end of the pipe ends it."""
    while True:
        try:
            item = conn.recv()
        except KeyboardInterrupt:  # a terminal's Ctrl-C reaches the whole group: the parent
            continue               # decides what stops
        except (EOFError, OSError):
            return
        if item is None:
            return
        fn, args, kwargs = item
        try:
            with interrupts.handling_interrupts(once=True):  # a signal: Interrupted in it
                answer: tuple[bool, Any] = (True, fn(*args, **kwargs))
        except BaseException as exc:  # the job's error is its result
            answer = (False, (exc, "".join(traceback.format_exception(exc))))
        try:
            conn.send(answer)
        except (EOFError, OSError):
            return
        except Exception as exc:  # a result or an exception that does not pickle
            conn.send((False, (RuntimeError(f"the job's {'result' if answer[0] else 'error'} "
                                            f"could not be sent back: {exc!r}"), "")))


@dataclass(eq=False)
class _Worker:
    process: Any
    conn: Connection
    future: cf.Future | None = None


@dataclass(eq=False)
class WorkerPool(cf.Executor):
    """At most ``workers`` processes of the multiprocessing ``context``, started as jobs
    arrive; :meth:`submit` queues a job, one thread hands jobs to idle workers and collects
    their results (the workers are that thread's alone; the lock guards the queue)."""

    workers: int
    context: Any
    _queue: collections.deque = field(default_factory=collections.deque, init=False)
    _pool: list[_Worker] = field(default_factory=list, init=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False)
    _closing: bool = field(default=False, init=False)
    _terminating: bool = field(default=False, init=False)
    _interrupt_by: float | None = field(default=None, init=False)
    _thread: threading.Thread | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"a worker pool needs workers >= 1, got {self.workers}")
        self._wake_reader, self._wake_writer = Pipe(duplex=False)
        _live.add(self)

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future:
        """Queue ``fn(*args, **kwargs)`` (picklable) for a worker."""
        future: cf.Future = cf.Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("cannot submit to a worker pool after its shutdown")
            self._queue.append((future, fn, args, kwargs))
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="brachium-pool",
                                                daemon=True)
                self._thread.start()
        self._wake()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop taking jobs; ``cancel_futures`` cancels those not started; ``wait`` waits for
        the running ones and the workers' exit."""
        with self._lock:
            self._closing = True
            if cancel_futures:
                while self._queue:
                    self._queue.popleft()[0].cancel()
            thread = self._thread
        self._wake()
        if thread is None:
            self._close_pipes()
        elif wait:
            thread.join()

    def terminate(self) -> None:
        """Shut down, cancel what has not started and kill the running workers (their jobs
        fail with :class:`WorkerDied`)."""
        with self._lock:
            self._terminating = True  # the pool's thread kills its workers, also one it
        self.shutdown(wait=False, cancel_futures=True)  # was starting for a job just taken
        if self._thread is not None:
            self._thread.join(EXIT_GRACE_S)

    def interrupt(self, grace_s: float = INTERRUPT_GRACE_S) -> None:
        """Shut down, cancel what has not started and send SIGTERM to the running workers:
        each job gets :class:`~brachium.errors.Interrupted` (and finalises what it writes, as
        the command would); those still running after ``grace_s`` seconds are killed."""
        if grace_s < 0:
            raise ValueError(f"grace_s must be >= 0 seconds, got {grace_s}")
        with self._lock:
            self._interrupt_by = time.monotonic() + grace_s
        self.shutdown(wait=False, cancel_futures=True)
        if self._thread is not None:
            self._thread.join(grace_s + EXIT_GRACE_S)
        if self._thread is not None and self._thread.is_alive():  # e.g. a worker's start
            self.terminate()

    def _wake(self) -> None:
        try:
            self._wake_writer.send_bytes(b"")
        except OSError:  # the pool's thread has ended
            pass

    def _close_pipes(self) -> None:
        self._wake_reader.close()
        self._wake_writer.close()

    def _next_job(self) -> tuple | None:
        """The next queued job that was not cancelled, or None."""
        with self._lock:
            while self._queue:
                job = self._queue.popleft()
                if job[0].set_running_or_notify_cancel():
                    return job
        return None

    def _dispatch(self) -> None:
        """Hand queued jobs to idle (or new) workers."""
        while True:
            idle = [w for w in self._pool if w.future is None]
            if not idle and len(self._pool) >= self.workers:
                return
            job = self._next_job()
            if job is None:
                return
            future, fn, args, kwargs = job
            worker = idle[0] if idle else self._start_worker()
            worker.future = future
            try:
                worker.conn.send((fn, args, kwargs))
            except (OSError, EOFError):
                self._lost(worker)
            except Exception as exc:  # the job does not pickle: its own error
                worker.future = None
                future.set_exception(exc)

    def _start_worker(self) -> _Worker:
        conn, child = Pipe()
        process = self.context.Process(target=_serve, args=(child,), name="brachium-worker")
        process.start()
        child.close()  # only the worker holds its end: its death ends the pipe
        worker = _Worker(process, conn)
        self._pool.append(worker)
        return worker

    def _lost(self, worker: _Worker) -> None:
        if worker in self._pool:
            self._pool.remove(worker)
        worker.conn.close()
        future, worker.future = worker.future, None
        if future is not None and not future.done():
            worker.process.join(0.1)
            future.set_exception(WorkerDied(
                f"worker pid {worker.process.pid} ended (exit code {worker.process.exitcode}) "
                "before it returned its job's result"))

    def _collect(self, worker: _Worker) -> None:
        try:
            ok, value = worker.conn.recv()
        except (EOFError, OSError):  # the worker ended inside its message
            self._lost(worker)
            return
        except Exception as exc:  # a whole message that does not unpickle here
            ok, value = False, (RuntimeError(f"the job's result could not be read back: "
                                             f"{exc!r}"), "")
        future, worker.future = worker.future, None
        if future is None:
            return
        if ok:
            future.set_result(value)
        else:
            exc, text = value
            future.set_exception(_rebuild(exc, text) if text else exc)

    def _finished(self) -> bool:
        with self._lock:
            return self._closing and not self._queue and all(w.future is None
                                                             for w in self._pool)

    def _run(self) -> None:
        signalled: set[int] = set()
        try:
            while True:
                self._dispatch()
                if self._terminating:
                    for worker in self._pool:
                        worker.process.kill()
                if self._finished():
                    return
                busy = [w for w in self._pool if w.future is not None]
                timeout = None
                if self._interrupt_by is not None and not self._terminating:
                    for worker in busy:
                        if worker.process.pid not in signalled:
                            signalled.add(worker.process.pid)
                            _signal(worker.process.pid, signal.SIGTERM)
                    timeout = max(0.0, self._interrupt_by - time.monotonic())
                    if timeout == 0.0:
                        self._terminating = True
                        continue
                ready = wait([self._wake_reader, *(w.conn for w in busy),
                              *(w.process.sentinel for w in self._pool)], timeout)
                while self._wake_reader.poll():
                    self._wake_reader.recv_bytes()
                for worker in busy:
                    if worker.conn in ready:
                        self._collect(worker)
                for worker in list(self._pool):
                    if worker.process.sentinel in ready:
                        if worker.future is not None and worker.conn.poll():
                            self._collect(worker)  # a last whole result before the end
                        self._lost(worker)
        except BaseException as exc:  # e.g. a worker that cannot start: no future waits for ever
            with self._lock:
                self._closing = True
                queued = [job[0] for job in self._queue]
                self._queue.clear()
            for future in queued:
                if future.set_running_or_notify_cancel():
                    future.set_exception(exc)
            for worker in self._pool:
                if worker.future is not None and not worker.future.done():
                    worker.future.set_exception(exc)
            raise
        finally:
            self._stop_workers()
            self._close_pipes()

    def _stop_workers(self) -> None:
        pool, self._pool = list(self._pool), []
        for worker in pool:
            try:
                worker.conn.send(None)
            except (OSError, EOFError):
                pass
        for worker in pool:
            worker.process.join(EXIT_GRACE_S)
            if worker.process.exitcode is None:  # SIGTERM would only interrupt its job
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
            if worker.future is not None and not worker.future.done():
                worker.future.set_exception(WorkerDied("the pool was stopped"))


def _signal(pid: int, signum: int) -> None:
    """Send ``signum`` to ``pid`` if it still exists."""
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass


@atexit.register
def _stop_live_pools() -> None:
    """Terminate the workers of pools never shut down (before multiprocessing's own exit
    handler, registered earlier, joins them)."""
    for pool in list(_live):
        pool.terminate()


__all__ = ["RemoteError", "WorkerDied", "WorkerPool"]
