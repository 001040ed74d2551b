"""The local executor under worker deaths: a worker killed in the middle of writing its result
(as the kernel's OOM killer may do) must cost at most that one job, never hang the run.

Each scenario runs in a subprocess with a deadline, so that a hang fails the test instead of
stopping the suite."""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_cli_validation import default_sigint

from brachium.compare.executors import Runner, parse_executor
from brachium.compare.pool import WorkerDied, WorkerPool
from brachium.errors import Interrupted

REPO = str(Path(__file__).resolve().parents[1])

#: the jobs' module, imported by the pool's workers from the scenario's directory
JOBS = '''
import dataclasses, os, signal, time
from multiprocessing.connection import Connection


@dataclasses.dataclass(frozen=True)
class Point:
    key: str

    def row(self):
        return {"key": self.key}


@dataclasses.dataclass(frozen=True)
class Job:
    point: Point
    marker: str   # a job whose marker does not exist yet dies halfway through its result
    seconds: float


def die_halfway_through_the_next_message():
    """Make this process write half of its next message to the parent, then SIGKILL itself
    (with the pipe's write lock held, for a pool whose workers share one)."""
    def send(self, buf, write=os.write):
        write(self._handle, bytes(buf[: max(1, len(buf) // 2)]))
        os.kill(os.getpid(), signal.SIGKILL)
    Connection._send = send


def work(job):
    time.sleep(job.seconds)
    if job.marker and not os.path.exists(job.marker):
        open(job.marker, "w").close()
        die_halfway_through_the_next_message()
    return {"record": {**job.point.row(), "status": "ok", "pid": os.getpid()},
            "payload": "x" * 100_000}
'''

SCENARIO = '''
import json, sys
from pathlib import Path
from brachium.compare.executors import parse_executor
from brachium.compare.sweep.execution import execute
from jobs import Job, Point, work

def store(run, key, result):
    return result["record"]

if __name__ == "__main__":
    out = Path(sys.argv[1])
    jobs = {f"p{i}": Job(Point(f"p{i}"), str(out / "died") if i == 1 else "", 0.2)
            for i in range(6)}
    computed, failed, interrupt = execute(None, jobs, parse_executor("local:2"), len(jobs),
                                          progress=False, worker=work, store=store)
    print(json.dumps({"computed": computed, "failed": failed,
                      "interrupted": interrupt is not None}))
'''


def _scenario(tmp_path: Path, deadline_s: float = 120.0) -> dict:
    (tmp_path / "jobs.py").write_text(textwrap.dedent(JOBS))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), REPO, os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen([sys.executable, "-c", SCENARIO, str(tmp_path)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, preexec_fn=default_sigint)
    try:
        stdout, stderr = process.communicate(timeout=deadline_s)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise AssertionError(f"the run hung: no answer in {deadline_s:.0f} s after a worker "
                             "died halfway through its result") from None
    assert process.returncode == 0, stderr
    return json.loads(stdout.strip().splitlines()[-1])


def test_a_worker_killed_while_writing_its_result_costs_only_that_job(tmp_path):
    """A worker dies with half of its result written: the job is run again on a new worker,
    every job finishes once as ok, and the run ends well inside its deadline (CPython's
    ProcessPoolExecutor waits for the rest of the message for ever)."""
    start = time.monotonic()
    answer = _scenario(tmp_path)
    assert (tmp_path / "died").exists()  # the death did happen
    assert answer == {"computed": 6, "failed": 0, "interrupted": False}
    assert time.monotonic() - start < 60


@pytest.fixture
def pool():
    runner = Runner(parse_executor("local:2"))
    yield runner.executor
    runner.close(cancel=True)


def test_results_and_errors_come_back_with_the_workers_traceback(pool):
    assert pool.submit(pow, 2, 10).result(timeout=60) == 1024
    with pytest.raises(ValueError, match="math domain error") as raised:
        pool.submit(math.sqrt, -1).result(timeout=60)
    assert "math domain error" in str(raised.value.__cause__)
    with pytest.raises(Exception, match="lambda"):  # a job that does not pickle
        pool.submit(lambda: 1).result(timeout=60)
    assert pool.submit(pow, 3, 3).result(timeout=60) == 27  # and the pool goes on


def test_a_dying_worker_fails_its_own_job_only(pool):
    """os.abort kills its worker: that job fails with WorkerDied, the job beside it finishes,
    and the next job runs on a new worker."""
    slow = pool.submit(time.sleep, 1.0)
    died = pool.submit(os.abort)
    with pytest.raises(WorkerDied, match="exit code -6"):
        died.result(timeout=60)
    assert slow.result(timeout=60) is None
    pids = {pool.submit(os.getpid).result(timeout=60) for _ in range(4)}
    assert pids and os.getpid() not in pids


@pytest.mark.parametrize("when", ["running", "at once", "while its worker starts"])
def test_terminate_stops_a_running_job_at_once(when, monkeypatch):
    """terminate() ends a 60 s job within seconds, also one whose worker is still starting
    (terminate called right after submit, or during a slow start of the worker process: the
    job is then cancelled or its worker killed)."""
    if when == "while its worker starts":
        start_worker = WorkerPool._start_worker

        def slow_start(self):
            time.sleep(1.0)
            return start_worker(self)

        monkeypatch.setattr(WorkerPool, "_start_worker", slow_start)
    pool = Runner(parse_executor("local:2")).executor
    job = pool.submit(time.sleep, 60)
    while when != "at once" and not job.running():
        time.sleep(0.01)
    start = time.monotonic()
    pool.terminate()
    with pytest.raises((WorkerDied, cf.CancelledError)):
        job.result(timeout=30)
    assert time.monotonic() - start < 10
    with pytest.raises(RuntimeError, match="after its shutdown"):
        pool.submit(pow, 2, 2)


def test_interrupt_lets_running_jobs_stop_themselves_and_kills_the_rest():
    """interrupt() sends SIGTERM to the running workers: a job in Python code gets brachium's
    Interrupted (pickled back with its signal), so it can finalise what it writes; a job that
    does not return (here a C call that does not look at signals) is killed once the grace
    period is over."""
    pool = Runner(parse_executor("local:2")).executor
    for job in [pool.submit(time.sleep, 0.5) for _ in range(2)]:  # both workers started
        job.result(timeout=60)
    polite = pool.submit(time.sleep, 60)
    stubborn = pool.submit(os.system, "sleep 20")
    while not (polite.running() and stubborn.running()):
        time.sleep(0.01)
    time.sleep(0.5)  # inside the jobs
    start = time.monotonic()
    pool.interrupt(grace_s=3.0)
    elapsed = time.monotonic() - start
    with pytest.raises(Interrupted) as raised:
        polite.result(timeout=1)
    assert raised.value.signum == signal.SIGTERM
    with pytest.raises(WorkerDied):
        stubborn.result(timeout=1)
    assert 3.0 <= elapsed < 15
    with pytest.raises(ValueError, match="grace_s must be >= 0 seconds, got -1"):
        WorkerPool(1, None).interrupt(grace_s=-1)
