"""Sweep throughput on a process pool and on Dask, and the cost of a resumed rerun, as JSON
lines.

Run: ``python benchmarks/sweep.py`` (about two minutes; ``--repeats 1`` for a quick look).
The grid is the default circle (Table II arm, Hermite–Simpson, 100 intervals) with a shoulder
exoskeleton at 6 gains × 2 delays = 12 points. Each repeat runs the whole grid into a fresh
directory on ``local:2`` and on a Dask cluster of 2 single-threaded workers started on
127.0.0.1 by this script (``brachium.compare.cluster``), alternating the two so that load from
other processes hits both alike. Lines:

- ``sweep``: executor, points, median wall time [s] over the repeats (pool or cluster start,
  every solve, storing; no report) and points per minute;
- ``sweep_ratio``: Dask's points per minute over the pool's, of the medians and the median of
  the ratios of each repeat's pair of runs (robust to load drifting over the runs; target:
  >= 0.9);
- ``sweep_resume``: a rerun into a finished directory (nothing to compute), without and with
  the report (figures), median wall time [s].
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmark_common import emit, machine_info

import brachium
from brachium.compare.cluster import subprocess_cluster
from brachium.compare.sweep import run_sweep

GRID = dict(task="circle", exo_joints=("shoulder",), exo_gains=(0, 10, 25, 50, 100, 200),
            exo_delays=(0, 0.01), scheme="hermite-simpson", nodes=100, progress=False)


def timed(**kwargs) -> float:
    start = time.perf_counter()
    run_sweep(**GRID, **kwargs)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    n_points = 12
    emit(**machine_info(points=n_points, repeats=args.repeats))
    repo = str(Path(brachium.__file__).resolve().parent.parent)
    pythonpath = os.pathsep.join([repo, os.environ.get("PYTHONPATH", "")])
    walls: dict[str, list[float]] = {"local:2": [], "dask:2": []}
    with tempfile.TemporaryDirectory() as tmp, \
            subprocess_cluster(2, env={"PYTHONPATH": pythonpath}) as cluster:
        # warm the Dask workers' imports once (a pool imports afresh every run: counted)
        run_sweep(**{**GRID, "exo_gains": (0,), "exo_delays": (0,)}, report=False,
                  executor=cluster.executor, out=Path(tmp) / "warm")
        last = None
        for r in range(args.repeats):
            for name, executor in (("local:2", "local:2"), ("dask:2", cluster.executor)):
                out = Path(tmp) / f"{name.replace(':', '')}-{r}"
                walls[name].append(timed(executor=executor, out=out, report=False))
                last = out
        assert last is not None
        resume = [timed(executor="local:2", out=last, report=False)
                  for _ in range(args.repeats)]
        resume_report = [timed(executor="local:2", out=last, report=True)
                         for _ in range(args.repeats)]
    rate = {}
    for name, values in walls.items():
        wall = statistics.median(values)
        rate[name] = 60.0 * n_points / wall
        emit(benchmark="sweep", executor=name, points=n_points, wall_s=round(wall, 3),
             walls_s=[round(v, 3) for v in values], points_per_min=round(rate[name], 1))
    paired = [p / d for p, d in zip(walls["local:2"], walls["dask:2"], strict=True)]
    emit(benchmark="sweep_ratio", dask_over_pool=round(rate["dask:2"] / rate["local:2"], 3),
         paired_median=round(statistics.median(paired), 3),
         paired=[round(v, 3) for v in paired], target=0.9)
    emit(benchmark="sweep_resume", points=n_points,
         wall_s=round(statistics.median(resume), 3),
         with_report_wall_s=round(statistics.median(resume_report), 3),
         fraction_of_full_run=round(statistics.median(resume)
                                    / statistics.median(walls["local:2"]), 4))
    return 0


if __name__ == "__main__":
    sys.exit(main())
