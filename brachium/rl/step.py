"""The compiled function of one control interval, shared by every row of every environment.

:func:`step_function` builds ``(x, u, p0, t0, c, d) -> (x_next, q, y, r)``:
``control_dt / substep_dt`` RK4 substeps of the model, the task's running-cost integrands
integrated with the same stages (the reward's quadrature), the observed outputs and the task's
references at the new state. The task instance ``c`` (target, phase), the base parameters
(gravity, exoskeleton gain) and the delayed joint angles are **inputs**, so one function serves
every episode, every row and every exoskeleton setting. :class:`brachium.rl.control.ControlStep`
inlines it into the compiled control step (with the actions, rewards, termination and
observation), which :class:`brachium.rl.batch.Batch` compiles once for N rows
(:class:`brachium.models.export.CompiledRows`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from brachium.models.integrators import rk4_expression
from brachium.models.model import FUNCTION_OPTIONS
from brachium.tasks import Task

#: substeps up to which one control interval is one flat expression (beyond: a loop)
UNROLL_SUBSTEPS = 16


def step_function(task: Task, control_dt: float, n_substeps: int,
                  outputs: tuple[str, ...]) -> ca.Function:
    """``(x, u, p0, t0, c, d) -> (x_next, q, y, r)`` over one control interval.

    ``p0`` the base parameters, ``d`` the delayed values of the model's delay links (used when
    ``p0``'s delay switch is 1); the exoskeleton references ``exo_ref_<j>`` follow the task's
    ``joint_reference(t, c)`` at every stage; ``q`` the running-cost integrals (unweighted, in
    the order of the task's terms with an integrand); ``y`` the ``outputs`` at the new state;
    ``r`` the task's references at the new time (:func:`references`).

    Args:
        task: the task (its model, running-cost terms, references and delay links).
        control_dt: control interval [s].
        n_substeps: RK4 substeps per interval (beyond :data:`UNROLL_SUBSTEPS`: a loop).
        outputs: names of the model outputs returned in ``y``.
    """
    model = task.model
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p0 = ca.SX.sym("p0", model.n_params)
    t0 = ca.SX.sym("t0")
    c = ca.SX.sym("c", len(task.instance_names))
    d = ca.SX.sym("d", len(model.delays))
    running = [term.integrand for term in task.terms if term.integrand is not None]

    def params(t: ca.SX) -> ca.SX:
        p = ca.SX(p0)
        if task.joint_reference is not None:
            q_ref = task.joint_reference(t, c)
            for j, joint in enumerate(model.joints):
                name = f"exo_ref_{joint}"
                if name in model.parameters and j < q_ref.shape[0]:
                    p[model.parameter_index(name)] = q_ref[j]
        for k, link in enumerate(model.delays):
            p[link.parameter] = d[k]
        return p

    def rhs(t: ca.SX, z: ca.SX) -> ca.SX:
        xz, p = z[: model.nx], params(t)
        return ca.vertcat(model.dynamics(xz, u, p), *[L(t, xz, u, p, c) for L in running])

    z0 = ca.vertcat(x, ca.SX.zeros(len(running)))
    names_in, names_out = ["x", "u", "p0", "t0", "c", "d"], ["x_next", "q", "y", "r"]
    x_end, t_end = ca.SX.sym("x_end", model.nx), ca.SX.sym("t_end")
    y_all = model.output_function(x_end, u, params(t_end))
    finish = ca.Function("finish", [x_end, u, p0, t_end, c, d],
                         [ca.vertcat(*[y_all[model.output_index(n)] for n in outputs]),
                          references(task, t_end, c)])
    if n_substeps <= UNROLL_SUBSTEPS:  # one flat expression: the fastest code
        z = rk4_expression(rhs, z0, t0, control_dt, n_substeps)
        y, r = finish(z[: model.nx], u, p0, t0 + control_dt, c, d)
        return ca.Function("env_step", [x, u, p0, t0, c, d], [z[: model.nx], z[model.nx:], y, r],
                           names_in, names_out, FUNCTION_OPTIONS)
    # many substeps (stiff compliant tendons): a loop over one substep in the generated code,
    # which compiles in seconds where the unrolled expression takes minutes
    h = control_dt / n_substeps
    zs, ts = ca.SX.sym("z", z0.shape[0]), ca.SX.sym("t")
    one = ca.Function("substep", [zs, ts, u, p0, c, d], [rk4_expression(rhs, zs, ts, h, 1),
                                                         ts + h], FUNCTION_OPTIONS)
    loop = one.mapaccum("substeps", n_substeps, [0, 1], [0, 1])
    xm, um, pm, tm, cm, dm = (ca.MX.sym(n, v.sparsity()) for n, v in
                              zip(names_in, (x, u, p0, t0, c, d), strict=True))
    zz, _ = loop(ca.vertcat(xm, ca.MX.zeros(len(running))), tm, um, pm, cm, dm)
    z_end = zz[:, -1]
    y, r = finish(z_end[: model.nx], um, pm, tm + control_dt, cm, dm)
    return ca.Function("env_step", [xm, um, pm, tm, cm, dm],
                       [z_end[: model.nx], z_end[model.nx:], y, r], names_in, names_out)


def references(task: Task, t: Any, c: Any) -> Any:
    """The hand reference (2 entries, if the task has one) and the joint reference (one entry
    per coordinate, if any) at time ``t`` for instance ``c``, stacked."""
    parts = []
    if task.reference is not None:
        parts.append(task.reference(t, c))
    if task.joint_reference is not None:
        parts.append(task.joint_reference(t, c))
    return ca.vertcat(*parts) if parts else ca.DM.zeros(0, 1)


__all__ = ["UNROLL_SUBSTEPS", "references", "step_function"]
