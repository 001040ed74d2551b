"""Small optimal-control problems with closed-form optima, shared by the OCP tests."""

from __future__ import annotations

import math

from brachium.models.model import ModelBuilder
from brachium.tasks import Task, costs


def double_integrator_task() -> tuple[Task, float]:
    """x'' = u from rest at 0 to rest at 1 in 1 s, min ∫u²: u = 6 - 12 t, J = 12."""
    b = ModelBuilder("double_integrator")
    b.state("position", -10, 10, 0.0, "coordinate")
    v = b.state("velocity", -10, 10, 0.0, "speed")
    u = b.control("force", -100, 100, "torque")
    b.set_rhs("position", v)
    b.set_rhs("velocity", u)
    m = b.build()
    term = costs.integrand_term(m, "effort", 1.0, lambda t, x, u, p, y, c: u[0] ** 2)
    task = Task(name="double-integrator", model=m, duration=1.0, terms=(term,),
                initial_state={"position": 0.0, "velocity": 0.0},
                final_state={"position": 1.0, "velocity": 0.0})
    return task, 12.0


def lqr_task() -> tuple[Task, float]:
    """x' = u, x(0) = 1, min ∫(x² + u²) over 1 s, x(1) free: J = tanh(1) (Riccati)."""
    b = ModelBuilder("integrator")
    x = b.state("x", -10, 10, 1.0, "coordinate")
    u = b.control("u", -100, 100, "torque")
    b.set_rhs("x", u)
    m = b.build()
    del x
    term = costs.integrand_term(m, "lqr", 1.0, lambda t, x, u, p, y, c: x[0] ** 2 + u[0] ** 2)
    task = Task(name="lqr", model=m, duration=1.0, terms=(term,),
                initial_state={"x": 1.0})
    return task, math.tanh(1.0)
