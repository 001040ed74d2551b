"""Cost terms: plain CasADi functions of time, state, control and parameters.

A :class:`CostTerm` is an integrand ``L(t, x, u, p)`` and/or a terminal cost ``E(x(T), p)``,
each a CasADi Function built once from the model's symbols and outputs, so that the optimiser
(ocp), the reinforcement-learning reward (rl) and the comparison reports (compare) evaluate the
same expression. :meth:`CostTerm.evaluate` integrates it over a :class:`Trajectory`
(trapezoidal rule on the trajectory's samples).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from brachium.errors import check_choice
from brachium.models.model import Model
from brachium.trajectory import Trajectory

EFFORT_KINDS = ("excitation2", "activation2", "activation3")


@dataclass(frozen=True)
class CostTerm:
    """One weighted cost term.

    Attributes:
        name: the key under which the term is reported.
        weight: multiplies the term in the objective.
        integrand: ``(t, x, u, p) -> scalar`` integrated over time, or None.
        terminal: ``(x, p) -> scalar`` at the final time, or None.
        control_rate: True for the smoothness term ``∫ |du/dt|² dt``, which the transcriptions
            evaluate from consecutive control samples.
    """

    name: str
    weight: float
    integrand: ca.Function | None = None
    terminal: ca.Function | None = None
    control_rate: bool = False

    def evaluate(self, traj: Trajectory, p: np.ndarray) -> float:
        """The unweighted value of the term on ``traj`` (trapezoidal rule)."""
        total = 0.0
        t = traj.t
        if self.integrand is not None and len(t) > 1:
            values = np.asarray(self.integrand.map(len(t))(t, traj.x.T, traj.u.T,
                                                           np.tile(p, (len(t), 1)).T)).ravel()
            total += float(np.trapezoid(values, t))
        if self.terminal is not None:
            total += float(self.terminal(traj.x[-1], p))
        if self.control_rate and len(t) > 1:
            du = np.diff(traj.u, axis=0) / np.diff(t)[:, None]
            total += float(np.sum(du**2 * np.diff(t)[:, None]))
        return total


def _symbols(model: Model) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.np)
    y = model.output_function(x, u, p)
    return t, x, u, p, y


def integrand_term(model: Model, name: str, weight: float,
                   build: Callable[[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX], ca.SX]) -> CostTerm:
    """A term ``∫ build(t, x, u, p, y) dt`` with y the model outputs."""
    t, x, u, p, y = _symbols(model)
    fn = ca.Function(name, [t, x, u, p], [build(t, x, u, p, y)], ["t", "x", "u", "p"], [name])
    return CostTerm(name, weight, integrand=fn)


def activations(model: Model, x: ca.SX, u: ca.SX) -> ca.SX:
    """The muscle activations of the model (states ``a_*`` or, without dynamics, controls)."""
    names = [n for n in model.states if n.startswith("a_")]
    if names:
        return ca.vertcat(*[x[model.state_index(n)] for n in names])
    return ca.vertcat(*[u[model.control_index(n)] for n in model.controls if n.startswith("a_")])


def effort(model: Model, weight: float = 1.0, kind: str = "excitation2") -> CostTerm:
    """Muscle effort: ``∫ Σ u²`` (excitations), ``∫ Σ a²`` or ``∫ Σ a³`` (activations)."""
    check_choice("effort kind", kind, EFFORT_KINDS)

    def build(t, x, u, p, y):
        if kind == "excitation2":
            return ca.sumsqr(u)
        a = activations(model, x, u)
        return ca.sumsqr(a) if kind == "activation2" else ca.sum1(a**3)

    return integrand_term(model, "effort", weight, build)


def metabolic(model: Model, weight: float = 1.0, output: str = "metabolic_power") -> CostTerm:
    """Metabolic energy per body mass ``∫ P dt`` [J/kg] from the model's metabolic output."""
    i = model.output_index(output)
    return integrand_term(model, "metabolic", weight, lambda t, x, u, p, y: y[i])


def hand_tracking(model: Model, reference: Callable[[ca.SX], ca.SX], weight: float) -> CostTerm:
    """``∫ |hand(t) - reference(t)|² dt`` [m² s]; ``reference`` maps t to a 2-vector."""
    ix, iy = model.output_index("hand_x"), model.output_index("hand_y")

    def build(t, x, u, p, y):
        return ca.sumsqr(ca.vertcat(y[ix], y[iy]) - reference(t))

    return integrand_term(model, "tracking", weight, build)


def final_state(model: Model, targets: dict[str, float], weight: float) -> CostTerm:
    """``Σ (x_i(T) - target_i)²`` over the named states."""
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", model.np)
    expr = sum((x[model.state_index(n)] - v) ** 2 for n, v in targets.items())
    return CostTerm("final_state", weight, terminal=ca.Function("final_state", [x, p], [expr]))


def smoothness(weight: float) -> CostTerm:
    """``∫ |du/dt|² dt`` of the controls (penalises chattering excitations)."""
    return CostTerm("smoothness", weight, control_rate=True)
