"""Initial guesses of the NLP: from the task's nominal joint path, from bounds, from a forward
simulation, or from a previous Trajectory.

The path guess takes the task's ``joint_path`` (velocities and accelerations by differences)
and, for rigid tendons, the activations of a *static optimisation*: at each time point
``min Σ a² + w Σ (q''(x, a) - q''_ref)²`` over activations in [0, 1], with the joint angles and
velocities fixed (the acceleration match is a penalty, so that points the muscles cannot serve
still get an answer); one NLP for all points (CasADi ``map``), Ipopt.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice
from brachium.models.model import Model
from brachium.models.musculature import equilibrate_tendons
from brachium.models.simulate import simulate
from brachium.tasks import Task
from brachium.trajectory import Trajectory

GUESSES = ("task", "bounds", "simulation")
#: the activation of guesses where static optimisation does not apply
GUESS_LEVEL = 0.1


def static_activations(model: Model, x: np.ndarray, qdd: np.ndarray, p: np.ndarray,
                       weight: float = 1e2) -> np.ndarray:
    """Activations (len(x), n_muscles) [-] that give the accelerations ``qdd`` [rad/s²].

    Args:
        model: a rigid-tendon model with activations as states ``a_*`` or controls ``a_*``.
        x: states (N, nx); their angles and velocities are kept, activation entries replaced.
        qdd: joint accelerations (N, n_joints), in the order of ``model.speeds``.
        p: parameters (np,).
        weight: penalty on the squared acceleration mismatch [(rad/s²)⁻²].
    """
    if model.tendon_states:
        raise ParameterError("static optimisation supports rigid tendons only")
    acc_rows = list(model.speeds)
    a_states = list(model.activation_states)
    a_controls = [] if a_states else list(model.muscle_controls)
    u_of_a = list(model.muscle_controls)  # the excitation of each activation state
    n_m = len(a_states) or len(a_controls)
    n = len(x)
    a = ca.SX.sym("a", n_m)
    xk = ca.SX.sym("x", model.nx)
    target = ca.SX.sym("qdd", len(acc_rows))
    x_full = ca.SX(xk)
    u_full = ca.SX.zeros(model.nu)
    if a_states:
        for j, (i, k) in enumerate(zip(a_states, u_of_a, strict=True)):
            x_full[i] = a[j]
            u_full[k] = a[j]  # steady: excitation equals activation
    else:
        for j, k in enumerate(a_controls):
            u_full[k] = a[j]
    f = model.dynamics(x_full, u_full, p)
    mismatch = ca.vertcat(*[f[i] for i in acc_rows]) - target
    point = ca.Function("point", [a, xk, target], [ca.sumsqr(a) + weight * ca.sumsqr(mismatch)])
    A = ca.MX.sym("A", n_m, n)
    cost = ca.sum2(point.map(n)(A, ca.DM(x.T), ca.DM(qdd.T)))
    solver = ca.nlpsol("static", "ipopt", {"x": ca.vec(A), "f": cost},
                       {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    sol = solver(x0=0.1, lbx=0.0, ubx=1.0)
    return np.asarray(sol["x"]).reshape((n_m, n), order="F").T


def path_guess(task: Task, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (len(t), nx) and controls (len(t), nu) along the task's ``joint_path``.

    Coordinates from the path, speeds by differences; activations: the task's
    ``guess_activation`` level (excitations equal), or, when that is None, static optimisation
    for rigid tendons and :data:`GUESS_LEVEL` with every tendon in equilibrium for compliant
    ones.
    """
    model = task.model
    t = np.asarray(t, dtype=float)
    c = np.tile(task.instance, (len(t), 1)).T
    q = np.asarray(task.joint_path.map(len(t))(t[None, :], c)).T
    qd = np.gradient(q, t, axis=0) if len(t) > 2 else np.zeros_like(q)
    x = np.tile(model.state(**task.initial_state), (len(t), 1))
    x[:, list(model.coordinates)] = q
    x[:, list(model.speeds)] = qd
    a_states = list(model.activation_states)
    level = task.guess_activation
    if level is not None or model.tendon_states:
        level = GUESS_LEVEL if level is None else level
        x[:, a_states] = level
        if task.guess_activation is None:
            x = np.array([equilibrate_tendons(model, row) for row in x])
        return x, np.full((len(t), model.nu), level)
    qdd = np.gradient(qd, t, axis=0) if len(t) > 2 else np.zeros_like(q)
    p = task.parameter_values(np.array([0.0]))[0]
    a = static_activations(model, x, qdd, p)
    if a_states:
        x[:, a_states] = a
    return x, a  # the controls: excitations equal to the steady activations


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


def initial_guess(task: Task, kind: str, t_x: np.ndarray, t_u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """States at ``t_x`` and controls at ``t_u`` [s] for the initial guess ``kind``:

    - ``task``: along the task's joint path (:func:`path_guess`; for the arm: inverse
      kinematics of the path with static-optimisation activations; for the reach: a smooth-step
      angle profile), or the ``bounds`` guess for a task without a path;
    - ``bounds``: the middle of finite state bounds (0 where unbounded), with the fixed initial
      and final values, controls at the middle of their bounds;
    - ``simulation``: a forward simulation (CVODES) from the task's initial state (the model's
      default where the task leaves a state free) with constant controls of 0.1.
    """
    check_choice("initial guess", kind, GUESSES)
    model = task.model
    if kind == "task" and task.joint_path is not None:
        x, u = path_guess(task, t_x)
        if len(t_u) != len(t_x) or not np.array_equal(t_u, t_x):  # one call where they coincide
            u = path_guess(task, t_u)[1]
        return x, u
    u_mid = np.clip(np.full(model.nu, GUESS_LEVEL), model.u_lb, model.u_ub)
    if kind in ("bounds", "task"):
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
