"""The transcription interface: how a continuous problem becomes NLP variables and defects.

A transcription lays out state and control points on the normalised time [0, 1] (its
:class:`Grid`), writes the dynamics defects between them, and integrates a running cost. Time
enters only through the interval length ``h`` (an expression when the final time is free).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np

from brachium.errors import check_int

MX = ca.MX  # mapped SX functions inside an MX graph: the NLP and its Hessian build fast


@dataclass(frozen=True)
class Grid:
    """Where a scheme places its variables, in normalised time τ = t / T.

    ``tau_x``: the state points (the first is t = 0, the last t = T); ``tau_u``: the control
    points; ``nodes``: indices into ``tau_x`` of the mesh nodes (interval ends).
    """

    tau_x: np.ndarray
    tau_u: np.ndarray
    nodes: np.ndarray

    @property
    def equally_spaced(self) -> bool:
        """Whether the state points are equally spaced (what a delay of m points needs)."""
        steps = np.diff(self.tau_x)
        return bool(len(steps)) and bool(np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12))

    @property
    def controls_on_states(self) -> np.ndarray | None:
        """For each control point, the index of the state point at the same time; None if
        some control point lies between state points."""
        k = np.searchsorted(self.tau_x, self.tau_u)
        k = np.clip(k, 0, len(self.tau_x) - 1)
        if not np.allclose(self.tau_x[k], self.tau_u, rtol=0, atol=1e-12):
            return None
        return k


class Transcription(ABC):
    """A direct transcription with ``intervals`` mesh intervals of equal length."""

    name: str
    #: order of accuracy of the state trajectory the scheme declares (tests measure it)
    order: int

    def __init__(self, intervals: int = 50) -> None:
        self.intervals = check_int("intervals", intervals, 1, 100000)

    @abstractmethod
    def grid(self) -> Grid:
        """The layout of state and control points."""

    #: False for schemes that integrate the dynamics themselves (no implicit form)
    supports_implicit: bool = True

    def derivative_inputs(self, X: MX, U: MX, P_x: MX, P_u: MX) -> tuple[MX, MX, MX]:
        """The (x, u, p) columns at which the scheme needs the state derivative. Default: every
        state point, whose controls and parameters are ``U`` and ``P_x``."""
        return X, U, P_x

    def collocation_defects(self, F: MX, X: MX, h: MX) -> MX:
        """Defects from the state derivatives ``F`` at :meth:`derivative_inputs`' columns."""
        raise NotImplementedError(f"{self.name} has no collocation form")

    def defects(self, f: ca.Function, X: MX, U: MX, P_x: MX, P_u: MX, h: MX) -> MX:
        """Dynamics defects (nx rows) that must vanish; ``f(x, u, p) -> xdot``."""
        xd, ud, pd = self.derivative_inputs(X, U, P_x, P_u)
        return self.collocation_defects(f.map(xd.shape[1])(xd, ud, pd), X, h)

    @abstractmethod
    def integral(self, L: ca.Function, t_x: MX, t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX,
                 h: MX, f: ca.Function) -> MX:
        """∫ L(t, x, u, p) dt over [0, T] by the scheme's quadrature."""

    def defects_and_integrals(self, f: ca.Function, integrands: list[ca.Function], t_x: MX,
                              t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX, h: MX
                              ) -> tuple[MX, list[MX]]:
        """The defects and every running cost at once (schemes that integrate the dynamics
        themselves share one integration between them)."""
        return (self.defects(f, X, U, P_x, P_u, h),
                [self.integral(L, t_x, t_u, X, U, P_x, P_u, h, f) for L in integrands])

    def control_rate(self, U: MX, t_u: MX) -> MX:
        """∫ |du/dt|² dt from consecutive control samples (finite differences)."""
        if U.shape[1] < 2:
            return MX(0)
        du = U[:, 1:] - U[:, :-1]
        dt = t_u[:, 1:] - t_u[:, :-1]
        return ca.sum2(ca.sum1(du**2) / dt)

    def control_constraints(self, U: MX) -> MX:
        """Equalities (an expression that must vanish) the scheme imposes on its control
        samples. Default: none."""
        return MX(0, 1)

    @property
    def hold_substeps(self) -> int | None:
        """The RK4 substeps per interval when the scheme holds each control over its interval
        and integrates by RK4 (the scoring path then integrates the running costs the same
        way, :func:`brachium.tasks.metrics.held_integrals`); None (default): the controls are
        interpolated."""
        return None

    def control_interpolant(self, U: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The scheme's own control interpolant (nu, len(tau)) at normalised times ``tau``,
        from the control samples U (nu, len(tau_u)). Default: piecewise linear."""
        grid = self.grid()
        return np.vstack([np.interp(tau, grid.tau_u, row) for row in U])

    def controls_at_states(self, U: np.ndarray) -> np.ndarray:
        """Control values (nu, len(tau_x)) at the state points, for the output Trajectory."""
        return self.control_interpolant(U, self.grid().tau_x)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(intervals={self.intervals})"
