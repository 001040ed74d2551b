"""``progress.csv`` of a training run: every attempt's logged rows, each exactly once.

Each session of a run (attempt 1, 2, ...: the first start and every resume) logs SB3's
records through :class:`JsonLines` into ``attempts/<attempt>.jsonl``, one JSON object per
dump, appended and flushed line by line: a file that only grows, so a session ended by SIGINT,
SIGTERM or SIGKILL keeps every row it logged (a line cut by SIGKILL is dropped on reading).
:func:`rebuild_progress` writes ``progress.csv`` from every attempt's file at once (atomically:
the union of the columns, an ``attempt`` column first), at the start and at the end of every
session, so the rows of earlier attempts are never lost nor repeated, whatever ended them.

Rows an attempt logged after its last checkpoint stay in the history: the resumed attempt
starts again from that checkpoint, so ``time/total_timesteps`` can repeat across attempts
(the ``attempt`` column tells them apart).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from brachium.atomic import write_file

#: directory of the per-attempt logs in a run
ATTEMPTS = "attempts"
PROGRESS = "progress.csv"


def attempt_log(out: Path, attempt: int) -> Path:
    """The log file of ``attempt`` (1, 2, ...) of the run directory ``out``."""
    return out / ATTEMPTS / f"{attempt:03d}.jsonl"


def attempts(out: Path) -> list[int]:
    """The attempts that have a log in ``out``, in order."""
    found = []
    for path in (out / ATTEMPTS).glob("*.jsonl"):
        if path.stem.isdigit():
            found.append(int(path.stem))
    return sorted(found)


def next_attempt(out: Path) -> int:
    """The number of the attempt about to start in ``out`` (1 for a new run)."""
    done = attempts(out)
    return done[-1] + 1 if done else 1


def _cell(value: Any) -> Any:
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def json_lines(path: Path) -> Any:
    """An SB3 ``KVWriter`` that appends every dump to ``path`` as one JSON line (flushed), the
    keys SB3's CSV format would write (``exclude="csv"`` honoured)."""
    from stable_baselines3.common.logger import KVWriter

    class JsonLines(KVWriter):
        """SB3 log records as JSON lines in an append-only file."""

        def __init__(self) -> None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.file = path.open("a", encoding="utf-8")

        def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any],
                  step: int = 0) -> None:
            row = {k: _cell(v) for k, v in key_values.items()
                   if not (key_excluded.get(k) and "csv" in key_excluded[k])}
            self.file.write(json.dumps(row, allow_nan=True) + "\n")
            self.file.flush()

        def close(self) -> None:
            self.file.close()

    return JsonLines()


def logger(out: Path, attempt: int) -> Any:
    """The SB3 logger of ``attempt``: its records appended to :func:`attempt_log`."""
    from stable_baselines3.common.logger import Logger

    return Logger(str(out), [json_lines(attempt_log(out, attempt))])


def read_attempt(path: Path) -> list[dict[str, Any]]:
    """The rows of one attempt's log (a last line cut by SIGKILL left out)."""
    rows = []
    with path.open(encoding="utf-8") as f:
        for line in f:
            if not line.endswith("\n"):
                break  # cut in the middle of writing
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict):
                rows.append(row)
    return rows


def rebuild_progress(out: Path) -> int:
    """Write ``out/progress.csv`` from every attempt's log (atomically); return its rows."""
    fields = ["attempt"]
    rows = []
    for attempt in attempts(out):
        for row in read_attempt(attempt_log(out, attempt)):
            fields += [k for k in row if k not in fields]
            rows.append({"attempt": attempt, **row})
    if not rows:
        return 0
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    write_file(out / PROGRESS, text.getvalue().encode())
    return len(rows)


def read_progress(out: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``out/progress.csv`` as float arrays (NaN where empty)."""
    path = Path(out) / PROGRESS
    if not path.exists() or not path.stat().st_size:
        return {}
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    keys = rows[0].keys() if rows else []

    def number(text: str | None) -> float:
        try:
            return float(text) if text not in (None, "") else math.nan
        except ValueError:
            return math.nan

    return {k: np.array([number(r.get(k)) for r in rows]) for k in keys}


__all__ = ["ATTEMPTS", "PROGRESS", "attempt_log", "attempts", "json_lines",
           "logger", "next_attempt", "read_attempt", "read_progress", "rebuild_progress"]
