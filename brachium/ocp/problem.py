"""Turn a :class:`Task` and a :class:`Transcription` into an NLP, solve it, and return a
:class:`Solution`."""

from __future__ import annotations

import sys

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice
from brachium.models.export import compile_schedule_rollout
from brachium.models.simulate import simulate
from brachium.ocp.nlp import NLP, bound_scale
from brachium.ocp.solution import Solution, SolverOptions
from brachium.ocp.task import Task
from brachium.ocp.transcriptions import Transcription
from brachium.trajectory import Trajectory

HESSIANS = {"exact": "exact", "limited-memory": "limited-memory"}


def interpolate_guess(previous: Trajectory, task: Task, t: np.ndarray,
                      t_u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States at ``t`` and controls at ``t_u`` from a previous Trajectory (time rescaled to
    the task's duration, values linearly interpolated)."""
    model = task.model
    if tuple(previous.state_names) != model.states:
        raise ParameterError(
            f"the warm start has states {list(previous.state_names)}, the task's model "
            f"{list(model.states)}"
        )
    s = previous.t / previous.t[-1] * (t[-1] if len(t) else task.duration)
    x = np.column_stack([np.interp(t, s, previous.x[:, i]) for i in range(model.nx)])
    u = np.column_stack([np.interp(t_u, s, previous.u[:, i]) for i in range(model.nu)])
    return x, u


DYNAMICS = ("explicit", "implicit")


GUESSES = ("task", "bounds", "simulation")


def initial_guess(task: Task, kind: str, t_x: np.ndarray, t_u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """States at ``t_x`` and controls at ``t_u`` [s] for the initial guess ``kind``:

    - ``task``: the task's own (for the arm: inverse kinematics of the path, activations 0.1;
      for the reach: a smooth-step angle profile);
    - ``bounds``: the middle of finite state bounds (0 where unbounded), with the fixed initial
      and final values, controls at the middle of their bounds;
    - ``simulation``: a forward simulation (CVODES) from the task's initial state (the model's
      default where the task leaves a state free) with constant controls of 0.1.
    """
    check_choice("initial guess", kind, GUESSES)
    model = task.model
    if kind == "task":
        x, u = task.guess(t_x)
        if len(t_u) != len(t_x) or not np.array_equal(t_u, t_x):  # one call where they coincide
            u = task.guess(t_u)[1]
        return x, u
    u_mid = np.clip(np.full(model.nu, 0.1), model.u_lb, model.u_ub)
    if kind == "bounds":
        lo, hi = task.lower, task.upper
        mid = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2, 0.0)
        x = np.tile(mid, (len(t_x), 1))
        for values, row in ((task.initial_state, 0), (task.final_state, -1)):
            for name, value in values.items():
                x[row, model.state_index(name)] = value
        return x, np.tile((model.u_lb + model.u_ub) / 2, (len(t_u), 1))
    x0 = model.state(**task.initial_state)
    params = task.parameter_values(np.array([0.0]))[0]
    sim = simulate(model, x0, u_mid, task.duration, dt=task.duration / 200, method="cvodes",
                   parameters=dict(zip(model.parameters, params, strict=True)))
    if not sim.complete:
        raise ParameterError(f"the forward-simulation guess failed: {sim.metadata['error']}")
    x = np.column_stack([np.interp(t_x, sim.t, sim.x[:, i]) for i in range(model.nx)])
    return np.clip(x, task.lower, task.upper), np.tile(u_mid, (len(t_u), 1))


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

    P_x = task.parameters.map(n_x)(t_x)
    P_u = task.parameters.map(n_u)(t_u)
    if task.exo_delay > 0:
        P_x, P_u = _delayed_parameters(task, scheme, X, P_x, P_u, bool(task.periodic))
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

    running = [term.integrand for term in task.terms if term.integrand is not None]
    if dynamics == "implicit":
        integrals = [scheme.integral(L, t_x, t_u, X, U, P_x, P_u, h, f) for L in running]
    else:
        defects, integrals = scheme.defects_and_integrals(f, running, t_x, t_u, X, U, P_x,
                                                          P_u, h)
    integral_of = dict(zip([id(L) for L in running], integrals, strict=True))
    values: dict[str, ca.MX] = {}
    for term in task.terms:
        value = ca.MX(0)
        if term.integrand is not None:
            value += integral_of[id(term.integrand)]
        if term.terminal is not None:
            value += term.terminal(X[:, -1], P_x[:, -1])
        if term.control_rate:
            value += scheme.control_rate(U, t_u)
        values[term.name] = value
    nlp.constrain(defects / ca.repmat(scale, 1, defects.shape[1]))
    objective = sum(term.weight * values[term.name] for term in task.terms)
    if task.free_time:
        values["final_time"] = T
        objective = objective + T

    ipopt = {"tol": options.tol, "max_iter": options.max_iter,
             "hessian_approximation": HESSIANS[options.hessian],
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
        dynamic_consistency_error=consistency, metrics=task.metrics(traj),
        scheme=repr(scheme), intervals=scheme.intervals, history=result.history,
    )


def _delayed_parameters(task: Task, scheme: Transcription, X: ca.MX, P_x: ca.MX, P_u: ca.MX,
                        periodic: bool) -> tuple[ca.MX, ca.MX]:
    """Fill ``exo_delayed_<joint>`` with θ(t - δ) on the grid: the state ``m`` points earlier,
    where δ = m × the spacing of the state points (before t = 0: the initial state, or the end
    of the cycle for a periodic task)."""
    if task.free_time:
        raise NotImplementedError("an exoskeleton delay with a free final time is not supported")
    if scheme.name not in ("trapezoidal", "hermite-simpson", "multiple-shooting"):
        raise NotImplementedError(
            f"an exoskeleton delay needs equally spaced state points; scheme {scheme.name!r} "
            "has none (use trapezoidal, hermite-simpson or multiple-shooting)"
        )
    model = task.model
    n_x = X.shape[1]
    spacing = task.duration / (n_x - 1)
    m = task.exo_delay / spacing
    if abs(m - round(m)) > 1e-6 or round(m) < 1:
        raise ParameterError(
            f"exo_delay must be a positive multiple of the grid spacing {spacing:.6g} s "
            f"({scheme.name}, {scheme.intervals} intervals), got {task.exo_delay} s"
        )
    m = round(m)
    P_x, P_u = ca.MX(P_x), ca.MX(P_u)
    P_x[model.parameter_index("exo_delay_on"), :] = 1
    P_u[model.parameter_index("exo_delay_on"), :] = 1
    for joint in ("shoulder", "elbow"):
        name = f"theta_{joint}"
        if f"exo_delayed_{joint}" not in model.parameters or name not in model.states:
            continue
        row = X[model.state_index(name), :]
        if periodic:
            earlier = [row[k - m] if k >= m else row[k - m + n_x - 1] for k in range(n_x)]
        else:
            earlier = [row[k - m] if k >= m else row[0] for k in range(n_x)]
        r = model.parameter_index(f"exo_delayed_{joint}")
        P_x[r, :] = ca.horzcat(*earlier)
        if scheme.name == "multiple-shooting":
            P_u[r, :] = ca.horzcat(*earlier[:-1])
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
        p[:, model.parameter_index("exo_delay_on")] = 1.0
        for joint in ("shoulder", "elbow"):
            if f"exo_delayed_{joint}" in model.parameters and f"theta_{joint}" in model.states:
                theta = X[model.state_index(f"theta_{joint}")]
                lag = t - task.exo_delay
                if task.periodic:
                    lag = np.where(lag < 0, lag + T, lag)
                p[:, model.parameter_index(f"exo_delayed_{joint}")] = np.interp(
                    lag, t, theta, left=theta[0])
    y = np.asarray(model.output_function.map(len(t))(X, u.T, p.T)).T
    meta = {"model": model.name, "model_options": dict(model.options),
            "task": dict(task.metadata), "scheme": repr(scheme), "status": status,
            "dynamics": dynamics,
            "source": "brachium.ocp.solve"}
    return Trajectory(t, X.T.copy(), u, y.reshape(len(t), len(model.outputs)), model.states,
                      model.controls, model.outputs, meta, complete=success)


def dynamic_consistency(task: Task, scheme: Transcription, traj: Trajectory, U: np.ndarray,
                        T: float, x_scale: np.ndarray) -> float:
    """Re-integrate the optimal controls from the optimal initial state and return the largest
    state difference at the mesh nodes, each state divided by its scale [-].

    The controls follow the scheme's own interpolant, sampled at the midpoints of a grid 20
    times finer than the control samples and held over each fine step; the parameters are the
    task's schedule at the same midpoints. The integrator is RK4 on that fine grid in one call
    of compiled C (:func:`brachium.models.export.compile_schedule_rollout`); its own error is
    O(h^4) with h = T / (20 × control samples), four or more orders of magnitude below the
    collocation errors this measures (on the reach and the circle the figure agrees with the
    earlier CVODES re-simulation, rtol = atol = 1e-8, to better than 1e-9). Without a C
    compiler, or if the RK4 run turns non-finite, CVODES integrates the same controls.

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
        rollout = compile_schedule_rollout(model)
        if rollout.backend == "c":
            P = task.parameter_values(t[:-1] + dt / 2)
            x = rollout(traj.x[0], excitation(t[:-1]), P, dt)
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
