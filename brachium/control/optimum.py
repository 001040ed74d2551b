"""The open-loop optimum on the environments' control grid.

:func:`grid_optimum` transcribes a task by multiple shooting with one interval per control
step and the environment's RK4 substeps, which is exactly the plant's integrator
(:mod:`brachium.rl.step`): replayed open loop on the nominal plant it reproduces itself to the
solver's tolerance, and it is the optimum a feedback controller on the same grid can reach.
"""

from __future__ import annotations

from brachium.models.stepping import safe_rk4_substeps
from brachium.ocp.solution import Solution, SolverOptions
from brachium.tasks import Task
from brachium.trajectory import Trajectory


def grid_substeps(task: Task, control_dt: float) -> int:
    """The environments' RK4 substeps per control interval of ``task``'s model (its safe
    step, :func:`brachium.models.stepping.safe_rk4_substeps`)."""
    return int(safe_rk4_substeps(task.model, control_dt))


def grid_optimum(task: Task, control_dt: float = 0.01, *,
                 guess: Trajectory | str = "task",
                 options: SolverOptions | None = None) -> Solution:
    """The optimum of ``task`` with piecewise-constant excitations on the control grid of
    ``control_dt`` [s] (multiple shooting, the environment's substeps)."""
    from brachium import ocp

    n = int(round(task.duration / control_dt))
    scheme = ocp.transcription("multiple-shooting", n,
                               substeps=grid_substeps(task, control_dt))
    return ocp.solve(task, scheme, guess=guess, options=options)


__all__ = ["grid_optimum", "grid_substeps"]
