"""Running the points of a sweep on an executor: each finished point stored at once (its
trajectory, then its record, the marker, atomically through the run directory), a point that
fails recorded with its error while the sweep goes on, a point whose worker died run again
(up to :data:`MAX_ATTEMPTS` times), and a signal ending the loop with every finished point on
disk."""

from __future__ import annotations

import concurrent.futures as cf
import json
import traceback
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from brachium import atomic, interrupts
from brachium.compare.executors import ExecutorSpec, Runner
from brachium.compare.progress import bar as progress_bar
from brachium.compare.sweep.design import SweepPoint
from brachium.compare.sweep.worker import solve_point
from brachium.errors import BrachiumError, Interrupted
from brachium.runs import RunDirectory

#: worker deaths a point may see before it is recorded as lost
MAX_ATTEMPTS = 3
#: the folder of the stored points in a sweep's directory
POINTS = "points"


def store(run: RunDirectory, key: str, result: dict[str, Any]) -> dict[str, Any]:
    """Write one finished point: its trajectory (``points/<key>/trajectory``), then its record
    (``points/<key>.json``, the marker that the point is done), each atomically."""
    record = result["record"]
    traj = result.get("trajectory")
    if traj is not None:
        run.save_trajectory(traj, f"{POINTS}/{key}/trajectory")
    with interrupts.deferred():  # a signal lands after the record, not inside it
        atomic.write_json(run.file(f"{POINTS}/{key}.json"), record)
    return record


def failure(point: SweepPoint, error: BaseException | str) -> dict[str, Any]:
    """The result of a point that raised ``error`` or was lost: status ``error``."""
    if isinstance(error, BaseException):
        text = f"{type(error).__name__}: {error}"
        detail = "".join(traceback.format_exception_only(type(error), error)).strip()
    else:
        text = detail = error
    return {"record": {**point.row(), "status": "error", "error": text, "detail": detail,
                       "success": False}}


def load_points(out: str | Path) -> dict[str, dict[str, Any]]:
    """The points stored in ``out/points`` by key (an unreadable record is left out: its point
    is computed again)."""
    folder = Path(out) / POINTS
    stored = {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            stored[path.stem] = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
    return stored


def _stop_if_signalled() -> None:
    """Raise the interrupt of a signal recorded while a write was deferred."""
    signum = interrupts.received()
    if signum is not None:
        raise Interrupted(signum)


def execute(run: RunDirectory, jobs: dict[str, Any], spec: ExecutorSpec, total: int,
            progress: bool, before_first: Callable[[], object] = lambda: None,
            worker: Callable[[Any], dict[str, Any]] = solve_point,
            store: Callable[[RunDirectory, str, dict[str, Any]], dict[str, Any]] = store,
            desc: str = "sweep") -> tuple[int, int, KeyboardInterrupt | None]:
    """Run ``jobs`` (by point key) on the executor ``spec``, storing each as it finishes;
    ``total`` points on the grid (for the bar); ``before_first`` is called once, before the
    first point is stored (the sweep's state file: a sweep that never stores a point, e.g.
    its scheduler unreachable, leaves none). Returns (computed, failed, the interrupt or
    None). A point whose solver was stopped by a signal counts as an interrupt, not a
    result. ``worker`` runs one job (default: a sweep point, :func:`solve_point`; the
    robustness suite passes its own): a picklable function of a job with a ``point``
    (``row()``) returning ``{"record", "trajectory", "interrupted"}``; ``store`` writes one
    finished job and returns its record (default: :func:`store`, into ``points/``; the
    robustness suite's optima are stored by their own); ``desc`` labels the bar."""
    attempts = dict.fromkeys(jobs, 0)
    pending = dict(jobs)
    computed = failed = 0
    bar = progress_bar(total=total, initial=total - len(jobs), desc=desc, unit="point",
                       enabled=progress)
    runner = Runner(spec)
    try:
        while pending:
            futures = {runner.executor.submit(worker, job): key
                       for key, job in pending.items()}
            for future in cf.as_completed(futures):
                key = futures[future]
                point = jobs[key].point
                try:
                    result = future.result()
                except BrokenProcessPool as exc:  # its worker died (brachium.compare.pool)
                    attempts[key] += 1
                    if attempts[key] < MAX_ATTEMPTS:
                        continue  # run again in the next round
                    if computed == 0:
                        raise BrachiumError(
                            f"a worker died {MAX_ATTEMPTS} times before any point finished "
                            f"({exc}); a script that runs a sweep on a process pool must "
                            "start it under `if __name__ == '__main__':`") from exc
                    result = failure(point, f"worker lost ({MAX_ATTEMPTS} times): {exc}")
                except cf.CancelledError as exc:
                    result = failure(point, f"cancelled: {exc}")
                except Exception as exc:  # the point's error is data; the sweep goes on
                    result = failure(point, exc)
                if result.get("interrupted"):
                    raise KeyboardInterrupt(f"point {key}: {result['record']['solver_status']}")
                if computed == 0:
                    before_first()
                record = store(run, key, result)
                pending.pop(key)
                computed += 1
                failed += record.get("status") != "ok"
                bar.update()
                bar.set_postfix(failed=failed)
                _stop_if_signalled()
    except KeyboardInterrupt as exc:
        runner.close(cancel=True)
        bar.close()
        return computed, failed, exc
    except BaseException:
        runner.close(cancel=True)
        bar.close()
        raise
    runner.close()
    bar.close()
    return computed, failed, None


__all__ = ["MAX_ATTEMPTS", "POINTS", "execute", "failure", "load_points", "store"]
