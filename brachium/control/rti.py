"""The real-time iteration of :class:`brachium.control.mpc.MPC`: one SQP step per control
interval (Diehl et al. 2005; acados' SQP_RTI) on the MPC's multiple-shooting NLP, with the QP's
matrices evaluated stage by stage.

The step from the shifted previous solution ``w`` with multipliers ``λ`` is the QP

    min_d  ½ dᵀ H d + ∇f(w)ᵀ d   s.t.  g(w) + J(w) d = 0,  lbx − w ≤ d ≤ ubx − w,

with ``H`` the Hessian of the Lagrangian ``f + λᵀ g`` made convex by a multiple of the identity
(a Gershgorin bound, the ``regularize`` convexification of CasADi's ``sqpmethod``); the full
step is taken (no line search), the QP's multipliers are the new ``λ``. This is what
``sqpmethod`` with ``max_iter`` 1 computes, without its second evaluation of the constraint
Jacobian at the new point (for a convergence test a single iteration does not need).

The derivatives are those of the NLP's *stages*: every multiple-shooting interval's running
cost and end state depend only on its own node's state and excitations (6 variables on the
elbow, 8 on the arm), so its gradient, Jacobian and the Hessian of its Lagrangian are small
dense blocks of one SX function, mapped over the intervals and scattered into the sparse
matrices; the couplings (the smoothness term, the terminal costs) are differentiated on the
MX graph, where they are a few nodes' worth. An interval of length 0 (past the task's end,
where the horizon has shrunk) takes a branch that skips the RK4 (:func:`skip_function`), so a
step evaluates only the intervals it has left; the function and the QP solver are called on
numpy buffers (:class:`brachium.control.buffered.Buffered`). On the 0.5 s elbow reach (50
nodes) the whole QP's data take 1.7 ms, against 3.3 ms for the MX graph's Hessian and 1.2 ms
for each of ``sqpmethod``'s two Jacobians (compiled, least of 300 calls; docs/compare.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from brachium.control.buffered import Buffered
from brachium.control.stage_qp import StageQP
from brachium.errors import ParameterError

#: the smallest Gershgorin bound of the regularised Hessian (CasADi's convexify_margin)
CONVEXIFY_MARGIN = 1e-7
#: the compiler flags of the QP's function: -O2 (its evaluation is the step's largest cost;
#: the build, once per problem structure, took about 2.5 min for the elbow and 12 min for
#: the arm on the loaded shared cores, docs/compare.md)
RTI_CFLAGS = ("-O2", "-shared", "-fPIC")


@dataclass(frozen=True)
class StagedNLP:
    """The MPC's NLP with its stage structure (what :func:`qp_function` needs).

    Attributes:
        w, p: the variables (scaled states node by node, then excitations interval by
            interval) and the parameters.
        ws, wu: the scaled states (nx, nodes + 1) and the excitations (nu, nodes), the
            symbols of which ``w`` is made.
        interval: ``(x, u, t0, h, c) -> (x_next, q)`` (unscaled states).
        stage_args: the interval's other inputs as expressions of ``p``: the start times
            (1, nodes), lengths (1, nodes) and instance (nc, nodes).
        weights: the weights of ``q``'s rows in the cost.
        rest: the cost's other terms (smoothness, terminal, reference), an MX of w and p.
        x_scale: the states' scale (x = x_scale ∘ ws).
    """

    w: ca.MX
    p: ca.MX
    ws: ca.MX
    wu: ca.MX
    interval: ca.Function
    stage_args: tuple[ca.MX, ca.MX, ca.MX]
    weights: tuple[float, ...]
    rest: ca.MX
    x_scale: np.ndarray


def stage_function(nlp: StagedNLP) -> ca.Function:
    """``(ws, u, t0, h, c, lam) -> (x_next / x_scale, L, ∇L, J, H)`` of one interval: its
    scaled end state, its running cost ``L`` (weighted), the gradient of ``L`` and the
    Jacobian of the scaled end state in ``z = (ws, u)``, and the Hessian in ``z`` of
    ``L − lamᵀ (x_next / x_scale)`` (the interval's part of the Lagrangian: its defect is
    ``ws_next − x_next / x_scale``)."""
    F = nlp.interval
    nx, nu = nlp.ws.shape[0], nlp.wu.shape[0]
    nc = nlp.stage_args[2].shape[0]
    ws, u = ca.SX.sym("ws", nx), ca.SX.sym("u", nu)
    t0, h, c, lam = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("c", nc), ca.SX.sym("lam", nx)
    scale = ca.DM(nlp.x_scale)
    x_next, q = F(scale * ws, u, t0, h, c)
    end = x_next / scale
    cost = ca.dot(ca.DM(list(nlp.weights)), q) if nlp.weights else ca.SX(0)
    z = ca.vertcat(ws, u)
    hess, _ = ca.hessian(cost - ca.dot(lam, end), z)
    return ca.Function("mpc_stage", [ws, u, t0, h, c, lam],
                       [end, cost, ca.gradient(cost, z), ca.jacobian(end, z), ca.densify(hess)],
                       ["ws", "u", "t0", "h", "c", "lam"], ["end", "cost", "grad", "jac", "hess"])


def skip_function(nlp: StagedNLP) -> ca.Function:
    """:func:`stage_function`'s outputs for an interval of length 0 (past the task's end,
    where the horizon has shrunk), without evaluating the dynamics: the end state is the
    start state, no cost, the Jacobian ``[I 0]`` and no curvature; what the RK4 of length 0
    gives exactly, at none of its price."""
    nx, nu = nlp.ws.shape[0], nlp.wu.shape[0]
    nc = nlp.stage_args[2].shape[0]
    ws, u = ca.SX.sym("ws", nx), ca.SX.sym("u", nu)
    t0, h, c, lam = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("c", nc), ca.SX.sym("lam", nx)
    jac = ca.horzcat(ca.SX.eye(nx), ca.SX(nx, nu))
    return ca.Function("mpc_stage_skip", [ws, u, t0, h, c, lam],
                       [ws, ca.SX(1, 1), ca.SX(nx + nu, 1), jac, ca.SX(nx + nu, nx + nu)],
                       ["ws", "u", "t0", "h", "c", "lam"], ["end", "cost", "grad", "jac", "hess"])


def _scatter(blocks: ca.MX, rows: Sequence[Sequence[int]], cols: Sequence[Sequence[int]],
             shape: tuple[int, int]) -> ca.MX:
    """The sparse (shape) MX with block k of the dense ``blocks`` (r, c · K) at the rows
    ``rows[k]`` and columns ``cols[k]`` (blocks must not overlap)."""
    r_idx, c_idx = [], []
    for rk, ck in zip(rows, cols, strict=True):
        for j in ck:  # the column-major order of vec(blocks)
            for i in rk:
                r_idx.append(i)
                c_idx.append(j)
    sp = ca.Sparsity.triplet(shape[0], shape[1], r_idx, c_idx)
    colind, row = np.asarray(sp.colind()), np.asarray(sp.row())
    order = np.empty(len(r_idx), dtype=int)
    for m, (i, j) in enumerate(zip(r_idx, c_idx, strict=True)):
        start = colind[j]
        order[start + int(np.searchsorted(row[start:colind[j + 1]], i))] = m
    return ca.MX(sp, ca.vec(blocks)[order.tolist()])


def qp_function(nlp: StagedNLP) -> ca.Function:
    """``(w, p, lam_g) -> (f, grad_f, g, jac_g, hess_l)``: the cost, its gradient, the
    defects, their Jacobian and the Hessian of ``f + lam_gᵀ g``, from the mapped stage
    function (see the module docstring)."""
    ws, wu = nlp.ws, nlp.wu
    nx, nodes = ws.shape[0], wu.shape[1]
    nu = wu.shape[0]
    n_w, n_g = nlp.w.shape[0], nx * nodes
    lam_g = ca.MX.sym("lam_g", n_g)
    # an interval of length 0 (past the task's end) takes the skip branch: a shrinking
    # horizon evaluates only the intervals it has left
    stage = ca.Function.conditional("mpc_stage_or_skip", [skip_function(nlp)],
                                    stage_function(nlp)).map(nodes)
    starts, h, c = nlp.stage_args
    end, cost, grad, jac, hess = stage(h > 0, ws[:, :-1], wu, starts, h, c,
                                       ca.reshape(lam_g, nx, nodes))
    z_index = [[k * nx + i for i in range(nx)]
               + [nx * (nodes + 1) + k * nu + j for j in range(nu)] for k in range(nodes)]
    f = ca.sum2(cost) + nlp.rest
    g = ca.vec(ws[:, 1:] - end)
    grad_f = _scatter(grad, z_index, [[0]] * nodes, (n_w, 1)) + ca.gradient(nlp.rest, nlp.w)
    rows = [[k * nx + i for i in range(nx)] for k in range(nodes)]
    ahead = ca.DM(ca.Sparsity.triplet(n_g, n_w, list(range(n_g)),
                                      list(range(nx, nx * (nodes + 1)))), 1.0)
    jac_g = ahead - _scatter(jac, rows, z_index, (n_g, n_w))
    hess_l = _scatter(hess, z_index, z_index, (n_w, n_w)) + ca.hessian(nlp.rest, nlp.w)[0]
    return ca.Function("mpc_rti_qp", [nlp.w, nlp.p, lam_g],
                       [f, ca.densify(grad_f), g, jac_g, regularised(hess_l)],
                       ["w", "p", "lam_g"], ["f", "grad_f", "g", "jac_g", "hess_l"])


def regularised(hess: ca.MX) -> ca.MX:
    """``hess`` plus the multiple of the identity that moves every Gershgorin disc to or
    right of :data:`CONVEXIFY_MARGIN` (none if they are there already): CasADi
    ``sqpmethod``'s ``regularize`` convexification, evaluated with the matrix."""
    n = hess.shape[0]
    full = hess + ca.DM(ca.Sparsity.diag(n), 0.0)  # every diagonal entry structural
    diagonal = ca.diag(full)
    radius = ca.sum2(ca.fabs(full)) - ca.fabs(diagonal)
    shift = ca.fmax(0.0, CONVEXIFY_MARGIN - ca.mmin(diagonal - radius))
    return full + shift * ca.DM.eye(n)


