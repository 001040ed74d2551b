"""Cost terms: plain CasADi functions of time, state, control, parameters and task instance.

A :class:`CostTerm` is an integrand ``L(t, x, u, p, c)`` and/or a terminal cost
``E(x(T), p, c)``, each a CasADi Function built once from the model's symbols and outputs; ``c``
is the task instance (a reach target, a circle phase: see :class:`brachium.tasks.Task`). The
optimiser (``ocp``) integrates them with its scheme's quadrature, the reinforcement-learning
environments (``rl``) integrate them over each control interval with the RK4 stages of the
dynamics (their reward is minus the weighted sum), and ``compare`` evaluates them on any
Trajectory (:meth:`CostTerm.evaluate`, trapezoidal rule): one expression, three users.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice
from brachium.models.model import Model
from brachium.trajectory import Trajectory

EFFORT_KINDS = ("excitation2", "activation2", "activation3")


@dataclass(frozen=True)
class CostTerm:
    """One weighted cost term.

    Attributes:
        name: the key under which the term is reported.
        weight: multiplies the term in the objective (>= 0).
        integrand: ``(t, x, u, p, c) -> scalar`` integrated over time, or None.
        terminal: ``(x, p, c) -> scalar`` at the final time, or None.
        control_rate: True for the smoothness term ``∫ |du/dt|² dt``, which the transcriptions
            evaluate from consecutive control samples.
    """

    name: str
    weight: float
    integrand: ca.Function | None = None
    terminal: ca.Function | None = None
    control_rate: bool = False

    def __post_init__(self) -> None:
        if not np.isfinite(self.weight) or self.weight < 0:
            raise ParameterError(f"the weight of cost term {self.name!r} must be finite and "
                                 f">= 0, got {self.weight}")

    def evaluate(self, traj: Trajectory, p: np.ndarray, c: np.ndarray | None = None,
                 integral: float | None = None) -> float:
        """The unweighted value of the term on ``traj`` (trapezoidal rule); ``p`` (np,) or
        (len(traj), np) parameters, ``c`` the task instance (None: an empty instance);
        ``integral`` the integrand's integral computed otherwise (it replaces the trapezoid;
        :func:`brachium.tasks.metrics.held_integrals`)."""
        if c is None:
            fn = self.integrand if self.integrand is not None else self.terminal
            c = np.zeros(0 if fn is None else fn.size1_in(fn.n_in() - 1))
        total = 0.0
        t = traj.t
        n = len(t)
        p = np.asarray(p, dtype=float)
        p_cols = np.tile(p, (n, 1)).T if p.ndim == 1 else p.T
        if self.integrand is not None and integral is not None:
            total += float(integral)
        elif self.integrand is not None and n > 1:
            values = np.asarray(self.integrand.map(n)(t, traj.x.T, traj.u.T, p_cols,
                                                      np.tile(c, (n, 1)).T)).ravel()
            total += float(np.trapezoid(values, t))
        if self.terminal is not None:
            total += float(self.terminal(traj.x[-1], p_cols[:, -1], c))
        if self.control_rate and n > 1:
            du = np.diff(traj.u, axis=0) / np.diff(t)[:, None]
            total += float(np.sum(du**2 * np.diff(t)[:, None]))
        return total


Build = Callable[[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX], ca.SX]


def _symbols(model: Model, n_instance: int) -> tuple[ca.SX, ...]:
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    c = ca.SX.sym("c", n_instance)
    return t, x, u, p, c, model.output_function(x, u, p)


def integrand_term(model: Model, name: str, weight: float, build: Build,
                   n_instance: int = 0) -> CostTerm:
    """A term ``∫ build(t, x, u, p, y, c) dt`` with y the model outputs."""
    t, x, u, p, c, y = _symbols(model, n_instance)
    fn = ca.Function(name, [t, x, u, p, c], [build(t, x, u, p, y, c)],
                     ["t", "x", "u", "p", "c"], [name])
    return CostTerm(name, weight, integrand=fn)


def effort(model: Model, weight: float = 1.0, kind: str = "excitation2",
           n_instance: int = 0) -> CostTerm:
    """Muscle effort: ``∫ Σ u²`` (excitations), ``∫ Σ a²`` or ``∫ Σ a³`` (activations)."""
    check_choice("effort kind", kind, EFFORT_KINDS)

    def build(t, x, u, p, y, c):
        if kind == "excitation2":
            return ca.sumsqr(u)
        a = model.activations(x, u)
        return ca.sumsqr(a) if kind == "activation2" else ca.sum1(a**3)

    return integrand_term(model, "effort", weight, build, n_instance)


def metabolic(model: Model, weight: float = 1.0, output: str = "metabolic_power",
              n_instance: int = 0) -> CostTerm:
    """Metabolic energy per body mass ``∫ P dt`` [J/kg] from the model's metabolic output."""
    i = model.output_index(output)
    return integrand_term(model, "metabolic", weight, lambda t, x, u, p, y, c: y[i],
                          n_instance)


