"""Multiple shooting with fixed-step RK4 substeps (Bock & Plitt 1984).

The states are integrated at fourth order, but piecewise-constant controls approximate a
smooth optimal control at first order in u, which makes the optimum second order in h."""

from __future__ import annotations

from typing import final

import casadi as ca
import numpy as np

from brachium.errors import check_int
from brachium.models.integrators import rk4_interval
from brachium.ocp.transcriptions.base import MX, Grid, Transcription


@final
class MultipleShooting(Transcription):
    """States at the nodes, controls piecewise constant per interval; each interval integrated
    with ``substeps`` RK4 steps; the running cost integrated alongside the states."""

    name = "multiple-shooting"
    order = 2
    supports_implicit = False

    def __init__(self, intervals: int = 50, substeps: int = 4) -> None:
        super().__init__(intervals)
        self.substeps = check_int("substeps", substeps, 1, 1000)

    @property
    def hold_substeps(self) -> int:
        """Controls held over each interval, integrated with ``substeps`` RK4 steps."""
        return self.substeps

    def grid(self) -> Grid:
        n = self.intervals
        tau = np.linspace(0.0, 1.0, n + 1)
        return Grid(tau, tau[:-1], np.arange(n + 1))

    def defects_and_integrals(self, f: ca.Function, integrands: list[ca.Function], t_x: MX,
                              t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX, h: MX
                              ) -> tuple[MX, list[MX]]:
        n = self.intervals
        interval = rk4_interval(f, integrands, self.substeps)
        x_end, q = interval.map(n)(X[:, :-1], U, P_u, t_u, ca.repmat(h, 1, n))
        return X[:, 1:] - x_end, [ca.sum2(q[i, :]) for i in range(len(integrands))]

    def integral(self, L: ca.Function, t_x: MX, t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX,
                 h: MX, f: ca.Function) -> MX:
        return self.defects_and_integrals(f, [L], t_x, t_u, X, U, P_x, P_u, h)[1][0]

    def control_interpolant(self, U: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Piecewise constant over each interval."""
        # round-off guard: tau = k / n must select interval k, not k - 1
        k = np.clip(np.floor(np.asarray(tau) * self.intervals + 1e-9).astype(int), 0,
                    self.intervals - 1)
        return U[:, k]

    def __repr__(self) -> str:
        return f"MultipleShooting(intervals={self.intervals}, substeps={self.substeps})"
