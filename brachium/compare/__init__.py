"""Comparison: RL-against-optimum reports and exoskeleton sweeps on a process pool or a Dask
cluster, every Trajectory scored by the one scoring path
(:func:`brachium.tasks.metrics.trajectory_metrics`).

- :mod:`~brachium.compare.run`: :func:`compare` (the ``brachium compare`` command:
  :mod:`brachium.cli.compare`), scored and written by :mod:`~brachium.compare.report`.
- :mod:`~brachium.compare.sweep`: :func:`run_sweep` (``brachium sweep``:
  :mod:`brachium.cli.sweep`), its report in :mod:`~brachium.compare.sweep_report`.
- :mod:`~brachium.compare.teacher`: OCP solutions as demonstrations for RL.
"""

from __future__ import annotations

from brachium.compare.report import Comparison, score
from brachium.compare.run import compare
from brachium.compare.sweep import SweepResult, run_sweep

__all__ = ["Comparison", "SweepResult", "compare", "run_sweep", "score"]
