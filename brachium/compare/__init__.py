"""Comparison: RL-against-optimum reports and exoskeleton sweeps on a process pool or a Dask
cluster, every Trajectory scored by the one scoring path
(:func:`brachium.tasks.metrics.trajectory_metrics`).

- :mod:`~brachium.compare.run`: :func:`compare` (and ``run_compare`` /
  ``add_compare_arguments`` for the ``brachium compare`` command).
- :mod:`~brachium.compare.sweep`: :func:`run_sweep` (and ``add_sweep_arguments`` for
  ``brachium sweep``).
"""

from __future__ import annotations

from brachium.compare.report import Comparison, score
from brachium.compare.run import add_compare_arguments, compare, run_compare
from brachium.compare.sweep import SweepResult, add_sweep_arguments, run_sweep

__all__ = ["Comparison", "SweepResult", "add_compare_arguments",
           "add_sweep_arguments", "compare", "run_compare", "run_sweep", "score"]
