"""Legendre–Gauss–Radau orthogonal collocation of degree 1–9 (Garg et al. 2010, Automatica
46:1843). Degree 1 is implicit Euler; degree d is of order 2d - 1 at the mesh nodes."""

from __future__ import annotations

from typing import final

import casadi as ca
import numpy as np

from brachium.errors import check_int
from brachium.ocp.transcriptions.base import MX, Grid, Transcription


def radau_matrices(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radau points τ_1..τ_d (τ_d = 1), the differentiation matrix C (d+1, d) with
    ``dx/dτ(τ_j) = Σ_r C[r, j-1] x_r`` on the points [0, τ_1..τ_d], and quadrature weights B."""
    tau = np.array(ca.collocation_points(degree, "radau"))
    points = np.concatenate([[0.0], tau])
    C = np.zeros((degree + 1, degree))
    B = np.zeros(degree)
    for r in range(degree + 1):
        basis = np.poly1d([1.0])
        for s in range(degree + 1):
            if s != r:
                basis *= np.poly1d([1.0, -points[s]]) / (points[r] - points[s])
        C[r] = np.polyder(basis)(tau)
    for j in range(degree):  # Radau quadrature: the basis on the collocation points only
        basis = np.poly1d([1.0])
        for m in range(degree):
            if m != j:
                basis *= np.poly1d([1.0, -tau[m]]) / (tau[j] - tau[m])
        integral = np.polyint(basis)
        B[j] = integral(1.0) - integral(0.0)
    return tau, C, B


@final
class Radau(Transcription):
    """States at the interval start and at ``degree`` Radau points per interval, controls at
    the Radau points; the collocation polynomial's derivative equals ``h f`` there; running cost
    by Radau quadrature."""

    name = "radau"

    def __init__(self, intervals: int = 50, degree: int = 3) -> None:
        super().__init__(intervals)
        self.degree = check_int("degree", degree, 1, 9)
        self.order = 2 * self.degree - 1
        self._tau, self._C, self._B = radau_matrices(self.degree)

    def grid(self) -> Grid:
        n, d = self.intervals, self.degree
        tau_u = ((np.arange(n)[:, None] + self._tau[None, :]) / n).ravel()
        tau_x = np.concatenate([[0.0], tau_u])
        return Grid(tau_x, tau_u, np.arange(0, n * d + 1, d))

    def control_interpolant(self, U: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Lagrange polynomial through the d collocation controls of each interval."""
        n, d = self.intervals, self.degree
        k = np.clip(np.floor(np.asarray(tau) * n - 1e-12).astype(int), 0, n - 1)
        s = np.asarray(tau) * n - k
        out = np.zeros((U.shape[0], len(k)))
        for j in range(d):
            basis = np.ones_like(s)
            for m in range(d):
                if m != j:
                    basis *= (s - self._tau[m]) / (self._tau[j] - self._tau[m])
            out += U[:, k * d + j] * basis
        return out

    def _columns(self, M: MX, start: int) -> list[MX]:
        """Columns ``k d + start`` for k = 0..N-1."""
        n, d = self.intervals, self.degree
        return M[:, start:start + (n - 1) * d + 1:d]

    def derivative_inputs(self, X: MX, U: MX, P_x: MX, P_u: MX) -> tuple[MX, MX, MX]:
        return X[:, 1:], U, P_u

    def collocation_defects(self, F: MX, X: MX, h: MX) -> MX:
        d = self.degree
        out = []
        for j in range(d):
            slope = sum(self._C[r, j] * self._columns(X, r) for r in range(d + 1))
            out.append(slope - h * self._columns(F, j))
        return ca.horzcat(*out)

    def integral(self, L: ca.Function, t_x: MX, t_u: MX, X: MX, U: MX, P_x: MX, P_u: MX,
                 h: MX, f: ca.Function) -> MX:
        values = L.map(U.shape[1])(t_u, X[:, 1:], U, P_u)
        return h * sum(self._B[j] * ca.sum2(self._columns(values, j)) for j in range(self.degree))

    def __repr__(self) -> str:
        return f"Radau(intervals={self.intervals}, degree={self.degree})"
