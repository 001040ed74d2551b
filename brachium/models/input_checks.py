"""The inputs of the compiled models: :func:`fill` refuses a wrong size, and the checked mode
refuses non-finite inputs and controls outside their bounds, naming the entry (see
:func:`brachium.models.compiled.compile_model`, ``checked``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.models.model import Model

__all__ = ["BOUND_TOLERANCE", "bad_inputs", "fill", "input_flag", "refuse"]

#: Controls may exceed their bounds by this much [control units] (as in ``simulate``).
BOUND_TOLERANCE = 1e-12
_BIG = float(np.finfo(float).max)


def fill(buf: np.ndarray, value: Any, what: str, model: Model) -> None:
    """Copy ``value`` into ``buf`` or raise ParameterError naming the expected size.

    ``what`` is ``"x"``, ``"u"`` or ``"p"`` (``x0`` for rollouts).
    """
    if type(value) is np.ndarray and value.shape == buf.shape:  # fast path
        buf[:] = value
        return
    a = np.asarray(value, dtype=float)
    if a.size != buf.size:
        names = {"x": model.states, "x0": model.states, "u": model.controls,
                 "p": model.parameters}[what]
        raise ParameterError(
            f"{what} of model {model.name!r} must have {buf.size} entries "
            f"({', '.join(names)}), got {a.size} (shape {a.shape})"
        )
    buf[:] = a.reshape(-1)


def input_flag(model: Model, x: ca.SX, u: ca.SX, p: ca.SX) -> ca.SX:
    """Number of bad inputs: non-finite entries of x, u, p and controls outside their bounds.

    Computed inside the compiled function (a few comparisons, nothing next to the dynamics),
    so that the checked mode costs one Python test of the result. ``!(|v| <= max)`` is true for
    ±inf and NaN; ``!(u >= lb)`` is true below the bound and for NaN.
    """
    terms = [ca.logic_not(ca.fabs(v) <= _BIG) for v in ca.vertsplit(ca.vertcat(x, p))]
    for i, ui in enumerate(ca.vertsplit(u)):
        lo, hi = float(model.u_lb[i]), float(model.u_ub[i])
        terms.append(ca.logic_not(ca.fabs(ui) <= _BIG))
        if np.isfinite(lo):
            terms.append(ui < lo - BOUND_TOLERANCE)
        if np.isfinite(hi):
            terms.append(ui > hi + BOUND_TOLERANCE)
    return ca.sum1(ca.vertcat(*terms)) if terms else ca.SX(0)


def bad_inputs(model: Model, checks: Sequence[tuple[str, np.ndarray]]) -> str | None:
    """The first bad value among ``(what, array)`` pairs (``x``, ``u``, ``p``, ``x0``, ``U``,
    ``X``, ``P``; rows are instances or steps), described for an error message, or None."""
    names = {"x": model.states, "x0": model.states, "X": model.states, "u": model.controls,
             "U": model.controls, "p": model.parameters, "P": model.parameters}
    for what, value in checks:
        a = np.asarray(value, dtype=float)
        if a.size == 0:
            continue
        flat = a.reshape(-1, a.shape[-1]) if a.ndim else a.reshape(1, 1)
        bad = ~np.isfinite(flat)
        if what in ("u", "U"):
            with np.errstate(invalid="ignore"):
                bad |= (flat < model.u_lb - BOUND_TOLERANCE) | (flat > model.u_ub + BOUND_TOLERANCE)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            where = f"{what}[{row}, {col}]" if a.ndim == 2 else f"{what}[{col}]"
            value_s = repr(float(flat[row, col]))
            name = names[what][col]
            if np.isfinite(flat[row, col]):
                return (f"{where} ({name}) = {value_s} is outside its bounds "
                        f"[{model.u_lb[col]:g}, {model.u_ub[col]:g}] of model {model.name!r}")
            return f"{where} ({name}) = {value_s} is not finite"
    return None


def refuse(model: Model, checks: Sequence[tuple[str, np.ndarray]]) -> None:
    """Raise ParameterError naming the first bad value of ``checks``, if any."""
    fine = True
    for what, value in checks:  # the quick test first: comparisons are False for NaN
        if what in ("u", "U"):
            fine = fine and bool(np.all((value >= model.u_lb - BOUND_TOLERANCE)
                                        & (value <= model.u_ub + BOUND_TOLERANCE)))
            if not (np.isfinite(model.u_lb).all() and np.isfinite(model.u_ub).all()):
                fine = fine and bool(np.isfinite(value).all())
        else:
            fine = fine and bool(np.isfinite(value).all())
    if fine:
        return
    reason = bad_inputs(model, checks)
    if reason is not None:
        raise ParameterError(f"{reason} (pass checked=False to compile_model to skip the "
                             "checks)")
