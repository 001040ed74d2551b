"""brachium: an optimal-control research workbench for muscle-driven arm models.

One symbolic CasADi model per system (``brachium.models``) feeds forward simulation
(:func:`simulate`), compiled numeric functions (:func:`compile_model`), and the tasks
(``brachium.tasks``) that trajectory optimisation (``brachium.ocp``) and reinforcement learning
(``brachium.rl``) solve with the same cost functions.
"""

from __future__ import annotations

from brachium import models, tasks
from brachium.errors import BrachiumError, ParameterError, UnknownOptionError
from brachium.models.excitation import SquareWave
from brachium.models.export import compile_model
from brachium.models.model import Model
from brachium.models.simulate import simulate
from brachium.trajectory import Trajectory

__version__ = "0.1.0"

try:  # the environments are registered with gymnasium on import, when the rl extra is there
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - without the rl extra
    pass
else:
    from brachium.rl import register as _register

    _register()

__all__ = [
    "BrachiumError",
    "Model",
    "ParameterError",
    "SquareWave",
    "Trajectory",
    "UnknownOptionError",
    "compile_model",
    "models",
    "simulate",
    "tasks",
]
