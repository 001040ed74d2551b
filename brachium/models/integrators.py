"""The one fixed-step integrator: classical fourth-order Runge–Kutta (Kutta 1901).

Every fixed-step integration in brachium is built here: forward simulation
(:func:`brachium.models.simulate.simulate`), the compiled steppers and rollouts
(:mod:`brachium.models.compiled`, :mod:`brachium.models.rollout`), multiple shooting
(:mod:`brachium.ocp.transcriptions.shooting`) and the reinforcement-learning environments,
whose rewards integrate the tasks' running-cost integrands alongside the state with the same
stages (the quadratures).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca

from brachium.models.model import FUNCTION_OPTIONS, Model

#: ``rhs(t, z) -> dz/dt`` on SX
RightHandSide = Callable[[ca.SX, ca.SX], ca.SX]


def rk4_expression(rhs: RightHandSide, z0: ca.SX, t0: ca.SX | float, h: ca.SX | float,
                   n_substeps: int = 1) -> ca.SX:
    """``z(t0 + h)`` after ``n_substeps`` RK4 steps of ``h / n_substeps`` (symbolic)."""
    dt = h / n_substeps
    z, t = z0, t0
    for _ in range(n_substeps):
        k1 = rhs(t, z)
        k2 = rhs(t + dt / 2, z + dt / 2 * k1)
        k3 = rhs(t + dt / 2, z + dt / 2 * k2)
        k4 = rhs(t + dt, z + dt * k3)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = t + dt
    return z


def rk4_step(model: Model, dt: float, n_substeps: int = 1, *, rolled: bool = False
             ) -> ca.Function:
    """CasADi function ``(x, u, p) -> x_next``: ``n_substeps`` RK4 steps spanning ``dt`` [s],
    ``u`` and ``p`` held constant.

    ``rolled=False``: one SX expression with the substeps unrolled. ``rolled=True`` (and
    ``n_substeps > 1``): an MX function, a CasADi ``fold`` over one substep of
    ``dt / n_substeps``, whose generated C holds the substep once and loops over it (a
    compliant arm's 32 substeps compile in seconds instead of minutes). Both evaluate the
    same floating-point operations in the same order.
    """
    if rolled and n_substeps > 1:
        substeps = rk4_step(model, dt / n_substeps).fold(n_substeps)
        xm = ca.MX.sym("x", model.nx)
        um = ca.MX.sym("u", model.nu)
        pm = ca.MX.sym("p", model.n_params)
        x_next = substeps(xm, ca.repmat(um, 1, n_substeps), ca.repmat(pm, 1, n_substeps))
        return ca.Function(f"{model.name}_rk4", [xm, um, pm], [x_next], ["x", "u", "p"],
                           ["x_next"])
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    x_next = rk4_expression(lambda t, z: model.dynamics(z, u, p), x, 0.0, dt, n_substeps)
    return ca.Function(f"{model.name}_rk4", [x, u, p], [ca.densify(x_next)], ["x", "u", "p"],
                       ["x_next"], FUNCTION_OPTIONS)


def rk4_interval(dynamics: ca.Function, integrands: Sequence[ca.Function], n_substeps: int,
                 extra: ca.SX | None = None) -> ca.Function:
    """One interval of RK4 on the state and, in the same stages, on running-cost integrands.

    Returns ``(x, u, p, t0, h[, c]) -> (x_end, q)`` where ``q[i] = ∫ L_i(t, x, u, p[, c]) dt``
    over ``[t0, t0 + h]`` [s]; ``c`` is present when ``extra`` (its symbol) is given and is then
    passed to every integrand as its fifth argument (a task instance, see
    :mod:`brachium.tasks`).
    """
    x = ca.SX.sym("x", dynamics.size1_in(0))
    u = ca.SX.sym("u", dynamics.size1_in(1))
    p = ca.SX.sym("p", dynamics.size1_in(2))
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    args = () if extra is None else (extra,)
    nx = x.shape[0]

    def rhs(t: ca.SX, z: ca.SX) -> ca.SX:
        xz = z[:nx]
        return ca.vertcat(dynamics(xz, u, p), *[L(t, xz, u, p, *args) for L in integrands])

    z = rk4_expression(rhs, ca.vertcat(x, ca.SX.zeros(len(integrands))), t0, h, n_substeps)
    inputs = [x, u, p, t0, h, *args]
    names = ["x", "u", "p", "t0", "h"] + (["c"] if args else [])
    return ca.Function("rk4_interval", inputs, [z[:nx], z[nx:]], names, ["x_end", "q"],
                       FUNCTION_OPTIONS)
