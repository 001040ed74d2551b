"""Hermite–Simpson collocation, separated form (Betts 2010, §4.6; Kelly 2017 SIAM Rev 59:849).
Fourth order in the states."""

from __future__ import annotations

from typing import final

import casadi as ca
import numpy as np

from brachium.ocp.transcriptions.base import MX, Grid, Transcription


@final
class HermiteSimpson(Transcription):
    """States and controls at nodes and interval midpoints (2N + 1 points);
    midpoint ``x_m = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1})`` and Simpson's rule
    ``x_{k+1} = x_k + h/6 (f_k + 4 f_m + f_{k+1})``; running cost by Simpson's rule."""

    name = "hermite-simpson"
    order = 4

    def grid(self) -> Grid:
        tau = np.linspace(0.0, 1.0, 2 * self.intervals + 1)
        return Grid(tau, tau, np.arange(0, 2 * self.intervals + 1, 2))

    def collocation_defects(self, F: MX, X: MX, h: MX) -> MX:
        n = 2 * self.intervals
        xk, xm, xk1 = X[:, 0:n:2], X[:, 1:n:2], X[:, 2:n + 1:2]
        fk, fm, fk1 = F[:, 0:n:2], F[:, 1:n:2], F[:, 2:n + 1:2]
        mid = xm - (xk + xk1) / 2 - h / 8 * (fk - fk1)
        simpson = xk1 - xk - h / 6 * (fk + 4 * fm + fk1)
        return ca.horzcat(mid, simpson)

    def control_interpolant(self, U: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Quadratic through u_k, u_m, u_{k+1} on each interval (the scheme's interpolant)."""
        n = self.intervals
        k = np.clip(np.floor(np.asarray(tau) * n).astype(int), 0, n - 1)
        s = np.asarray(tau) * n - k  # in [0, 1]
        u0, um, u1 = U[:, 2 * k], U[:, 2 * k + 1], U[:, 2 * k + 2]
        return (u0 * (2 * (s - 0.5) * (s - 1)) + um * (-4 * s * (s - 1))
                + u1 * (2 * s * (s - 0.5)))

    def integral(self, L: ca.Function, t_x: MX, t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX,
                 h: MX, f: ca.Function) -> MX:
        values = L.map(X.shape[1])(t_x, X, U, P_x)
        n = 2 * self.intervals
        return h / 6 * (ca.sum2(values[0:n:2]) + 4 * ca.sum2(values[1:n:2])
                        + ca.sum2(values[2:n + 1:2]))
