"""Turn a :class:`Task` and a :class:`Transcription` into an NLP, solve it, and return a
:class:`Solution`."""

from __future__ import annotations

import sys
import warnings

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice
from brachium.models.delay import fill_history, require_delays
from brachium.models.schedule_rollout import compile_schedule_rollout
from brachium.models.simulate import simulate
from brachium.models.stepping import safe_rk4_substeps
from brachium.ocp.guess import initial_guess, interpolate_guess
from brachium.ocp.nlp import NLP, bound_scale
from brachium.ocp.solution import Solution, SolverOptions
from brachium.ocp.transcriptions import Transcription
from brachium.tasks import Task, task_metrics
from brachium.tasks.metrics import HOLD_SUBSTEPS
from brachium.trajectory import Trajectory

HESSIANS = ("exact", "limited-memory")


DYNAMICS = ("explicit", "implicit")


def solve(task: Task, scheme: Transcription, *, guess: Trajectory | str = "task",
          options: SolverOptions | None = None, dynamics: str = "explicit") -> Solution:
    """Solve ``task`` transcribed by ``scheme`` with Ipopt.

    Args:
        task: the problem.
        scheme: the transcription (its number of intervals sets the mesh).
        guess: a previous Trajectory to warm-start from (interpolated to the new mesh), or
            one of ``task``, ``bounds``, ``simulation`` (see :func:`initial_guess`).
        options: solver settings.
        dynamics: ``explicit`` collocates ``x' = f(x, u, p)``; ``implicit`` adds the state
            derivatives as variables at the collocation points and imposes the model's implicit
            residual ``r(x, x', u, p) = 0`` (for a compliant tendon, De Groote et al. 2016's
            force-equilibrium form, with no division by activation × force–length).

    A failed solve is data: the returned Solution holds the last iterate, ``success`` False and
    Ipopt's status; raising is the caller's choice.
    """
    options = options or SolverOptions()
    check_choice("hessian", options.hessian, HESSIANS)
    check_choice("dynamics", dynamics, DYNAMICS)
    if dynamics == "implicit" and not scheme.supports_implicit:
        raise ParameterError(f"scheme {scheme.name!r} integrates explicitly; implicit dynamics "
                             "need a collocation scheme (trapezoidal, hermite-simpson, radau)")
    model = task.model
    grid = scheme.grid()
    if task.exo_delay > 0:
        delay_steps(task, scheme)  # refuse what the scheme cannot honour before any work
    nx, nu = model.nx, model.nu
    n_x, n_u = len(grid.tau_x), len(grid.tau_u)
    nlp = NLP()

    if task.free_time:
        T = nlp.variable("T", 1, 1, task.time_bounds[0], task.time_bounds[1], task.duration)
    else:
        T = ca.MX(task.duration)
    t_x = T * ca.DM(grid.tau_x).T
    t_u = T * ca.DM(grid.tau_u).T
    h = T / scheme.intervals

    lb = np.tile(task.lower[:, None], (1, n_x))
    ub = np.tile(task.upper[:, None], (1, n_x))
    for name, value in task.initial_state.items():
        lb[model.state_index(name), 0] = ub[model.state_index(name), 0] = value
    for name, value in task.final_state.items():
        lb[model.state_index(name), -1] = ub[model.state_index(name), -1] = value
    if task.hold is not None:
        hold_time, values = task.hold
        inside = grid.tau_x >= 1.0 - hold_time / task.duration - 1e-12
        for name, value in values.items():
            lb[model.state_index(name), inside] = ub[model.state_index(name), inside] = value

    t_guess_x = grid.tau_x * task.duration
    t_guess_u = grid.tau_u * task.duration
    if isinstance(guess, Trajectory):
        x_init, u_init = interpolate_guess(guess, task, t_guess_x, t_guess_u)
    else:
        x_init, u_init = initial_guess(task, guess, t_guess_x, t_guess_u)
    x_scale = bound_scale(task.lower, task.upper)
    X = nlp.variable("X", nx, n_x, lb, ub, x_init.T, x_scale)
    U = nlp.variable("U", nu, n_u, model.u_lb, model.u_ub, u_init.T)

    schedule = task.parameter_function()
    P_x = schedule.map(n_x)(t_x)
    P_u = schedule.map(n_u)(t_u)
    if task.exo_delay > 0:
        P_x, P_u = _delayed_parameters(task, scheme, X, P_x, P_u)
    f = model.dynamics
    scale = ca.DM(x_scale)
    if dynamics == "implicit":
        xd, ud, pd = scheme.derivative_inputs(X, U, P_x, P_u)
        n_d = xd.shape[1]
        xd0, ud0, pd0 = (np.asarray(v) for v in scheme.derivative_inputs(
            x_init.T, u_init.T, task.parameter_values(t_guess_x).T,
            task.parameter_values(t_guess_u).T))
        z_init = np.asarray(f.map(n_d)(xd0, ud0, pd0))
        z_scale = np.maximum(np.max(np.abs(z_init), axis=1), x_scale / task.duration)
        Z = nlp.variable("Z", nx, n_d, -np.inf, np.inf, z_init, z_scale)
        residual = model.implicit.map(n_d)(xd, Z, ud, pd)
        nlp.constrain(residual / ca.repmat(ca.DM(z_scale), 1, n_d))
        defects = scheme.collocation_defects(Z, X, h)
    for name in task.periodic:
        i = model.state_index(name)
        nlp.constrain((X[i, -1] - X[i, 0]) / x_scale[i])

    running = [task.bound(term.integrand) for term in task.terms if term.integrand is not None]
    if dynamics == "implicit":
        integrals = [scheme.integral(L, t_x, t_u, X, U, P_x, P_u, h, f) for L in running]
    else:
        defects, integrals = scheme.defects_and_integrals(f, running, t_x, t_u, X, U, P_x,
                                                          P_u, h)
    integral_of = iter(integrals)
    values: dict[str, ca.MX] = {}
    for term in task.terms:
        value = ca.MX(0)
        if term.integrand is not None:
            value += next(integral_of)
        if term.terminal is not None:
            value += task.bound(term.terminal)(X[:, -1], P_x[:, -1])
        if term.control_rate:
            value += scheme.control_rate(U, t_u)
        values[term.name] = value
    nlp.constrain(defects / ca.repmat(scale, 1, defects.shape[1]))
    nlp.constrain(scheme.control_constraints(U))
    objective = sum(term.weight * values[term.name] for term in task.terms)
    if task.free_time:
        values["final_time"] = T
        objective = objective + T

    ipopt = {"tol": options.tol, "max_iter": options.max_iter,
             "hessian_approximation": options.hessian,
             "linear_solver": options.linear_solver}
    result = nlp.solve(objective, ipopt, expand=options.expand,
                       progress=sys.stderr if options.print_progress else None,
                       compiled=options.compiled)

    blocks = nlp.unscaled(result.w)
    term_fn = ca.Function("terms", [nlp.w], [ca.vertcat(*values.values())])
    term_values = dict(zip(values, np.asarray(term_fn(result.w)).ravel().tolist(), strict=True))
    T_opt = float(blocks["T"][0, 0]) if task.free_time else task.duration
    traj = _trajectory(task, scheme, blocks["X"], blocks["U"], T_opt, result.success,
                       result.status, dynamics)
    consistency = dynamic_consistency(task, scheme, traj, blocks["U"], T_opt, x_scale)
    return Solution(
        trajectory=traj, success=result.success, status=result.status,
        iterations=result.iterations, solve_time_s=result.solve_time,
        build_time_s=result.build_time, objective=result.objective, cost_terms=term_values,
        max_constraint_violation=result.max_violation,
        dynamic_consistency_error=consistency, metrics=task_metrics(task, traj),
        scheme=repr(scheme), intervals=scheme.intervals, history=result.history,
        compiled=result.compiled,
    )


