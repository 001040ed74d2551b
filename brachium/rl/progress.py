"""``progress.csv`` of a training run: SB3's CSV logger, one file across resumed sessions.

A resumed session's logger starts a new file; :func:`merge_progress` appends it to the earlier
sessions' rows (moved aside as ``progress.prev.csv`` when the session started), taking the union
of the columns. :func:`read_progress` reads the columns as float arrays.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from brachium.atomic import write_file

PREVIOUS = "progress.prev.csv"


def set_aside(out: Path) -> None:
    """Move ``out/progress.csv`` of the earlier sessions to ``progress.prev.csv`` (before a
    resumed session's logger opens a new one)."""
    if (out / "progress.csv").exists():
        (out / "progress.csv").replace(out / PREVIOUS)


def merge_progress(out: Path) -> None:
    """Append this session's progress.csv to the earlier sessions' (progress.prev.csv)."""
    prev, cur = out / PREVIOUS, out / "progress.csv"
    if not prev.exists():
        return
    rows, fields = [], []
    for path in (prev, cur):
        if path.exists() and path.stat().st_size:
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                fields += [k for k in reader.fieldnames or [] if k not in fields]
                rows += list(reader)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    write_file(cur, text.getvalue().encode())
    prev.unlink()


def read_progress(out: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``out/progress.csv`` as float arrays (NaN where empty)."""
    path = Path(out) / "progress.csv"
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


__all__ = ["merge_progress", "read_progress", "set_aside"]
