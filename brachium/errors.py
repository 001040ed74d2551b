"""The brachium error hierarchy.

Every error that a user can cause names the parameter, the value, the allowed range and, where
one exists, a fix. Unknown option strings list the accepted values and suggest the closest.
"""

from __future__ import annotations

import difflib
import importlib
import math
import numbers
from collections.abc import Iterable
from types import ModuleType


class BrachiumError(Exception):
    """Base class of every error raised by brachium on purpose."""


class ParameterError(BrachiumError, ValueError):
    """A numeric parameter lies outside its allowed range."""


class UnknownOptionError(BrachiumError, ValueError):
    """An option string (curve family, case name, model name, ...) is not one of the accepted."""


class SolverError(BrachiumError, RuntimeError):
    """A numerical solver or integrator failed."""


class MissingExtraError(BrachiumError, ImportError):
    """An optional engine is not installed."""


class TrajectoryFileError(BrachiumError, ValueError):
    """A saved Trajectory cannot be read: missing, damaged, mismatched or of an unknown format.

    The message names the file.
    """


class OutputDirectoryError(BrachiumError, ValueError):
    """A run directory cannot be used: the path is a file, its parent is not writable, it holds
    something that is not a brachium run, or a run of another command or other settings. The
    one error type for an unusable or occupied ``--out`` of every command."""


class RunFileError(BrachiumError, ValueError):
    """A file a command reads from a run directory is missing, damaged or not the one its
    manifest records. The message names the file."""


class Interrupted(KeyboardInterrupt):
    """The run received SIGINT or SIGTERM (``signum``); raised by brachium's signal handler.

    A :class:`KeyboardInterrupt`, so code that stops on Ctrl-C stops on it too.
    """

    def __init__(self, signum: int) -> None:
        import signal

        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    def __reduce__(self) -> tuple:  # pickled by its signal, not its message (pool workers)
        return type(self), (self.signum,), self.__dict__


def unknown_option(kind: str, value: object, accepted: Iterable[str]) -> UnknownOptionError:
    """Build the error for an unknown option string, with a "did you mean" suggestion."""
    accepted = sorted(accepted)
    message = f"unknown {kind} {value!r}; accepted: {', '.join(accepted)}"
    close = difflib.get_close_matches(str(value), accepted, n=1)
    if close:
        message += f". Did you mean {close[0]!r}?"
    return UnknownOptionError(message)


def check_choice(kind: str, value: str, accepted: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``accepted``, else raise :class:`UnknownOptionError`."""
    accepted = tuple(accepted)
    if value not in accepted:
        raise unknown_option(kind, value, accepted)
    return value


def check_positive(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise :class:`ParameterError`."""
    value = float(value)
    if not value > 0 or value == float("inf"):
        suffix = f" {unit}" if unit else ""
        raise ParameterError(f"{name} must be positive and finite, got {value}{suffix}")
    return value


def check_range(name: str, value: float, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as a float if ``low <= value <= high``, else raise ParameterError."""
    value = float(value)
    if not low <= value <= high:
        suffix = f" {unit}" if unit else ""
        raise ParameterError(
            f"{name} must lie in [{low}, {high}]{suffix}, got {value}{suffix}"
        )
    return value


def check_int(name: str, value: object, low: int | None = None, high: int | None = None
              ) -> int:
    """Return ``value`` as an int if it is a whole number (not a bool) in ``[low, high]``
    (either bound may be None: unbounded), else raise :class:`ParameterError`."""
    whole = (isinstance(value, numbers.Integral) and not isinstance(value, bool)) or (
        isinstance(value, numbers.Real) and not isinstance(value, bool)
        and math.isfinite(float(value)) and float(value).is_integer())
    in_range = whole and (low is None or int(value) >= low) and (high is None
                                                                 or int(value) <= high)
    if not in_range:
        if low is not None and high is not None:
            wanted = f"an integer in [{low}, {high}]"
        elif low is not None:
            wanted = f"an integer >= {low}"
        elif high is not None:
            wanted = f"an integer <= {high}"
        else:
            wanted = "an integer"
        raise ParameterError(f"{name} must be {wanted}, got {value!r}")
    return int(value)


#: extra of pyproject.toml -> what it is for, in the missing-extra message
EXTRAS = {"rl": "reinforcement learning (gymnasium, stable-baselines3, torch)",
          "validate": "validation against OpenSim and MuJoCo",
          "distributed": "Dask executors"}


def require_extra(module: str, extra: str, *, feature: str = "") -> ModuleType:
    """Import and return ``module``; raise :class:`MissingExtraError` naming the install
    command of ``extra`` (``pip install 'brachium[extra]'``) if it, or a module it needs, is not
    installed. ``feature`` says what needed it (``"brachium train"``)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        what = feature or f"importing {module}"
        raise MissingExtraError(
            f"{what} needs the {extra!r} extra ({EXTRAS.get(extra, extra)}), which is not "
            f"installed (no module named {exc.name!r}): pip install 'brachium[{extra}]'"
        ) from exc
