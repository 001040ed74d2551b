"""The brachium error hierarchy.

Every error that a user can cause names the parameter, the value, the allowed range and, where
one exists, a fix. Unknown option strings list the accepted values and suggest the closest.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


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
    """A run directory cannot be used: the path is a file, its parent is not writable, or it
    holds something that is not a brachium run."""


class Interrupted(KeyboardInterrupt):
    """The run received SIGINT or SIGTERM (``signum``); raised by brachium's signal handler.

    A :class:`KeyboardInterrupt`, so code that stops on Ctrl-C stops on it too.
    """

    def __init__(self, signum: int) -> None:
        import signal

        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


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
