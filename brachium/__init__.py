"""brachium: an optimal-control research workbench for muscle-driven arm models.

One symbolic CasADi model per system (``brachium.models``) feeds forward simulation
(:func:`simulate`), compiled numeric functions (:func:`compile_model`), and the tasks
(``brachium.tasks``) that trajectory optimisation (``brachium.ocp``) and reinforcement learning
(``brachium.rl``) solve with the same cost functions.

The names below are imported on first use (PEP 562), so that ``import brachium.cli`` is quick
and the commands install their signal handlers before CasADi, NumPy and SciPy load.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

try:  # the installed distribution's version: pyproject.toml is the one source of truth
    from importlib.metadata import PackageNotFoundError, version

    __version__ = version("brachium")
except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
    __version__ = "0+unknown"

#: public name -> (module, attribute); attribute None: the module itself
_LAZY: dict[str, tuple[str, str | None]] = {
    "BrachiumError": ("brachium.errors", "BrachiumError"),
    "Model": ("brachium.models.model", "Model"),
    "ParameterError": ("brachium.errors", "ParameterError"),
    "SquareWave": ("brachium.models.excitation", "SquareWave"),
    "Trajectory": ("brachium.trajectory", "Trajectory"),
    "UnknownOptionError": ("brachium.errors", "UnknownOptionError"),
    "compile_model": ("brachium.models.export", "compile_model"),
    "models": ("brachium.models", None),
    "simulate": ("brachium.models.simulate", "simulate"),
    "tasks": ("brachium.tasks", None),
}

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

if TYPE_CHECKING:
    from brachium import models, tasks
    from brachium.errors import BrachiumError, ParameterError, UnknownOptionError
    from brachium.models.excitation import SquareWave
    from brachium.models.export import compile_model
    from brachium.models.model import Model
    from brachium.models.simulate import simulate
    from brachium.trajectory import Trajectory


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'brachium' has no attribute {name!r}") from None
    value = importlib.import_module(module)
    if attribute is not None:
        value = getattr(value, attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