def delay_steps(task: Task, scheme: Transcription) -> int:
    """The exoskeleton delay in state-grid steps ``m`` (δ = m × spacing); ParameterError naming
    the task feature and the scheme when the scheme cannot honour it."""
    require_delays(task.model)
    grid = scheme.grid()
    if task.free_time:
        raise ParameterError("an exoskeleton delay needs a fixed final time; the task has "
                             "minimum_time (free final time)")
    if not grid.equally_spaced:
        raise ParameterError(
            f"an exoskeleton delay (exo_delay={task.exo_delay} s) needs equally spaced state "
            f"points; scheme {scheme.name!r} has none (use trapezoidal, hermite-simpson or "
            "multiple-shooting)"
        )
    spacing = task.duration / (len(grid.tau_x) - 1)
    m = task.exo_delay / spacing
    if abs(m - round(m)) > 1e-6 or round(m) < 1:
        raise ParameterError(
            f"exo_delay must be a positive multiple of the grid spacing {spacing:.6g} s "
            f"({scheme.name}, {scheme.intervals} intervals), got {task.exo_delay} s"
        )
    return round(m)


def _delayed_parameters(task: Task, scheme: Transcription, X: ca.MX, P_x: ca.MX, P_u: ca.MX
                        ) -> tuple[ca.MX, ca.MX]:
    """Fill the model's delayed parameters (:mod:`brachium.models.delay`) with the state ``m``
    points earlier (before t = 0: the initial state, or the end of the cycle for a periodic
    task), at the state points and at the control points that coincide with them."""
    model = task.model
    m = delay_steps(task, scheme)
    n_x = X.shape[1]
    P_x, P_u = ca.MX(P_x), ca.MX(P_u)
    P_x[model.delay_switch, :] = 1
    P_u[model.delay_switch, :] = 1
    on_states = scheme.grid().controls_on_states
    for link in model.delays:
        row = X[link.state, :]
        if task.periodic:
            earlier = [row[k - m] if k >= m else row[k - m + n_x - 1] for k in range(n_x)]
        else:
            earlier = [row[k - m] if k >= m else row[0] for k in range(n_x)]
        P_x[link.parameter, :] = ca.horzcat(*earlier)
        if on_states is not None:
            P_u[link.parameter, :] = ca.horzcat(*[earlier[k] for k in on_states])
    return P_x, P_u


