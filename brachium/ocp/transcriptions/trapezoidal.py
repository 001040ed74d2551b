"""Trapezoidal collocation (Betts 2010, §4.6): second order."""

from __future__ import annotations

from typing import final

import casadi as ca
import numpy as np

from brachium.ocp.transcriptions.base import MX, Grid, Transcription


@final
class Trapezoidal(Transcription):
    """States and controls at the nodes; ``x_{k+1} = x_k + h/2 (f_k + f_{k+1})``; controls
    piecewise linear; running cost by the trapezoidal rule."""

    name = "trapezoidal"
    order = 2

    def grid(self) -> Grid:
        tau = np.linspace(0.0, 1.0, self.intervals + 1)
        return Grid(tau, tau, np.arange(self.intervals + 1))

    def collocation_defects(self, F: MX, X: MX, h: MX) -> MX:
        return X[:, 1:] - X[:, :-1] - h / 2 * (F[:, :-1] + F[:, 1:])

    def integral(self, L: ca.Function, t_x: MX, t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX,
                 h: MX, f: ca.Function) -> MX:
        values = L.map(X.shape[1])(t_x, X, U, P_x)
        return h / 2 * (ca.sum2(values) * 2 - values[0] - values[-1])
