"""Model-predictive control: the task's optimal-control problem re-solved over a receding
horizon from the measured state at every control step.

The NLP is built **once** per task structure, parametric in everything that changes from one
step or one instance to the next: multiple shooting on ``nodes`` intervals, each integrated
by the environments' RK4 (the same substeps per control interval, so on the nominal plant the
prediction is exact) with the task's running costs as quadratures of the same stages; the
interval lengths, the current time t0, the instance c, the previous excitation (for the
smoothness term) and the terminal weights are parameters; the current state, the task's
final and held states, and the state and excitation bounds are variable bounds. When the
horizon reaches the task's end T, the intervals past T get length 0 (the horizon shrinks to
T), the task's terminal costs and its final state apply at the last node, so the MPC solves
the rest of the task's own problem; a horizon that ends before T ends instead on a quadratic
cost to the nominal optimum's state at that time (weight ``terminal_weight`` on the states
scaled by their bounds), the one term that is not the task's.

Solvers (``MPCOptions.solver``):

- ``ipopt``: Ipopt to convergence at every step, warm-started from the previous solution
  shifted by one control interval (primal and dual, ``warm_start_init_point``);
- ``rti``: a real-time iteration (Diehl et al. 2005; acados' SQP_RTI): one full SQP step per
  control interval from the shifted previous solution, no line search, the exact Hessian of
  the Lagrangian regularised to be convex (a Gershgorin bound, ``sqpmethod``'s
  ``regularize``) and the QP solved by ``osqp`` (default), ``qrqp`` (CasADi's active-set
  solver; on the 0.5 s elbow reach its steps leave the nominal objective 16 % above the
  optimum and some take seconds, docs/compare.md) or ``hpipm`` on the QP in stage order
  (:mod:`brachium.control.stage_qp`, with osqp where HPIPM fails; faster on the nominal arm,
  but it held 24 of 50 hand pulses where osqp holds 47, docs/compare.md). The QP's
  matrices come stage by stage from one mapped SX function of the interval
  (:mod:`brachium.control.rti`), evaluated once per step: the step of CasADi's
  ``sqpmethod`` with ``max_iter`` 1 (same iterates), at a fraction of its derivative
  evaluations' time.

Either way the first solve of an episode runs Ipopt to convergence (the nominal optimum of the
whole task from the start state) and its time is the reset's, not a step's; a later reset
with the same row task (instance, start, final and held states) under the same problem takes
the stored solve, also across MPCs of the same options given the same ``starts`` dict (the
robustness suite's jobs of a worker: a new MPC per job, so that no QP solver state passes
from one job to the next, sharing the nominal instances' first solves). Every step's solve
time is recorded in :attr:`MPC.solve_times` [s] (wall) and :attr:`MPC.solve_cpu_times` [s]
(the thread's CPU time); the first call of the step's solver (the QP
solver's set-up) is made at the reset. ``compiled`` evaluates the NLP's functions as C from
the disk cache (built once per problem structure, in any process).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from brachium.control.controller import excitation_action
from brachium.control.optimum import grid_substeps
from brachium.control.rti import RealTimeIteration, StagedNLP
from brachium.errors import ParameterError, check_choice, check_int
from brachium.models.integrators import rk4_expression
from brachium.tasks import Task
from brachium.tasks.metrics import bound_scale

SOLVERS = ("ipopt", "rti")
QP_SOLVERS = ("qrqp", "osqp", "hpipm")
#: osqp's iteration limit in a real-time iteration (its default is 4000): the steps whose QP
#: does not converge (a few per episode) then cost 20 ms instead of 160 ms on the arm's
#: point-to-point; the closed-loop objective changes in the 7th digit there and by 0.006 %
#: on the elbow reach (docs/compare.md)
OSQP_MAX_ITER = 200

#: HPIPM's settings in a real-time iteration (``--qp-solver hpipm``, docs/compare.md)
HPIPM_OPTIONS = {"mode": "balance"}


@dataclass(frozen=True)
class MPCOptions:
    """Settings of :class:`MPC`.

    Attributes:
        horizon_s: the prediction horizon [s] (None: the task's duration, a horizon that
            shrinks to the task's end); at most the task's duration.
        nodes: the intervals of the horizon (None: one per control interval); the interval
            ``horizon_s / nodes`` must be a whole number of control intervals.
        solver: ``ipopt`` (the default: warm-started Ipopt to convergence at every step, the
            more robust) or ``rti`` (one QP per step, the faster; :data:`SOLVERS`).
        qp_solver: the QP solver of ``rti`` (:data:`QP_SOLVERS`).
        max_iter: Ipopt's iteration limit per step (``ipopt``) and of the first solve.
        tol: Ipopt's tolerance.
        terminal_weight: the weight of the terminal cost to the nominal optimum's state when
            the horizon ends before the task does [-].
        compiled: evaluate the NLP's functions as compiled C (cached on disk by the content
            of the problem, :func:`brachium.ocp.nlp.compiled_nlp_library`).
        substeps: RK4 substeps of the prediction per control interval (2, the default of
            ``brachium robustness`` too; None: the plant's,
            :func:`brachium.control.optimum.grid_substeps`, an exact prediction on the
            nominal plant; fewer make every derivative proportionally cheaper).
    """

    horizon_s: float | None = None
    nodes: int | None = None
    solver: str = "ipopt"
    qp_solver: str = "osqp"
    max_iter: int = 100
    tol: float = 1e-6
    terminal_weight: float = 1000.0
    compiled: bool = False
    substeps: int | None = 2

    def __post_init__(self) -> None:
        check_choice("--mpc-solver", self.solver, SOLVERS)
        check_choice("--qp-solver", self.qp_solver, QP_SOLVERS)
        if self.horizon_s is not None and not (np.isfinite(self.horizon_s)
                                               and self.horizon_s > 0):
            raise ParameterError(f"--horizon must be positive and finite [s], got "
                                 f"{self.horizon_s}")
        if self.nodes is not None:
            check_int("--mpc-nodes", self.nodes, 1, 10_000)
        check_int("max_iter", self.max_iter, 1)
        if self.substeps is not None:
            check_int("--mpc-substeps", self.substeps, 1, 1000)
        if not (np.isfinite(self.tol) and 0 < self.tol < 1):
            raise ParameterError(f"tol must lie in (0, 1), got {self.tol}")
        if not (np.isfinite(self.terminal_weight) and self.terminal_weight >= 0):
            raise ParameterError(f"terminal_weight must be finite and >= 0, got "
                                 f"{self.terminal_weight}")


def interval_function(task: Task, n_substeps: int) -> ca.Function:
    """``(x, u, t0, h, c) -> (x_next, q)``: ``n_substeps`` RK4 steps over an interval of
    length ``h`` [s] from time ``t0`` [s] with the excitations ``u`` held, the task's
    parameter schedule at every stage, and ``q`` the task's running-cost integrands
    integrated by the same stages (unweighted, in the order of the terms with one)."""
    model = task.model
    x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    c = ca.SX.sym("c", len(task.instance_names))
    running = [term.integrand for term in task.terms if term.integrand is not None]

    def params(t: ca.SX) -> ca.SX:
        if task.parameters is None:
            return ca.SX(ca.DM(model.p_default))
        return task.parameters(t, c)

    def rhs(t: ca.SX, z: ca.SX) -> ca.SX:
        xz, p = z[: model.nx], params(t)
        return ca.vertcat(model.dynamics(xz, u, p), *[L(t, xz, u, p, c) for L in running])

    z = rk4_expression(rhs, ca.vertcat(x, ca.SX.zeros(len(running))), t0, h, n_substeps)
    return ca.Function("mpc_interval", [x, u, t0, h, c], [z[: model.nx], z[model.nx:]],
                       ["x", "u", "t0", "h", "c"], ["x_next", "q"])


@dataclass
class _Problem:
    """The NLP of one task structure and horizon: the solvers and the layout of w and P."""

    nodes: int
    interval_s: float
    solver: ca.Function | RealTimeIteration
    first: ca.Function
    nx: int
    nu: int
    n_p: int
    x_scale: np.ndarray
    n_g: int
    key: tuple[Any, ...] = field(default_factory=tuple)
    warmed: bool = False

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (nodes + 1, nx) and excitations (nodes, nu) of a scaled solution."""
        n_x = self.nx * (self.nodes + 1)
        X = w[:n_x].reshape(self.nodes + 1, self.nx) * self.x_scale
        U = w[n_x:].reshape(self.nodes, self.nu)
        return X, U

    def pack(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The scaled vector of states and excitations."""
        return np.concatenate([(X / self.x_scale).ravel(), U.ravel()])


@dataclass(frozen=True)
class _NLP:
    """The MPC's NLP ``min f(w, P) s.t. g(w, P) = 0``, bounds on w, symbolically, and its
    stage structure (the real-time iteration's)."""

    w: ca.MX
    p: ca.MX
    f: ca.MX
    g: ca.MX
    nodes: int
    interval_s: float
    x_scale: np.ndarray
    staged: StagedNLP


def mpc_nlp(task: Task, options: MPCOptions, control_dt: float) -> _NLP:
    """The MPC's NLP for ``task``'s structure (see the module docstring), before any
    solver."""
    model = task.model
    horizon = task.duration if options.horizon_s is None else float(options.horizon_s)
    if horizon > task.duration + 1e-9:
        raise ParameterError(f"--horizon {horizon:g} s is longer than the task "
                             f"({task.duration:g} s)")
    steps = horizon / control_dt
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ParameterError(f"--horizon {horizon:g} s must be a whole number of control "
                             f"intervals ({control_dt:g} s)")
    nodes = int(round(steps)) if options.nodes is None else int(options.nodes)
    per = round(steps) / nodes
    if abs(per - round(per)) > 1e-9 or round(per) < 1:
        raise ParameterError(f"--mpc-nodes {nodes}: the interval horizon / nodes = "
                             f"{horizon / nodes:g} s must be a whole number of control "
                             f"intervals ({control_dt:g} s)")
    interval = horizon / nodes
    per_step = grid_substeps(task, control_dt) if options.substeps is None else options.substeps
    n_sub = per_step * int(round(per))
    F = interval_function(task, n_sub)
    nx, nu, n_c = model.nx, model.nu, len(task.instance_names)
    x_scale = bound_scale(task.lower, task.upper)
    Ws = ca.MX.sym("wx", nx, nodes + 1)
    Wu = ca.MX.sym("wu", nu, nodes)
    X = ca.repmat(ca.DM(x_scale), 1, nodes + 1) * Ws
    # parameters: t0, h (nodes), c, u_prev, rate weights (nodes), terminal flag, x_ref,
    # reference weight
    t0 = ca.MX.sym("t0")
    h = ca.MX.sym("h", 1, nodes)
    c = ca.MX.sym("c", n_c)
    u_prev = ca.MX.sym("u_prev", nu)
    rate_w = ca.MX.sym("rate_w", 1, nodes)
    final = ca.MX.sym("final")
    x_ref = ca.MX.sym("x_ref", nx)
    w_ref = ca.MX.sym("w_ref")
    P = ca.vertcat(t0, h.T, c, u_prev, rate_w.T, final, x_ref, w_ref)
    starts = t0 + ca.horzcat(ca.MX(0), ca.cumsum(h.T).T[:, :-1]) if nodes > 1 else t0
    x_next, q = F.map(nodes)(X[:, :-1], Wu, starts, h, ca.repmat(c, 1, nodes))
    defects = (X[:, 1:] - x_next) / ca.repmat(ca.DM(x_scale), 1, nodes)
    running = [t for t in task.terms if t.integrand is not None]
    cost = ca.MX(0)
    for i, term in enumerate(running):
        cost += term.weight * ca.sum2(q[i, :])
    rest = ca.MX(0)  # the terms outside the intervals' running costs
    rate_weight = sum(t.weight for t in task.terms if t.control_rate)
    if rate_weight:
        du = Wu - ca.horzcat(u_prev, Wu[:, :-1])
        rest += rate_weight * ca.sum2(rate_w * ca.sum1(du**2))
    t_end = t0 + ca.sum2(h)
    p_end = ca.DM(model.p_default) if task.parameters is None else task.parameters(t_end, c)
    for term in task.terms:
        if term.terminal is not None:
            rest += final * term.weight * term.terminal(X[:, -1], p_end, c)
    rest += w_ref * ca.sumsqr((X[:, -1] - x_ref) / ca.DM(x_scale))
    # the variable order of `pack`: states node by node, then excitations interval by interval
    w = ca.vertcat(ca.vec(Ws), ca.vec(Wu))
    staged = StagedNLP(w, P, Ws, Wu, F, (starts, h, ca.repmat(c, 1, nodes)),
                       tuple(float(t.weight) for t in running), rest, x_scale)
    return _NLP(w, P, cost + rest, ca.vec(defects), nodes, interval, x_scale, staged)


def build_problem(task: Task, options: MPCOptions, control_dt: float) -> _Problem:
    """The MPC's NLP for ``task``'s structure and its solvers (see the module docstring)."""
    nlp = mpc_nlp(task, options, control_dt)
    w, P, cost, g = nlp.w, nlp.p, nlp.f, nlp.g
    model = task.model
    common = {"print_time": False, "error_on_fail": False}
    ipopt = {"print_level": 0, "sb": "yes", "tol": options.tol, "max_iter": options.max_iter,
             "mu_strategy": "adaptive"}
    first = _nlpsol("mpc_first", w, P, cost, g, {**common, "ipopt": ipopt},
                    options.compiled)
    if options.solver == "ipopt":
        warm = {**ipopt, "warm_start_init_point": "yes", "mu_init": 1e-5,
                "warm_start_bound_push": 1e-8, "warm_start_mult_bound_push": 1e-8}
        solver = _nlpsol("mpc", w, P, cost, g, {**common, "ipopt": warm},
                         options.compiled)
    else:
        osqp = {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                         "max_iter": OSQP_MAX_ITER},
                "error_on_fail": False, "warm_start_primal": True}
        qp = {"qrqp": {"print_iter": False, "print_header": False, "print_info": False,
                       "error_on_fail": False},
              "osqp": osqp,
              "hpipm": {"hpipm": dict(HPIPM_OPTIONS), "error_on_fail": False}
              }[options.qp_solver]
        fallback = ("osqp", osqp) if options.qp_solver == "hpipm" else None
        solver = RealTimeIteration(nlp.staged, options.qp_solver, qp, options.compiled,
                                   fallback)
    return _Problem(nlp.nodes, nlp.interval_s, solver, first, model.nx, model.nu,
                    int(P.shape[0]), nlp.x_scale, int(g.numel()))


def _nlpsol(name: str, w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX, opts: dict[str, Any],
            compiled: bool) -> ca.Function:
    """Ipopt on the NLP's functions compiled to C (the disk-cached library of
    :func:`brachium.ocp.nlp.compiled_nlp_library`) or CasADi's virtual machine."""
    if compiled:
        from brachium.ocp.nlp import compiled_nlp_library

        library = compiled_nlp_library(w, f, g, opts, p=p)
        if library is not None:
            return ca.nlpsol(name, "ipopt", str(library), opts)
    return ca.nlpsol(name, "ipopt", {"x": w, "p": p, "f": f, "g": g}, opts)


def _status(solver: ca.Function | RealTimeIteration) -> str:
    """The solver's return status (``unknown`` where CasADi has none to give)."""
    try:
        return str(solver.stats().get("return_status", "unknown"))
    except RuntimeError:  # a solver with no status string to give
        return "unknown"


class MPC:
    """The receding-horizon optimum as a :class:`~brachium.control.controller.Controller`
    (see the module docstring).

    Args:
        options: the horizon, nodes and solver.
        name: the label (default ``mpc``).
    """

    action_mode = "continuous"
    action_map = "linear"

    def __init__(self, options: MPCOptions | None = None, name: str = "mpc",
                 starts: dict[tuple[Any, ...], dict[str, Any]] | None = None) -> None:
        self.options = options or MPCOptions()
        self.name = name
        self.env_options: dict[str, Any] = {}
        self.solve_times: list[float] = []
        #: the CPU time of each step's solve [s] (this thread's: on a shared machine, what
        #: the step costs on a core of its own; the wall time includes waiting for one)
        self.solve_cpu_times: list[float] = []
        self.statuses: list[str] = []
        self._problem: _Problem | None = None
        self._reference: _Problem | None = None
        self._rows: list[dict[str, Any]] = []
        #: the first solves by problem and row task (:meth:`_start_key`); a dict given as
        #: ``starts`` is shared with the other MPCs of the same options given it
        self._starts: dict[tuple[Any, ...], dict[str, Any]] = {} if starts is None else starts
        self.control_dt = 0.0

    # ----------------------------------------------------------------- set-up

    def _key(self, task: Task, control_dt: float) -> tuple[Any, ...]:
        spec = task.spec
        options = tuple((k, v) for k, v in (spec.options if spec else ())
                        if k not in ("initial_deg", "target_deg", "start", "end", "phase"))
        return (task.name, options, control_dt)

    def reset(self, tasks: Sequence[Task], control_dt: float) -> None:
        """Build the NLP (once per task structure) and solve every row's problem from its
        start state to convergence (the nominal optimum; warm start of the first step)."""
        task = tasks[0]
        if task.exo_delay > 0:
            raise NotImplementedError("MPC of a task with a delayed exoskeleton (the delay "
                                      "line is not in the NLP)")
        if task.free_time:
            raise NotImplementedError("MPC of a minimum-time task (free final time)")
        key = self._key(task, control_dt)
        if self._problem is None or self._problem.key != key:
            self._problem = build_problem(task, self.options, control_dt)
            self._problem.key = key
            self._reference = None
            if self._problem.nodes * self._problem.interval_s < task.duration - 1e-9:
                full = MPCOptions(None, None, "ipopt", max_iter=self.options.max_iter,
                                  tol=self.options.tol)
                self._reference = build_problem(task, full, control_dt)
        self.control_dt = control_dt
        self._rows = [self._cached_start(t) for t in tasks]
        if not getattr(self._problem, "warmed", False):  # the QP solver's one-time set-up
            row = self._rows[0]
            P, h = self._parameters(self._problem, row["task"], 0.0, None,
                                    self._x_ref(row, 0.0))
            x0 = row["task"].model.state(**dict(row["task"].initial_state))
            lbx, ubx = self._bounds(self._problem, row["task"], x0, 0.0, h)
            self._problem.solver(x0=row["w"], p=P, lbx=lbx, ubx=ubx, lbg=0, ubg=0,
                                 lam_g0=row["lam_g"], lam_x0=row["lam_x"])
            self._problem.warmed = True

    def _bounds(self, problem: _Problem, task: Task, x0: np.ndarray, t0: float,
                h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """lbx, ubx: the state bounds, the current state at node 0, the final (and held)
        states at the nodes at or past the task's end."""
        model = task.model
        n = problem.nodes
        lb = np.tile(task.lower, (n + 1, 1))
        ub = np.tile(task.upper, (n + 1, 1))
        lb[0] = ub[0] = np.clip(x0, task.lower, task.upper)
        times = t0 + np.concatenate([[0.0], np.cumsum(h)])
        T = task.duration
        held = dict(task.final_state)
        window = times >= T - 1e-9
        if task.hold is not None:
            window |= times >= T - task.hold[0] - 1e-9
            held.update(task.hold[1])
        window[0] = False
        window[1:][h == 0] = False  # past T the nodes repeat the one at T (length-0 intervals)
        for name, value in held.items():
            i = model.state_index(name)
            lb[window, i] = ub[window, i] = value
        lbu = np.tile(model.u_lb, (n, 1))
        ubu = np.tile(model.u_ub, (n, 1))
        # the excitations of intervals past the task's end (length 0) act on nothing: fixed
        # at the lower bound, so that the QP has no free variable without curvature
        lbu[h == 0] = ubu[h == 0] = model.u_lb
        return (np.concatenate([(lb / problem.x_scale).ravel(), lbu.ravel()]),
                np.concatenate([(ub / problem.x_scale).ravel(), ubu.ravel()]))

    def _parameters(self, problem: _Problem, task: Task, t0: float, u_prev: np.ndarray | None,
                    x_ref: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        n = problem.nodes
        T = task.duration
        ends = t0 + problem.interval_s * np.arange(1, n + 1)
        h = np.clip(np.minimum(ends, T) - (ends - problem.interval_s), 0.0, None)
        h[h < 1e-12] = 0.0
        rate_w = np.where(h > 0, 1.0 / problem.interval_s, 0.0)
        if u_prev is None:
            rate_w[0] = 0.0
        reaches = t0 + n * problem.interval_s >= T - 1e-9
        if reaches or x_ref is None:
            x_ref, w_ref = np.zeros(problem.nx), 0.0
        else:
            w_ref = self.options.terminal_weight
        P = np.concatenate([[t0], h, task.instance, np.zeros(problem.nu) if u_prev is None
                            else u_prev, rate_w, [1.0 if reaches else 0.0], x_ref, [w_ref]])
        return P, h

    def _start_key(self, task: Task) -> tuple[Any, ...]:
        """What a row's first solve depends on besides the problem: its task's instance,
        start, final and held states."""
        return (repr(task.spec), tuple(np.asarray(task.instance, dtype=float).tolist()),
                tuple(sorted(dict(task.initial_state).items())),
                tuple(sorted(dict(task.final_state).items())), repr(task.hold))

    def _cached_start(self, task: Task) -> dict[str, Any]:
        """:meth:`_start`, solved once per row task and problem (a suite's jobs reset MPCs
        with the same nominal instances): a copy of the stored row."""
        key = (self._problem.key, self._start_key(task))
        if key not in self._starts:
            self._starts[key] = self._start(task)
        return {**self._starts[key], "task": task}

    def _start(self, task: Task) -> dict[str, Any]:
        """Row state: the first solve to convergence from the task's start state."""
        from brachium.ocp.guess import initial_guess

        problem = self._problem
        x0 = task.model.state(**dict(task.initial_state))
        reference = None
        if self._reference is not None:
            ref = self._reference
            t_x = ref.interval_s * np.arange(ref.nodes + 1)
            xg, ug = initial_guess(task, "task", t_x, t_x[:-1])
            P, h = self._parameters(ref, task, 0.0, None, None)
            lbx, ubx = self._bounds(ref, task, x0, 0.0, h)
            sol = ref.first(x0=np.clip(ref.pack(xg, ug), lbx, ubx), p=P, lbx=lbx, ubx=ubx,
                            lbg=0, ubg=0)
            Xr, _ = ref.unpack(np.asarray(sol["x"]).ravel())
            reference = (t_x, Xr)
        t_x = problem.interval_s * np.arange(problem.nodes + 1)
        if reference is not None:
            xg = np.column_stack([np.interp(t_x, reference[0], reference[1][:, i])
                                  for i in range(problem.nx)])
            _, ug = initial_guess(task, "task", t_x, t_x[:-1])
        else:
            xg, ug = initial_guess(task, "task", t_x, t_x[:-1])
        row = {"task": task, "reference": reference, "u_prev": None}
        P, h = self._parameters(problem, task, 0.0, None, self._x_ref(row, 0.0))
        lbx, ubx = self._bounds(problem, task, x0, 0.0, h)
        sol = problem.first(x0=np.clip(problem.pack(xg, ug), lbx, ubx), p=P, lbx=lbx,
                            ubx=ubx, lbg=0, ubg=0)
        row.update(w=np.asarray(sol["x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
                   lam_x=np.asarray(sol["lam_x"]).ravel(), t_solved=0.0,
                   first_status=_status(problem.first))
        return row

    def _x_ref(self, row: dict[str, Any], t_end_from: float) -> np.ndarray | None:
        if row["reference"] is None:
            return None
        t_ref, X_ref = row["reference"]
        t_end = min(t_end_from + self._problem.nodes * self._problem.interval_s,
                    float(t_ref[-1]))
        return np.array([np.interp(t_end, t_ref, X_ref[:, i]) for i in range(X_ref.shape[1])])

    # ----------------------------------------------------------------- stepping

    def _shifted(self, problem: _Problem, row: dict[str, Any], t0: float) -> np.ndarray:
        """The previous solution shifted to start at ``t0`` (states and excitations
        interpolated in time; past the end the last values held)."""
        X, U = problem.unpack(row["w"])
        dt = t0 - row["t_solved"]
        if dt <= 0:
            return row["w"]
        grid = problem.interval_s * np.arange(problem.nodes + 1)
        new = grid + dt
        Xs = np.column_stack([np.interp(new, grid, X[:, i]) for i in range(problem.nx)])
        index = np.clip(np.searchsorted(grid[:-1], new[:-1] + 1e-12, side="right") - 1, 0,
                        problem.nodes - 1)
        return problem.pack(Xs, U[index])

    def _shifted_duals(self, problem: _Problem, row: dict[str, Any], t0: float
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The previous multipliers shifted by the whole intervals elapsed (the dynamics'
        by interval, the bounds' by node and interval; the last ones repeated)."""
        k = int(round((t0 - row["t_solved"]) / problem.interval_s))
        if k <= 0:
            return row["lam_g"], row["lam_x"]

        def shift(values: np.ndarray, rows: int, cols: int) -> np.ndarray:
            block = values.reshape(rows, cols)
            moved = np.vstack([block[k:], np.repeat(block[-1:], min(k, rows), axis=0)])
            return moved[:rows].ravel()

        n, nx, nu = problem.nodes, problem.nx, problem.nu
        lam_x = row["lam_x"]
        lam_x = np.concatenate([shift(lam_x[: nx * (n + 1)], n + 1, nx),
                                shift(lam_x[nx * (n + 1):], n, nu)])
        return shift(row["lam_g"], n, nx), lam_x

    def act(self, t: np.ndarray, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Solve every row's problem from its measured state (one SQP step with ``rti``)
        and return the first interval's excitations as actions."""
        problem = self._problem
        out = np.zeros((len(t), problem.nu))
        for i, row in enumerate(self._rows):
            task, t0 = row["task"], float(t[i])
            P, h = self._parameters(problem, task, t0, row["u_prev"], self._x_ref(row, t0))
            lbx, ubx = self._bounds(problem, task, x[i], t0, h)
            w0 = np.clip(self._shifted(problem, row, t0), lbx, ubx)
            lam_g0, lam_x0 = self._shifted_duals(problem, row, t0)
            start, cpu = time.perf_counter(), time.thread_time()
            sol = problem.solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0, ubg=0,
                                 lam_g0=lam_g0, lam_x0=lam_x0)
            self.solve_times.append(time.perf_counter() - start)
            self.solve_cpu_times.append(time.thread_time() - cpu)
            self.statuses.append(_status(problem.solver))
            w = np.asarray(sol["x"]).ravel()
            if not np.all(np.isfinite(w)):  # keep the shifted guess rather than NaNs
                w = w0
            else:
                row["lam_g"] = np.asarray(sol["lam_g"]).ravel()
                row["lam_x"] = np.asarray(sol["lam_x"]).ravel()
            row["w"], row["t_solved"] = w, t0
            _, U = problem.unpack(w)
            u = np.clip(U[0], task.model.u_lb, task.model.u_ub)
            row["u_prev"] = u
            out[i] = u
        muscles = self._rows[0]["task"].model.muscle_controls
        return excitation_action(out[:, muscles])


__all__ = ["HPIPM_OPTIONS", "MPC", "OSQP_MAX_ITER", "QP_SOLVERS", "SOLVERS", "MPCOptions",
           "build_problem", "interval_function"]
