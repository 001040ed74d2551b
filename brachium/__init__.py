"""brachium: an optimal-control research workbench for muscle-driven arm models.

One symbolic CasADi model per system (``brachium.models``) feeds forward simulation
(:func:`simulate`), and, in later layers, trajectory optimisation and reinforcement learning.
"""

from __future__ import annotations

from brachium import models
from brachium.errors import BrachiumError, ParameterError, UnknownOptionError
from brachium.models.excitation import SquareWave
from brachium.models.export import compile_model as compile
from brachium.models.model import Model
from brachium.models.simulate import simulate
from brachium.trajectory import Trajectory

__version__ = "0.1.0"

__all__ = [
    "BrachiumError",
    "Model",
    "ParameterError",
    "SquareWave",
    "Trajectory",
    "UnknownOptionError",
    "compile",
    "models",
    "simulate",
]
