"""Delayed feedback: parameters filled with a state's past value (the exoskeleton's θ(t − δ)).

A model records each link with :meth:`ModelBuilder.delayed` (``Model.delays``: parameter index
← state index, and ``Model.delay_switch``, the parameter that selects the delayed value). The
model itself stays an ODE; whoever integrates it supplies the past values: forward simulation by
interpolating its own history (method of steps), the OCP from the grid points ``m`` steps
earlier, the RL environments from their step history. Ko et al. 2018 (eq. 13) describe the
delay; their released code has none.
"""

from __future__ import annotations

import numpy as np

from brachium.errors import ParameterError
from brachium.models.model import Model


def require_delays(model: Model) -> None:
    """Raise :class:`ParameterError` if ``model`` has no delayed feedback."""
    if not model.delays or model.delay_switch is None:
        raise ParameterError(f"model {model.name!r} has no delayed feedback (no exoskeleton) "
                             "to delay")


def fill_history(model: Model, p: np.ndarray, t: np.ndarray, t_hist: np.ndarray,
                 x_hist: np.ndarray, delay: float, period: float | None = None) -> np.ndarray:
    """Parameters ``p`` (len(t), np) with every delayed parameter set from the history.

    The value at ``t - delay`` is interpolated linearly in ``(t_hist, x_hist)``; before the
    history starts it is the first sample, or, with ``period``, the history wrapped around (a
    periodic cycle). The switch parameter is set to 1.
    """
    require_delays(model)
    p = np.array(p, dtype=float, copy=True)
    lag = np.asarray(t, dtype=float) - delay
    if period is not None:
        lag = np.where(lag < 0, lag + period, lag)
    for link in model.delays:
        column = x_hist[:, link.state]
        p[:, link.parameter] = np.interp(lag, t_hist, column, left=column[0])
    p[:, model.delay_switch] = 1.0
    return p
