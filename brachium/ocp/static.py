"""Static optimisation: the activations that produce given joint accelerations.

For an initial guess: at each time point, ``min Σ a² + w Σ (q''(x, a) - q''_ref)²`` over
activations in [0, 1], with the joint angles and velocities fixed (the acceleration match is a
penalty, so that points the muscles cannot serve still get an answer). One NLP for all points
(CasADi ``map``), Ipopt.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.models.model import Model


def static_activations(model: Model, x: np.ndarray, qdd: np.ndarray, p: np.ndarray,
                       weight: float = 1e2) -> np.ndarray:
    """Activations (len(x), n_muscles) [-] that give the accelerations ``qdd`` [rad/s²].

    Args:
        model: a rigid-tendon model with activations as states ``a_*`` or controls ``a_*``.
        x: states (N, nx); their angles and velocities are kept, activation entries replaced.
        qdd: joint accelerations (N, n_joints), the joints in the order of the ``omega_*``
            states.
        p: parameters (np,).
        weight: penalty on the squared acceleration mismatch [(rad/s²)⁻²].
    """
    if any(n.startswith("fT_") for n in model.states):
        raise ParameterError("static optimisation supports rigid tendons only")
    acc_rows = [i for i, n in enumerate(model.states) if n.startswith("omega_")]
    a_states = [i for i, n in enumerate(model.states) if n.startswith("a_")]
    a_controls = [i for i, n in enumerate(model.controls) if n.startswith("a_")]
    u_of_a = [model.control_index(f"u_{model.states[i][2:]}") for i in a_states]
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
