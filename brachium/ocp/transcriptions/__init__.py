"""Direct transcriptions: trapezoidal, Hermite–Simpson, Radau (degree 1–9), multiple shooting."""

from __future__ import annotations

from brachium.errors import ParameterError, check_choice
from brachium.ocp.transcriptions.base import Grid, Transcription
from brachium.ocp.transcriptions.hermite_simpson import HermiteSimpson
from brachium.ocp.transcriptions.radau import Radau
from brachium.ocp.transcriptions.shooting import MultipleShooting
from brachium.ocp.transcriptions.trapezoidal import Trapezoidal

SCHEMES = ("trapezoidal", "hermite-simpson", "radau", "multiple-shooting")


def transcription(scheme: str, intervals: int, degree: int = 3,
                  substeps: int = 4, midpoint_controls: str = "free") -> Transcription:
    """The named scheme with ``intervals`` mesh intervals (``radau-D`` selects degree D;
    ``midpoint_controls``, ``free`` or ``linear``, is Hermite–Simpson's only)."""
    if midpoint_controls != "free" and scheme != "hermite-simpson":
        raise ParameterError(f"midpoint_controls={midpoint_controls!r} is an option of "
                             f"hermite-simpson only, not of {scheme!r} (use 'free')")
    if scheme.startswith("radau-") and scheme[6:].isdigit():
        return Radau(intervals, int(scheme[6:]))
    check_choice("transcription scheme", scheme, SCHEMES)
    if scheme == "trapezoidal":
        return Trapezoidal(intervals)
    if scheme == "hermite-simpson":
        return HermiteSimpson(intervals, midpoint_controls)
    if scheme == "radau":
        return Radau(intervals, degree)
    return MultipleShooting(intervals, substeps)


__all__ = ["SCHEMES", "Grid", "HermiteSimpson", "MultipleShooting", "Radau", "Transcription",
           "Trapezoidal", "transcription"]
