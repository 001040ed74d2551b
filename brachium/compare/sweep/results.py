"""The table of a sweep: one row per stored point, the point's values first, written as
``results.csv`` and ``results.json``; and :class:`SweepResult`, what :func:`run_sweep`
returns."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from brachium.runs import RunDirectory

#: the columns every row starts with
POINT_COLUMNS = ("key", "exo_joint", "exo_gain", "exo_delay_s")


@dataclass
class SweepResult:
    """The outcome of :func:`~brachium.compare.sweep.run_sweep`: the table (one row per grid
    point, in grid order), the output directory, how many points were computed now, reused,
    or failed, and the wall time [s]."""

    out: Path
    rows: list[dict[str, Any]]
    computed: int
    reused: int
    failed: int
    wall_s: float
    interrupted: bool = False
    settings: dict[str, Any] = field(default_factory=dict)


def columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The union of the rows' keys, the point's values first."""
    seen: list[str] = []
    for row in rows:
        seen.extend(k for k in row if k not in seen and k not in POINT_COLUMNS)
    return [*POINT_COLUMNS, *seen]


def write_results(run: RunDirectory, rows: Sequence[Mapping[str, Any]]) -> None:
    """``results.csv`` (empty cells for missing values) and ``results.json`` (``columns``,
    ``rows``), each atomically."""
    cols = columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=cols, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})
    run.write_bytes("results.csv", buffer.getvalue().encode())
    run.write_json("results.json", {"columns": cols, "rows": list(rows)})


__all__ = ["POINT_COLUMNS", "SweepResult", "columns", "write_results"]
