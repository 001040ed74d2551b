"""Hermite–Simpson collocation, separated form (Betts 2010, §4.6; Kelly 2017 SIAM Rev 59:849).
Fourth order in the states."""

from __future__ import annotations

from typing import final

import casadi as ca
import numpy as np

from brachium.errors import check_choice
from brachium.ocp.transcriptions.base import MX, Grid, Transcription

#: ``free``: the midpoint controls are variables of their own (the default); ``linear``: each is
#: the mean of its interval's node controls (OpenSim Moco's default,
#: ``interpolate_control_mesh_interior_points``)
MIDPOINT_CONTROLS = ("free", "linear")


@final
class HermiteSimpson(Transcription):
    """States and controls at nodes and interval midpoints (2N + 1 points);
    midpoint ``x_m = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1})`` and Simpson's rule
    ``x_{k+1} = x_k + h/6 (f_k + 4 f_m + f_{k+1})``; running cost by Simpson's rule.

    ``midpoint_controls``: ``free`` (default) or ``linear``, which ties each midpoint control to
    the mean of its interval's node controls, ``u_m = (u_k + u_{k+1})/2``, as OpenSim Moco does
    by default. With a pure effort cost the two differ: a free midpoint lets the excitation
    alternate between nodes and midpoints (docs/performance.md, "Moco comparison").
    """

    name = "hermite-simpson"
    order = 4

    def __init__(self, intervals: int = 50, midpoint_controls: str = "free") -> None:
        super().__init__(intervals)
        self.midpoint_controls = check_choice("midpoint_controls", midpoint_controls,
                                              MIDPOINT_CONTROLS)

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

    def control_constraints(self, U: MX) -> MX:
        """``u_m - (u_k + u_{k+1})/2`` for ``linear`` midpoint controls, else none."""
        if self.midpoint_controls == "free":
            return MX(0, 1)
        n = 2 * self.intervals
        return U[:, 1:n:2] - (U[:, 0:n:2] + U[:, 2:n + 1:2]) / 2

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

    def __repr__(self) -> str:
        if self.midpoint_controls == "free":
            return super().__repr__()
        return (f"{type(self).__name__}(intervals={self.intervals}, "
                f"midpoint_controls={self.midpoint_controls!r})")
