"""Static equilibrium: the muscle activations that hold a posture at rest.

At zero joint velocity, with every activation in steady state (excitation = activation) and
every tendon in isometric equilibrium, the joint accelerations are a function ``q''(a)`` of the
activations alone. :func:`hold_posture` finds the *static optimisation* solution

``min Σ a²  subject to  q''(a) = 0,  0 <= a <= 1``

(the same cost as the static optimisation of the initial guesses, ``brachium.ocp.guess``),
with every excitation at the value that keeps its activation steady, by
Gauss–Newton steps on the linearisation of ``q''(a)``, each a bounded least-squares problem
(``scipy.optimize.lsq_linear``) with the acceleration match weighted by :data:`MATCH_WEIGHT`.
For rigid tendons ``q''`` is affine in ``a`` (the fibre force is ``F_max (a fl fv(0) + fp)``),
so one step is exact; compliant tendons take a few.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq, lsq_linear

from brachium.errors import ParameterError
from brachium.models.model import Model
from brachium.models.musculature import equilibrate_tendons

#: weight of the acceleration match against Σ a² [(rad/s²)⁻¹]
MATCH_WEIGHT = 1e5
#: largest joint acceleration [rad/s²] accepted as "held"
HOLD_TOLERANCE = 1e-6
#: Gauss–Newton steps at most
MAX_STEPS = 8


class PostureNotHeldError(ParameterError):
    """No activations in [0, 1] hold the posture at rest."""


def _muscle_layout(model: Model) -> tuple[list[int], list[int]]:
    """(activation state rows, the control rows of the activations or excitations)."""
    a_states = list(model.activation_states)
    controls = list(model.muscle_controls)
    return a_states, controls


def steady_excitations(model: Model, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The excitations (nu,) that keep the activation states of ``x`` constant.

    Each activation rate depends on its own excitation only and increases with it; the
    excitation is the root in [0, 1] (Brent's method), ``u = a`` where that is already a root
    (De Groote's activation dynamics; Zajac's is steady at ``u = B a/(1 - (1 - B) a)``).
    """
    a_states, controls = _muscle_layout(model)
    u = np.zeros(model.nu)
    u[controls] = x[a_states]
    for i, k in zip(a_states, controls, strict=True):
        def rate(value: float, k: int = k, i: int = i) -> float:
            trial = u.copy()
            trial[k] = value
            return float(np.asarray(model.dynamics(x, trial, p)).ravel()[i])

        if abs(rate(u[k])) <= 1e-12:
            continue
        lo, hi = rate(0.0), rate(1.0)
        u[k] = 0.0 if lo >= 0 else 1.0 if hi <= 0 else brentq(rate, 0.0, 1.0, xtol=1e-15)
    return u


def _apply(model: Model, x: np.ndarray, a: np.ndarray, p: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    a_states, controls = _muscle_layout(model)
    x = x.copy()
    u = np.zeros(model.nu)
    u[controls] = a
    if a_states:
        x[a_states] = a
        u = steady_excitations(model, x, p)
    if model.tendon_states:
        x = equilibrate_tendons(model, x, u, p)
    return x, u


def _accelerations(model: Model, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(model.dynamics(x, u, p)).ravel()[list(model.speeds)]


def describe(model: Model, x: np.ndarray) -> str:
    """The posture of ``x`` in degrees, e.g. ``theta_elbow = 45.0°``."""
    return ", ".join(f"{model.states[i]} = {math.degrees(x[i]):.1f}°"
                     for i in model.coordinates)


def hold_posture(model: Model, x: np.ndarray, p: np.ndarray | None = None,
                 tolerance: float = HOLD_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """The state and controls that hold the posture of ``x`` at rest.

    Args:
        model: a model with muscles (a model without muscles is returned unchanged, with zero
            controls).
        x: a state (nx,); its joint angles are kept, its speeds set to zero, its activation
            and tendon-force states replaced.
        p: parameters (np,) (default: the model's).
        tolerance: the largest joint acceleration [rad/s²] accepted.

    Returns:
        ``(x_eq, u_eq)``: the state with zero speeds, the activations of the static
        optimisation and tendons in equilibrium, and the controls that keep it there (the
        steady excitations of :func:`steady_excitations`, or the activations themselves).

    Raises:
        PostureNotHeldError: if no activations in [0, 1] bring the accelerations within
            ``tolerance`` (the message names the posture and the acceleration left).
    """
    p = model.p_default if p is None else np.asarray(p, dtype=float)
    x = np.asarray(x, dtype=float).copy()
    x[list(model.speeds)] = 0.0
    controls = _muscle_layout(model)[1]
    if not controls:
        return x, np.zeros(model.nu)
    n = len(controls)
    a = np.zeros(n)
    xa, ua = _apply(model, x, a, p)
    acc = _accelerations(model, xa, ua, p)
    h = 1e-6
    for _ in range(MAX_STEPS):
        if np.max(np.abs(acc)) <= tolerance and not np.any(a):
            break
        jac = np.empty((len(acc), n))
        for j in range(n):
            step = a.copy()
            step[j] = step[j] + h if step[j] + h <= 1.0 else step[j] - h
            xs, us = _apply(model, x, step, p)
            jac[:, j] = (_accelerations(model, xs, us, p) - acc) / (step[j] - a[j])
        # min |a|² + W² |jac (a_new - a) + acc|², 0 <= a_new <= 1
        lhs = np.vstack([MATCH_WEIGHT * jac, np.eye(n)])
        rhs = np.concatenate([MATCH_WEIGHT * (jac @ a - acc), np.zeros(n)])
        a_new = lsq_linear(lhs, rhs, bounds=(0.0, 1.0), method="bvls").x
        xa, ua = _apply(model, x, a_new, p)
        acc = _accelerations(model, xa, ua, p)
        converged = np.max(np.abs(a_new - a)) < 1e-10
        a = a_new
        if converged:
            break
    if not np.max(np.abs(acc)) <= tolerance:
        raise PostureNotHeldError(
            f"model {model.name!r} cannot be held at rest at {describe(model, x)}: with the "
            f"best activations in [0, 1] ({', '.join(f'{v:.3f}' for v in a)}) the joints "
            f"still accelerate at {np.max(np.abs(acc)):.3g} rad/s² (allowed: {tolerance:g})"
        )
    return xa, ua


__all__ = ["HOLD_TOLERANCE", "PostureNotHeldError", "describe", "hold_posture",
           "steady_excitations"]