def hand_tracking(model: Model, reference: Callable[[ca.SX, ca.SX], ca.SX], weight: float,
                  n_instance: int = 0) -> CostTerm:
    """``∫ |hand(t) - reference(t, c)|² dt`` [m² s]; ``reference`` gives a 2-vector."""
    ix, iy = model.output_index("hand_x"), model.output_index("hand_y")

    def build(t, x, u, p, y, c):
        return ca.sumsqr(ca.vertcat(y[ix], y[iy]) - reference(t, c))

    return integrand_term(model, "tracking", weight, build, n_instance)


def jerk(model: Model, weight: float, n_instance: int = 0,
         outputs: tuple[str, ...] | None = None, order: int = 3) -> CostTerm:
    """Squared jerk ``∫ Σ (d³y/dt³)² dt`` of the joint angles (default) or of the named
    outputs ``y(x)`` (e.g. ``("hand_x", "hand_y")``), the cost of Flash & Hogan's
    minimum-jerk model [rad²/s⁵ or m²/s⁵]; ``order=2`` gives the squared acceleration
    ``∫ Σ (d²y/dt²)² dt`` instead (term ``acceleration`` [rad²/s³ or m²/s³]).

    The jerk is a function of state and control when ``y`` and its first two time
    derivatives depend on the state only (joint angles, velocities and, with activation
    dynamics and rigid tendons, accelerations): ``d/dt g(x) = (∂g/∂x) f(x, u, p)``, applied
    three times. A model whose accelerations depend on the controls directly (activations as
    controls) is refused.
    """
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    f = model.dynamics(x, u, p)
    if outputs is None:
        y = ca.vertcat(*[x[i] for i in model.coordinates])
        what = "joint angles"
    else:
        all_y = model.output_function(x, u, p)
        y = ca.vertcat(*[all_y[model.output_index(name)] for name in outputs])
        what = ", ".join(outputs)
    if order not in (2, 3):
        raise ParameterError(f"the derivative order must be 2 or 3, got {order}")
    name = "jerk" if order == 3 else "acceleration"
    derivative = y
    for k in range(order):
        if ca.depends_on(derivative, u):
            raise ParameterError(
                f"the {name} of {what} needs its derivative of order {k} to depend on the "
                f"state only, but model {model.name!r} feeds its controls into it directly "
                "(use activation dynamics)")
        derivative = ca.jtimes(derivative, x, f)
    t, c = ca.SX.sym("t"), ca.SX.sym("c", n_instance)
    fn = ca.Function(name, [t, x, u, p, c], [ca.sumsqr(derivative)],
                     ["t", "x", "u", "p", "c"], [name])
    return CostTerm(name, weight, integrand=fn)


def final_acceleration(model: Model, weight: float, n_instance: int = 0) -> CostTerm:
    """``Σ q''(T)²`` [rad²/s⁴]: the joint accelerations at the final time, so that a movement
    that ends with zero velocity also ends at rest (zero acceleration: it stays there).

    A terminal cost of the state: the accelerations must not depend on the controls directly
    (activation dynamics, rigid tendons); other models are refused.
    """
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    f = model.dynamics(x, u, p)
    qdd = ca.vertcat(*[f[i] for i in model.speeds])
    if ca.depends_on(qdd, u):
        raise ParameterError(f"the final-acceleration term needs accelerations that depend on "
                             f"the state only, but model {model.name!r} feeds its controls "
                             "into them directly (use activation dynamics)")
    c = ca.SX.sym("c", n_instance)
    fn = ca.Function("final_acceleration", [x, p, c], [ca.sumsqr(qdd)], ["x", "p", "c"],
                     ["final_acceleration"])
    return CostTerm("final_acceleration", weight, terminal=fn)


def smoothness(weight: float) -> CostTerm:
    """``∫ |du/dt|² dt`` of the controls (penalises chattering excitations)."""
    return CostTerm("smoothness", weight, control_rate=True)