def _trajectory(task: Task, scheme: Transcription, X: np.ndarray, U: np.ndarray, T: float,
                success: bool, status: str, dynamics: str) -> Trajectory:
    model = task.model
    grid = scheme.grid()
    t = grid.tau_x * T
    U = np.clip(U, model.u_lb[:, None], model.u_ub[:, None])  # Ipopt relaxes bounds by ~1e-8
    u = np.clip(scheme.controls_at_states(U).T, model.u_lb, model.u_ub)
    p = task.parameter_values(t)
    if task.exo_delay > 0:  # the same θ(t - δ) the optimiser used, for the outputs
        p = fill_history(model, p, t, t, X.T, task.exo_delay,
                         period=T if task.periodic else None)
    y = np.asarray(model.output_function.map(len(t))(X, u.T, p.T)).T
    meta = {"model": model.name, "model_options": dict(model.options),
            "task": dict(task.metadata), "scheme": repr(scheme), "status": status,
            "dynamics": dynamics,
            "source": "brachium.ocp.solve"}
    if scheme.hold_substeps is not None:  # held controls: scored as they were integrated
        meta[HOLD_SUBSTEPS] = int(scheme.hold_substeps)
    return Trajectory(t, X.T.copy(), u, y.reshape(len(t), len(model.outputs)), model.states,
                      model.controls, model.outputs, meta, complete=success)


def dynamic_consistency(task: Task, scheme: Transcription, traj: Trajectory, U: np.ndarray,
                        T: float, x_scale: np.ndarray) -> float:
    """Re-integrate the optimal controls from the optimal initial state and return the largest
    state difference at the mesh nodes, each state divided by its scale [-].

    The controls follow the scheme's own interpolant, sampled at the midpoints of a grid 20
    times finer than the control samples and held over each fine step; the parameters are the
    task's schedule at the same midpoints. The integrator is RK4 on that fine grid in one call
    of compiled C (:func:`brachium.models.schedule_rollout.compile_schedule_rollout`). Its own
    error is O(h^4) with h = T / (20 × control samples): on the reach (Hermite–Simpson, 100
    intervals) it agrees with CVODES at rtol = atol = 1e-12 to 2e-8 rad, whereas the CVODES
    run at 1e-8 used before, restarted at each of the 4000 fine steps, carried ~7e-5 rad of
    its own error, which dominated the figure (2.8e-5 then, 5.8e-7 now: the collocation error
    proper). Without a C compiler, or if the RK4 run turns non-finite, CVODES
    (rtol = atol = 1e-8) integrates the same controls as before.

    With an exoskeleton delay the state before t = 0 is the initial state, also for a periodic
    task, whose optimum instead takes it from the end of the cycle: the first δ seconds then
    differ by construction.
    """
    grid = scheme.grid()
    model = task.model
    U = np.clip(U, model.u_lb[:, None], model.u_ub[:, None])  # Ipopt relaxes bounds by ~1e-8
    n_fine = 20 * max(len(grid.tau_u), 2)
    dt = T / n_fine

    def excitation(t: np.ndarray) -> np.ndarray:
        tau = (np.asarray(t) + dt / 2) / T
        values = scheme.control_interpolant(U, tau).T
        return np.clip(values, model.u_lb, model.u_ub)

    def schedule(i: int):
        return lambda t: task.parameter_values(np.asarray(t))[:, i]

    nodes_t = grid.tau_x[grid.nodes] * T
    t = dt * np.arange(n_fine + 1)
    x_sim = None
    if task.exo_delay == 0:
        with warnings.catch_warnings():  # no compiler or cache: CVODES below, as before
            warnings.simplefilter("ignore", RuntimeWarning)
            rollout = compile_schedule_rollout(model)
        if rollout.backend == "c":
            P = task.parameter_values(t[:-1] + dt / 2)
            x = rollout(traj.x[0], excitation(t[:-1]), P, dt, safe_rk4_substeps(model, dt))
            if np.all(np.isfinite(x)):
                x_sim = x
    if x_sim is None:
        params = {name: schedule(i) for i, name in enumerate(model.parameters)}
        if task.exo_delay > 0:  # feedback on the past: RK4 stepping on the fine grid
            sim = simulate(model, traj.x[0], excitation, T, dt=dt, parameters=params,
                           exo_delay=task.exo_delay)
        else:
            sim = simulate(model, traj.x[0], excitation, T, dt=dt, method="cvodes",
                           parameters=params)
        if not sim.complete:
            return float("inf")
        t, x_sim = sim.t, sim.x
    x_nodes = np.column_stack([np.interp(nodes_t, t, x_sim[:, i]) for i in range(model.nx)])
    x_opt = traj.x[grid.nodes]
    return float(np.max(np.abs(x_nodes - x_opt) / x_scale))
