"""Stiffness of the linearised held equilibrium: quasi-static, static secant, and the
linearised dynamics under the same protocol."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm

from brachium.analysis.stiffness.fitting import directions_unit, fit_stiffness
from brachium.analysis.stiffness.holding import HeldPosture
from brachium.analysis.stiffness.layout import layout
from brachium.errors import SolverError
from brachium.models.model import Model


@dataclass(frozen=True, eq=False)
class AnalyticStiffness:
    """Quasi-static stiffness of the linearised equilibrium (zero hand force).

    Attributes:
        K: endpoint stiffness ``K_x = C⁻¹`` [N/m].
        K_q: joint stiffness ``Jᵀ K_x J`` [N m/rad].
        J: hand Jacobian ∂hand/∂q [m/rad].
        compliance: hand compliance ``C = ∂hand/∂x · dx*/dF`` [m/N].
    """

    K: np.ndarray
    K_q: np.ndarray
    J: np.ndarray
    compliance: np.ndarray


def _linearise(model: Model, held: HeldPosture) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At the held posture: A = ∂f/∂x, B = ∂f/∂(hand force), H = ∂(hand position)/∂x."""
    lay = layout(model)
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", model.n_params)
    f = model.dynamics(x, held.u, p)
    hand = model.output_function(x, held.u, p)[list(lay.hand)]
    jac = ca.Function("linearised", [x, p], [ca.jacobian(f, x),
                                             ca.jacobian(f, p)[:, list(lay.force)],
                                             ca.jacobian(hand, x)])
    A, B, H = (np.asarray(v) for v in jac(held.x, held.p))
    return A, B, H


def analytic_stiffness(model: Model, held: HeldPosture) -> AnalyticStiffness:
    """Quasi-static endpoint stiffness of the linearised equilibrium (zero hand force):
    ``dx*/dF = -(∂f/∂x)⁻¹ ∂f/∂F`` over all states, ``C = ∂hand/∂x · dx*/dF``, ``K = C⁻¹``; at
    zero force this equals ``J⁻ᵀ K_q J⁻¹`` with ``K_q = -∂(τ_muscle + τ_limit - τ_G)/∂q``."""
    lay = layout(model)
    A, B, H = _linearise(model, held)
    dxdF = -np.linalg.solve(A, B)
    C = H @ dxdF
    K = np.linalg.inv(C)
    J = H[:, list(lay.q)]
    return AnalyticStiffness(K=K, K_q=J.T @ K @ J, J=J, compliance=C)


def linear_dynamic_stiffness(model: Model, held: HeldPosture, duration: float,
                             directions: int = 8) -> np.ndarray:
    """``K`` that the *linearised* dynamics give for the protocol: displacement at
    ``duration`` of ``ẋ = A x + B F`` from rest, fitted like the simulated ones [N/m]."""
    A, B, H = _linearise(model, held)
    n = model.nx
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n:] = A, B
    G = expm(aug * duration)[:n, n:]  # ∫_0^T e^{As} ds B
    F = directions_unit(directions)
    dx = (H @ G @ F.T).T
    return fit_stiffness(dx, F)[0]


def static_stiffness(model: Model, held: HeldPosture, force: float = 0.01,
                     directions: int = 8) -> np.ndarray:
    """Secant ``K`` [N/m] of the *static* (fully settled) response to hand forces of ``force``
    [N] in ``directions`` directions: the equilibrium under each force is solved by Newton's
    method (``ẋ = 0`` for the joint angles and the muscle states, zero velocity), then fitted
    like the perturbations. Tends to :func:`analytic_stiffness` as ``force -> 0``."""
    lay = layout(model)
    free = [*lay.q, *lay.other]
    z = ca.SX.sym("z", len(free))
    fv = ca.SX.sym("F", 2)
    x = ca.SX.zeros(model.nx)
    for k, i in enumerate(free):
        x[i] = z[k]
    p = ca.SX(held.p)
    p[lay.force[0]], p[lay.force[1]] = fv[0], fv[1]
    rows = [i for i in range(model.nx) if i not in lay.q]
    residual = model.dynamics(x, held.u, p)[rows]
    hand = model.output_function(x, held.u, p)[list(lay.hand)]
    solve = ca.rootfinder("static_equilibrium", "newton",
                          ca.Function("residual", [z, fv], [residual]),
                          {"abstol": 1e-13, "max_iter": 100, "error_on_fail": True})
    hand_of = ca.Function("hand_of", [z, fv], [hand])
    z0 = held.x[free]
    h0 = np.asarray(hand_of(z0, np.zeros(2))).ravel()
    unit = directions_unit(directions)
    dx = []
    for d in unit:
        try:
            zs = solve(z0, force * d)
        except RuntimeError as exc:
            raise SolverError(f"no static equilibrium under a {force} N hand force: "
                              f"{str(exc).splitlines()[-1]}") from None
        dx.append(np.asarray(hand_of(zs, force * d)).ravel() - h0)
    return fit_stiffness(np.array(dx), force * unit)[0]
