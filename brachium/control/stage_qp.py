"""The real-time iteration's QP in stage order, for HPIPM's Riccati-based interior point
(Frison & Diehl 2020, "HPIPM: a high-performance quadratic programming framework for model
predictive control"; CasADi's ``hpipm`` conic plugin).

The MPC's QP (:mod:`brachium.control.rti`) has the variables of multiple shooting: the scaled
states of nodes 0..N, then the excitations of intervals 0..N-1, and the defects
``ws_{k+1} - end_k(ws_k, u_k)`` as its equality constraints. HPIPM takes an optimal-control
QP, stage by stage: ``x_0, u_0, x_1, u_1, ..., x_N``, the dynamics ``x_{k+1} = A_k x_k + B_k u_k
+ b_k`` and a Hessian of blocks per stage. This module hands it the same QP rearranged, and
maps its solution back:

- the state of node 0 is the measured one (its bounds are equal): it is eliminated (stage 0
  has no state), its step moved into the right-hand sides ``b_0`` and the gradient;
- a horizon shrunk to the task's end has intervals of length 0 at its end (from node n on):
  their excitations are fixed (equal bounds) and eliminated the same way, and their defects
  ``ws_{k+1} - ws_k`` (exactly, :func:`brachium.control.rti.skip_function`) telescope into one
  stage ``x_N = x_n + Σ b_k`` with no excitation, so that the task's terminal terms stay on
  node N; the states between (which have no cost: only the regularisation's 1e-7 of
  curvature, dropped) are recovered from the partial sums, the chain's defects share its
  multiplier.

An equality bound on any other variable (the task's final state at node n) stays a box with
equal bounds, which HPIPM's interior point solves (to about 1e-8 of the step against osqp
at 1e-10 on the arm's point-to-point, docs/compare.md). A Hessian with entries between
stages (the smoothness term couples consecutive excitations) has no stage form: refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from brachium.control.buffered import Buffered
from brachium.errors import ParameterError


@dataclass(frozen=True)
class _Reduced:
    """The QP of ``n`` intervals of length > 0, in stage order, and its solver."""

    n: int
    index: np.ndarray  # the full QP's variables, in the reduced QP's order
    h_map: np.ndarray  # the full Hessian's nonzeros, in the reduced one's order
    a_take: np.ndarray  # the full Jacobian's nonzeros (or 0 for a constant entry)
    a_const: np.ndarray  # the chain's constant entries (NaN where a_take applies)
    solver: Buffered  # of the hpipm conic


class StageQP:
    """The QP ``min ½ dᵀHd + gᵀd  s.t.  A d = b,  lbx ≤ d ≤ ubx`` of the MPC's layout (see the
    module docstring), solved by HPIPM in stage order.

    Args:
        h_sparsity, a_sparsity: the full QP's Hessian and constraint Jacobian patterns.
        nodes, nx, nu: the intervals, states and excitations per node.
        options: the ``hpipm`` plugin's options (``{"hpipm": {"mode": ...}}``, ...).
    """

    def __init__(self, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity, nodes: int, nx: int,
                 nu: int, options: dict[str, Any]) -> None:
        self.nodes, self.nx, self.nu = nodes, nx, nu
        self.n_w, self.n_g = nx * (nodes + 1) + nu * nodes, nx * nodes
        if h_sparsity.shape != (self.n_w, self.n_w) or a_sparsity.shape != (self.n_g, self.n_w):
            raise ParameterError(f"the QP's Hessian {h_sparsity.shape} and Jacobian "
                                 f"{a_sparsity.shape} are not those of {nodes} intervals of "
                                 f"{nx} states and {nu} excitations")
        self._h_sp, self._a_sp = h_sparsity, a_sparsity
        self._h_pattern = (np.asarray(h_sparsity.colind()), np.asarray(h_sparsity.row()))
        self._a_pattern = (np.asarray(a_sparsity.colind()), np.asarray(a_sparsity.row()))
        self._check_stagewise()
        self._options = options
        self._reduced: dict[int, _Reduced] = {n: self._reduce(n) for n in range(1, nodes + 1)}

    # ------------------------------------------------------------------ layout

    def _x(self, k: int) -> list[int]:
        return list(range(k * self.nx, (k + 1) * self.nx))

    def _u(self, k: int) -> list[int]:
        start = self.nx * (self.nodes + 1) + k * self.nu
        return list(range(start, start + self.nu))

    def _stage_of(self) -> np.ndarray:
        """Each variable's stage: node k's state and interval k's excitations."""
        stage = np.empty(self.n_w, dtype=int)
        for k in range(self.nodes + 1):
            stage[self._x(k)] = k
        for k in range(self.nodes):
            stage[self._u(k)] = k
        return stage

    def _check_stagewise(self) -> None:
        colind, row = self._h_pattern
        stage = self._stage_of()
        cols = np.repeat(np.arange(self.n_w), np.diff(colind))
        across = stage[row] != stage[cols]
        if np.any(across):
            i, j = int(row[across][0]), int(cols[across][0])
            raise ParameterError(
                f"--qp-solver hpipm needs a Hessian of blocks per stage; variables {i} and {j} "
                f"(stages {stage[i]} and {stage[j]}) are coupled, as the task's smoothness "
                f"term couples consecutive excitations: use osqp")

    def _reduce(self, n: int) -> _Reduced:
        """The reduced QP of ``n`` intervals of length > 0 (see the module docstring)."""
        nx, nu, N = self.nx, self.nu, self.nodes
        chain = n < N
        index = list(self._u(0))
        for k in range(1, n):
            index += self._x(k) + self._u(k)
        index += self._x(n)
        if chain:
            index += self._x(N)
        h_ids = ca.DM(self._h_sp, np.arange(1.0, self._h_sp.nnz() + 1))
        sub_h = h_ids[index, index]
        h_map = np.asarray(sub_h.nonzeros(), dtype=int) - 1
        a_ids = ca.DM(self._a_sp, np.arange(1.0, self._a_sp.nnz() + 1))
        sub_a = a_ids[list(range(n * nx)), index]
        if chain:  # x_N - x_n: +I at x_N (the stage's "I" block), -I at x_n
            m = len(index)
            rows = list(range(nx)) * 2
            cols = list(range(m - 2 * nx, m - nx)) + list(range(m - nx, m))
            marks = ca.DM(ca.Sparsity.triplet(nx, m, rows, cols), [-1.0] * nx + [-2.0] * nx)
            sub_a = ca.vertcat(sub_a, marks)
        ids = np.asarray(sub_a.nonzeros())
        a_take = np.where(ids > 0, ids - 1, 0).astype(int)
        a_const = np.where(ids > 0, np.nan, np.where(ids == -1.0, -1.0, 1.0))
        nxs = [0] + [nx] * n + ([nx] if chain else [])
        nus = [nu] * n + ([0] if chain else []) + [0]
        opts = {**self._options, "N": len(nxs) - 1, "nx": nxs, "nu": nus, "ng": [0] * len(nxs)}
        solver = ca.conic(f"mpc_rti_hpipm_{n}", "hpipm",
                          {"h": sub_h.sparsity(), "a": sub_a.sparsity()}, opts)
        return _Reduced(n, np.asarray(index), h_map, a_take, a_const, Buffered(solver))

    # ------------------------------------------------------------------ solving

    def solve(self, h: np.ndarray, grad: np.ndarray, a: np.ndarray, b: np.ndarray,
              lbx: np.ndarray, ubx: np.ndarray, active: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The step ``d``, the multipliers of ``A d = b`` and of the bounds, and the solver's
        statistics, from the Hessian's and Jacobian's nonzeros ``h``, ``a`` (the patterns
        given), with the first ``active`` intervals of length > 0 (the rest of length 0)."""
        if active not in self._reduced:
            raise ParameterError(f"active intervals must lie in [1, {self.nodes}], got {active}")
        red = self._reduced[active]
        nx, N, n = self.nx, self.nodes, active
        fixed = np.zeros(self.n_w, dtype=bool)
        fixed[self._x(0)] = True
        for k in range(n, N):
            fixed[self._u(k)] = True
        if not np.array_equal(lbx[fixed], ubx[fixed]):
            raise ParameterError("the state of node 0 and the excitations of the intervals of "
                                 "length 0 must be fixed (equal bounds)")
        between = slice((n + 1) * nx, N * nx)  # the chain's states: no cost, no curvature
        if n + 1 < N and np.any(grad[between] != 0.0):
            raise ParameterError(f"the stage-ordered QP needs no cost on the states of nodes "
                                 f"{n + 1}..{N - 1} (past the task's end)")
        d_fixed = np.where(fixed, lbx, 0.0)
        H = sp.csc_matrix((h, self._h_pattern[1], self._h_pattern[0]), (self.n_w, self.n_w))
        A = sp.csc_matrix((a, self._a_pattern[1], self._a_pattern[0]), (self.n_g, self.n_w))
        grad_r = (grad + H @ d_fixed)[red.index]
        rhs = b - A @ d_fixed
        if n < N:
            rhs_r = np.concatenate([rhs[: n * nx], rhs[n * nx:].reshape(N - n, nx).sum(axis=0)])
        else:
            rhs_r = rhs
        a_r = np.where(np.isnan(red.a_const), a[red.a_take], red.a_const)
        sol = red.solver(h=h[red.h_map], g=grad_r, a=a_r, lba=rhs_r, uba=rhs_r,
                         lbx=lbx[red.index], ubx=ubx[red.index])
        d = d_fixed.copy()
        d[red.index] = sol["x"]
        lam_g = np.empty(self.n_g)
        lam_g[: n * nx] = sol["lam_a"][: n * nx]
        if n < N:
            partial = np.cumsum(rhs[n * nx:].reshape(N - n, nx), axis=0)
            start = d[self._x(n)]
            for k in range(n + 1, N):
                d[self._x(k)] = start + partial[k - n - 1]
            lam_g[n * nx:] = np.tile(sol["lam_a"][n * nx:], N - n)
        lam_x = np.zeros(self.n_w)
        lam_x[red.index] = sol["lam_x"]
        # the fixed variables' bound multipliers close the stationarity of the full QP
        residual = H @ d + grad + A.T @ lam_g
        lam_x[fixed] = -residual[fixed]
        return d, lam_g, lam_x, red.solver.stats()


__all__ = ["StageQP"]
