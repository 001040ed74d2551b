"""Trajectory optimisation by direct transcription with Ipopt.

``solve(task, scheme)`` turns a :class:`brachium.tasks.Task` and a :class:`Transcription` into
an NLP (grids, guesses, defects, the tasks' cost terms by the scheme's quadrature) and returns a
:class:`Solution`.
"""

from __future__ import annotations

from brachium.ocp.problem import solve
from brachium.ocp.solution import Solution, SolverOptions
from brachium.ocp.transcriptions import (
    SCHEMES,
    HermiteSimpson,
    MultipleShooting,
    Radau,
    Transcription,
    Trapezoidal,
    transcription,
)

__all__ = ["SCHEMES", "HermiteSimpson", "MultipleShooting", "Radau", "Solution",
           "SolverOptions", "Transcription", "Trapezoidal", "solve", "transcription"]
