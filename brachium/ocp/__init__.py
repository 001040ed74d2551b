"""Trajectory optimisation by direct transcription with Ipopt."""

from __future__ import annotations

from brachium.ocp import costs
from brachium.ocp.problem import solve
from brachium.ocp.solution import Solution, SolverOptions
from brachium.ocp.task import TASKS, Task, circle, point_to_point, reach
from brachium.ocp.transcriptions import (
    SCHEMES,
    HermiteSimpson,
    MultipleShooting,
    Radau,
    Transcription,
    Trapezoidal,
    transcription,
)

__all__ = ["SCHEMES", "TASKS", "HermiteSimpson", "MultipleShooting", "Radau", "Solution",
           "SolverOptions", "Task", "Transcription", "Trapezoidal", "circle", "costs",
           "point_to_point", "reach", "solve", "transcription"]