def compiled(fn: ca.Function) -> ca.Function | None:
    """``fn`` as compiled C from the disk cache (keyed by its serialization), or None with
    the one warning of :func:`brachium.models.compile_cache.build_or_fall_back`."""
    from brachium.models import compile_cache
    from brachium.models.kernels import generate

    compiler = compile_cache.find_compiler()
    if compiler is None:
        return None
    name = fn.name()
    built = compile_cache.build_or_fall_back(
        lambda: compile_cache.build(lambda: generate([fn]), RTI_CFLAGS, compiler,
                                    lambda lib: getattr(lib, name), key=fn.serialize()),
        what="compiled real-time iteration", fallback="using CasADi's virtual machine")
    return None if built is None else ca.external(name, str(built[1]))


class RealTimeIteration:
    """One SQP step of the MPC's NLP per call (see the module docstring), called like an
    ``nlpsol``: ``solver(x0=, p=, lbx=, ubx=, lbg=0, ubg=0, lam_g0=, lam_x0=)`` returns
    ``x``, ``lam_g``, ``lam_x`` and ``f``; :meth:`stats` the QP's ``return_status``.

    Args:
        nlp: the NLP with its stages.
        qp_solver: ``osqp`` or ``qrqp`` (a CasADi ``conic`` plugin on the whole QP), or
            ``hpipm`` (on the QP in stage order, :class:`brachium.control.stage_qp.StageQP`).
        qp_options: the plugin's options.
        use_compiled: evaluate the QP's matrices as compiled C.
        fallback: with ``hpipm``, the plugin and options that solve the whole QP where
            HPIPM does not succeed (its status not 0: after a large perturbation its
            interior point can stop at its iteration limit with multipliers of 1e6 and
            more, which would enter the next Hessian; docs/compare.md).
    """

    def __init__(self, nlp: StagedNLP, qp_solver: str, qp_options: dict[str, Any],
                 use_compiled: bool, fallback: tuple[str, dict[str, Any]] | None = None
                 ) -> None:
        fn = qp_function(nlp)
        self.function = (compiled(fn) if use_compiled else None) or fn
        self.backend = "c" if self.function is not fn else "casadi"
        self._data = Buffered(self.function)
        self.fallback_name = None if fallback is None else fallback[0]
        self.stage_qp: StageQP | None = None
        if qp_solver == "hpipm":
            nx, nu = nlp.ws.shape[0], nlp.wu.shape[0]
            self.stage_qp = StageQP(fn.sparsity_out("hess_l"), fn.sparsity_out("jac_g"),
                                    nlp.wu.shape[1], nx, nu, qp_options)
            self._lengths = Buffered(ca.Function("mpc_lengths", [nlp.p], [nlp.stage_args[1]],
                                                 ["p"], ["h"]))
        whole = (qp_solver, qp_options) if self.stage_qp is None else fallback
        self._solve: Buffered | None = None
        if whole is not None:
            self.qp = ca.conic("mpc_rti", whole[0], {"h": fn.sparsity_out("hess_l"),
                                                      "a": fn.sparsity_out("jac_g")}, whole[1])
            self._solve = Buffered(self.qp)
        self._stats: dict[str, Any] = {"return_status": "unknown"}

    def __call__(self, *, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                 lam_g0: np.ndarray, lam_x0: np.ndarray, lbg: float = 0.0, ubg: float = 0.0
                 ) -> dict[str, Any]:
        """The SQP step from ``x0`` with the multipliers ``lam_g0``, ``lam_x0`` (only
        equality constraints ``g = 0``: ``lbg``, ``ubg`` must be 0)."""
        if lbg != 0 or ubg != 0:
            raise ParameterError(f"the real-time iteration solves g(w, p) = 0 only, got "
                                 f"lbg={lbg}, ubg={ubg}")
        w = np.asarray(x0, dtype=float).ravel()
        data = self._data(w=w, p=p, lam_g=lam_g0)
        g = data["g"]
        lbx, ubx = np.asarray(lbx, dtype=float).ravel(), np.asarray(ubx, dtype=float).ravel()
        if self.stage_qp is not None:
            active = int(np.count_nonzero(self._lengths(p=p)["h"] > 0))
            d, lam_g, lam_x, stats = self.stage_qp.solve(
                data["hess_l"], data["grad_f"], data["jac_g"], -g, lbx - w, ubx - w, active)
            self._stats = {"return_status": str(stats.get("return_status", "unknown")),
                           "success": bool(stats.get("success", False))}
            if self._stats["success"] or self._solve is None:
                return {"x": w + d, "lam_g": lam_g, "lam_x": lam_x, "f": float(data["f"][0])}
        sol = self._solve(h=data["hess_l"], g=data["grad_f"], a=data["jac_g"], lba=-g,
                          uba=-g, lbx=lbx - w, ubx=ubx - w, lam_x0=lam_x0, lam_a0=lam_g0)
        stats = self._solve.stats()
        status = str(stats.get("return_status", "unknown"))
        if self.stage_qp is not None:  # the fallback's status after the stage QP's
            status = f"{self._stats['return_status']}; {self.fallback_name}: {status}"
        self._stats = {"return_status": status, "success": bool(stats.get("success", False))}
        return {"x": w + sol["x"], "lam_g": sol["lam_a"].copy(),
                "lam_x": sol["lam_x"].copy(), "f": float(data["f"][0])}

    def stats(self) -> dict[str, Any]:
        """The last QP's ``return_status`` and ``success``."""
        return dict(self._stats)


__all__ = ["CONVEXIFY_MARGIN", "RealTimeIteration", "StagedNLP", "qp_function",
           "skip_function", "stage_function"]
