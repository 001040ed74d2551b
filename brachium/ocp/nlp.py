"""A small NLP builder over CasADi MX: scaled variables, constraints, Ipopt with progress."""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import casadi as ca
import numpy as np


def bound_scale(lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Nominal magnitude of a variable from its bounds: max(|lb|, |ub|) where finite, in
    [1e-2, 1e3]; 1 where both are infinite."""
    lb, ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
    mag = np.fmax(np.where(np.isfinite(lb), np.abs(lb), 0), np.where(np.isfinite(ub),
                                                                       np.abs(ub), 0))
    mag[mag == 0] = 1.0
    return np.clip(mag, 1e-2, 1e3)


@dataclass
class _Block:
    name: str
    sym: ca.MX
    scale: np.ndarray  # (rows, 1)
    lb: np.ndarray
    ub: np.ndarray
    init: np.ndarray


class NLP:
    """Collects scaled decision variables and constraints; solves with Ipopt."""

    def __init__(self) -> None:
        self._blocks: list[_Block] = []
        self._g: list[ca.MX] = []
        self._lbg: list[np.ndarray] = []
        self._ubg: list[np.ndarray] = []

    def variable(self, name: str, rows: int, cols: int, lb: np.ndarray, ub: np.ndarray,
                 init: np.ndarray, scale: np.ndarray | None = None) -> ca.MX:
        """A (rows, cols) variable, returned unscaled; bounds and guess broadcast to its shape.

        The optimiser sees ``value / scale`` (scale per row, default from the bounds).
        """
        shape = (rows, cols)
        lb = np.broadcast_to(np.asarray(lb, dtype=float).reshape(-1, 1) if np.ndim(lb) == 1
                             else lb, shape).astype(float)
        ub = np.broadcast_to(np.asarray(ub, dtype=float).reshape(-1, 1) if np.ndim(ub) == 1
                             else ub, shape).astype(float)
        init = np.broadcast_to(np.asarray(init, dtype=float), shape).astype(float)
        if scale is None:
            scale = bound_scale(lb.min(axis=1), ub.max(axis=1))
        scale = np.asarray(scale, dtype=float).reshape(-1, 1)
        sym = ca.MX.sym(name, rows, cols)
        self._blocks.append(_Block(name, sym, scale, lb, ub, np.clip(init, lb, ub)))
        return ca.repmat(ca.DM(scale), 1, cols) * sym

    def constrain(self, expr: ca.MX, lb: float | np.ndarray = 0.0,
                  ub: float | np.ndarray = 0.0) -> None:
        """Add ``lb <= expr <= ub`` (expr flattened column-major)."""
        flat = ca.vec(expr)
        n = flat.shape[0]
        if n == 0:
            return
        self._g.append(flat)
        self._lbg.append(np.broadcast_to(np.asarray(lb, dtype=float).ravel(order="F"), (n,)))
        self._ubg.append(np.broadcast_to(np.asarray(ub, dtype=float).ravel(order="F"), (n,)))

    @property
    def w(self) -> ca.MX:
        """All scaled decision variables, stacked."""
        return ca.vertcat(*[ca.vec(b.sym) for b in self._blocks])

    def _stack(self, attr: str) -> np.ndarray:
        parts = []
        for b in self._blocks:
            value = getattr(b, attr)
            parts.append((value / b.scale).ravel(order="F"))
        return np.concatenate(parts)

    def unscaled(self, w_value: np.ndarray) -> dict[str, np.ndarray]:
        """The value of each variable block (unscaled) at the scaled solution vector."""
        out, offset = {}, 0
        for b in self._blocks:
            rows, cols = b.sym.shape
            n = rows * cols
            out[b.name] = w_value[offset:offset + n].reshape((rows, cols), order="F") * b.scale
            offset += n
        return out

    def solve(self, objective: ca.MX, ipopt: Mapping[str, Any], expand: bool = False,
              progress: TextIO | None = None, compiled: bool = False) -> NLPResult:
        """Solve with Ipopt (exact Hessian unless told otherwise, MUMPS).

        ``compiled``: evaluate the NLP's functions (objective, constraints, gradient,
        Jacobian, Lagrangian Hessian) as compiled C from the disk cache (see
        :func:`compiled_nlp_library`), built now if not cached; without a compiler, or if
        the build fails, CasADi's virtual machine with a warning. Same iterates to rounding.
        """
        g = ca.vertcat(*self._g) if self._g else ca.MX(0, 1)
        lbg = np.concatenate(self._lbg) if self._lbg else np.zeros(0)
        ubg = np.concatenate(self._ubg) if self._ubg else np.zeros(0)
        w = self.w
        opts: dict[str, Any] = {
            "expand": expand, "print_time": False, "error_on_fail": False,
            "ipopt": {"print_level": 0, "sb": "yes", "linear_solver": "mumps",
                      "mu_strategy": "adaptive", **dict(ipopt)},
        }
        monitor = _Progress(w.shape[0], g.shape[0], lbg, ubg, progress)
        opts["iteration_callback"] = monitor
        start = time.perf_counter()
        library = compiled_nlp_library(w, objective, g, opts) if compiled else None
        if library is not None:
            solver = ca.nlpsol("nlp", "ipopt", str(library),
                               {k: v for k, v in opts.items() if k != "expand"})
        else:
            solver = ca.nlpsol("nlp", "ipopt", {"x": w, "f": objective, "g": g}, opts)
        build = time.perf_counter() - start
        start = time.perf_counter()
        sol = solver(x0=self._stack("init"), lbx=self._stack("lb"), ubx=self._stack("ub"),
                     lbg=lbg, ubg=ubg)
        solve_time = time.perf_counter() - start
        stats = solver.stats()
        w_opt = np.asarray(sol["x"]).ravel()
        g_opt = np.asarray(sol["g"]).ravel()
        violation = float(np.max(np.concatenate([[0.0], lbg - g_opt, g_opt - ubg])))
        lbx, ubx = self._stack("lb"), self._stack("ub")
        violation = max(violation, float(np.max(np.concatenate([[0.0], lbx - w_opt,
                                                                w_opt - ubx]))))
        return NLPResult(
            w=w_opt, objective=float(sol["f"]), status=str(stats.get("return_status")),
            success=bool(stats.get("success")), iterations=int(stats.get("iter_count", 0)),
            solve_time=solve_time, build_time=build, max_violation=violation,
            history=monitor.history, compiled=library is not None,
        )


@dataclass
class NLPResult:
    """What Ipopt returned: the scaled solution (or last iterate) and statistics."""

    w: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    build_time: float
    max_violation: float
    history: list[tuple[int, float, float]] = field(default_factory=list)
    compiled: bool = False


#: Flags of the NLP libraries. The ~1.7 MB of generated C of a 100-interval reach compile in
#: 1.0 s with -Og against 1.8 s with -O1, 2.5-5.5 s with -O2 and 1.0 s with -O0 (one free
#: core); the functions run as fast as with -O1 (15-20 ms per solve) where -O0's take 3x
#: longer, and Ipopt's iterates are the same.
NLP_CFLAGS = ("-Og", "-shared", "-fPIC")
#: Options of the NLP's oracle when its C is generated: derivative functions of at most 8
#: directions (the constraint Jacobian's 24 forward directions of the circle's arm dynamics
#: become three calls of an 8-direction function, a third of the C), which cuts the circle's
#: generated C from 5.2 to 2.0 MB with the comments off (``NLP_CODEGEN``) and gcc's CPU time
#: by about a fifth (docs/performance.md, "Cold compile"); the derivatives are the same.
NLP_ORACLE_OPTIONS = {"max_num_dir": 8}
#: CodeGenerator options: no comment per operation (they held the index lists of every
#: selection, 60 % of the file)
NLP_CODEGEN = {"with_header": False, "verbose": False}
_NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def compiled_nlp_library(w: ca.MX, f: ca.MX, g: ca.MX, opts: Mapping[str, Any], *,
                         p: ca.MX | None = None) -> Path | None:
    """The cached shared library of the NLP ``min f(w, p) s.t. g(w, p)``'s functions for
    Ipopt, or None.

    ``p``: the NLP's parameters (none by default).

    The cache key is the serialized MX function ``w -> (f, g)`` (with the flags, the compiler
    and CasADi's version), so a hit costs a serialization (a few ms) and no code generation;
    a miss builds the MX ``nlpsol``, writes its oracle and derivative functions with
    :class:`casadi.CodeGenerator` and compiles them (seconds). ``nlpsol`` then loads the
    library by path (CasADi's ``nlpsol(name, solver, "lib.so", opts)``).
    None (with a RuntimeWarning) if there is no compiler, no writable cache, or the build
    failed: the caller then uses CasADi's virtual machine.
    """
    from brachium.models import compile_cache

    compiler = compile_cache.find_compiler()
    if compiler is None:
        warnings.warn("compiled NLP requested but no C compiler found ($CC, cc, gcc, clang); "
                      "using CasADi's virtual machine", RuntimeWarning, stacklevel=3)
        return None
    p = ca.MX(0, 1) if p is None else p
    key = "ipopt" + ca.Function("brachium_nlp", [w, p], [f, g]).serialize() + repr(
        (sorted(NLP_ORACLE_OPTIONS.items()), sorted(NLP_CODEGEN.items())))

    def source() -> str:
        oracle = {**NLP_ORACLE_OPTIONS, **dict(opts).get("oracle_options", {})}
        solver = ca.nlpsol("nlp", "ipopt", {"x": w, "p": p, "f": f, "g": g},
                           {**dict(opts), "oracle_options": oracle})
        cg = ca.CodeGenerator("brachium_nlp", dict(NLP_CODEGEN))
        cg.add(solver.oracle())
        for name in _NLP_FUNCTIONS:
            if solver.has_function(name):
                cg.add(solver.get_function(name))
        return cg.dump()

    def check(lib: Any) -> None:
        for name in ("nlp", "nlp_f", "nlp_g", "nlp_jac_g", "nlp_hess_l"):
            getattr(lib, name)

    built = compile_cache.build_or_fall_back(
        lambda: compile_cache.build(source, NLP_CFLAGS, compiler, check, key=key),
        what="compiled NLP", fallback="using CasADi's virtual machine")
    return None if built is None else built[1]


class _Progress(ca.Callback):
    """Ipopt iteration callback: one compact line per iteration (objective, infeasibility)."""

    def __init__(self, nx: int, ng: int, lbg: np.ndarray, ubg: np.ndarray,
                 stream: TextIO | None) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.lbg, self.ubg = lbg, ubg
        self.stream = stream
        self.history: list[tuple[int, float, float]] = []
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list[ca.DM]) -> list[ca.DM]:
        f = float(arg[1])
        g = np.asarray(arg[2]).ravel()
        inf = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg]))) if g.size \
            else 0.0
        k = len(self.history)
        self.history.append((k, f, inf))
        if self.stream is not None:
            if k == 0:
                print(f"{'iter':>5} {'objective':>14} {'infeasibility':>14}", file=self.stream)
            print(f"{k:5d} {f:14.6e} {inf:14.3e}", file=self.stream)
            self.stream.flush()
        return [ca.DM(0)]
