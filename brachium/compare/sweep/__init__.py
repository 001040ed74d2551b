"""Exoskeleton sweeps: a grid over ``exo_joint`` × ``exo_gain`` × ``exo_delay`` (× model
parameters), one OCP solve per point (optionally an RL training and comparison), executed on
any ``concurrent.futures.Executor`` (a local process pool or a Dask cluster).

Each job is plain data (a :class:`~brachium.tasks.TaskSpec` and numbers): the worker rebuilds
the task and its CasADi functions itself. The main process writes every finished point
atomically (``points/<key>.json``, its trajectory beside it) as soon as it arrives, so a rerun
into the same directory skips what is stored, a failing point is recorded with its error
(solver failure, exception, lost worker) while the sweep goes on, and Ctrl-C leaves every
finished point on disk.

- :mod:`.design`: the grid (:class:`SweepPoint`, :func:`grid`) and its checks;
- :mod:`.worker`: one point in a worker process (:class:`PointJob`, :func:`solve_point`);
- :mod:`.execution`: the executor loop, storing, failures and retries;
- :mod:`.results`: the table (``results.csv``, ``results.json``) and :class:`SweepResult`;
- :mod:`.run`: :func:`run_sweep`, which puts them together in one run directory.

Layout of the output directory (a resumable :mod:`brachium.runs` directory)::

    summary.json           the run: command, run id, complete/interrupted, point counts
    sweep.json             the settings (a rerun must match them) and the grid
    points/<key>.json      one finished point: its values, status, error and metrics
    points/<key>/          its OCP trajectory (trajectory.npz + .json)
    results.csv, results.json, figures/*.png, report.md, report.html
"""

from __future__ import annotations

from brachium.compare.sweep.design import (
    DEFAULT_DELAYS,
    DEFAULT_GAINS,
    SWEEP_TASKS,
    SweepPoint,
    gains_by_joint,
    grid,
)
from brachium.compare.sweep.execution import MAX_ATTEMPTS, load_points
from brachium.compare.sweep.results import SweepResult, columns, write_results
from brachium.compare.sweep.run import SETTINGS_FILE, SweepSettings, run_sweep
from brachium.compare.sweep.worker import PointJob, RLSettings, solve_point

__all__ = ["DEFAULT_DELAYS", "DEFAULT_GAINS", "MAX_ATTEMPTS", "SETTINGS_FILE", "SWEEP_TASKS",
           "PointJob", "RLSettings", "SweepPoint", "SweepResult", "SweepSettings", "columns",
           "gains_by_joint", "grid", "load_points", "run_sweep", "solve_point",
           "write_results"]
