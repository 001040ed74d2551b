"""Static equilibrium: the muscle activations that hold a posture at rest.

At zero joint velocity, with every activation in steady state (excitation = activation) and
every tendon in isometric equilibrium, the joint accelerations are a function ``q''(a)`` of the
activations alone. :func:`hold_posture` finds the *static optimisation* solution

``min Σ a²  subject to  q''(a) = 0,  0 <= a <= 1``

(the same cost as the static optimisation of the initial guesses, ``brachium.ocp.guess``),
with every excitation at the value that keeps its activation steady, by
Gauss–Newton steps on the linearisation of ``q''(a)``, each a bounded least-squares problem
(the bounded-variable least squares of Stark & Parker 1995, as ``scipy.optimize.lsq_linear``'s
``bvls`` computes it) with the acceleration match weighted by :data:`MATCH_WEIGHT`. For rigid
tendons ``q''`` is affine in ``a`` (the fibre force is ``F_max (a fl fv(0) + fp)``), so one step
is exact: where the model's expressions show it (its Jacobian free of ``a``), the Jacobian is
taken from differences over a unit step (exact up to rounding) and the one step is the last
(a row it leaves outside the tolerance takes the general steps); compliant tendons take a
few.

:func:`hold_postures` holds many postures at once (an RL reset of many rows): the accelerations
of every row and finite-difference step in one call of the model's own dynamics (its speed rows
only), and each bounded least-squares problem solved on its optimal face. The face is found for
all rows together by enumerating the faces of the box (Givens QR of each face's regularised
problem, the feasible face of least cost); the solution on it is then the one least-squares
solve that ends ``bvls`` on that face (``numpy.linalg.lstsq`` on the free columns), so the
result is bvls's to the last bit whenever both find the same face.
"""

from __future__ import annotations

import itertools
import math
import weakref
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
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
#: finite-difference step of the Jacobian dq''/da [-]
STEP = 1e-6
#: most muscles whose 3^n faces are enumerated (more: scipy's bvls row by row)
MAX_ENUMERATED = 6


class PostureNotHeldError(ParameterError):
    """No activations in [0, 1] hold the posture at rest (``row``: which row of
    :func:`hold_postures`)."""

    def __init__(self, message: str, row: int = 0) -> None:
        super().__init__(message)
        self.row = row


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


@dataclass(frozen=True)
class _Layout:
    """What :func:`hold_postures` needs of a model, built once per model.

    ``accelerations``: ``(x, u, p) -> q''``, the speed rows of the model's own dynamics (the
    same operations, so the same floats). ``vectorised``: the joint accelerations do not depend
    on the controls given the activation states, and there are no tendon states, so a trial of
    activations is set in all rows at once (no steady excitations, no tendon equilibrium).
    ``affine``: vectorised, and ``q''`` affine in the activations (its Jacobian free of them,
    as for rigid tendons with activation-independent curves), so that differences over a unit
    step give the exact Jacobian and one Gauss–Newton step solves the problem.
    """

    accelerations: ca.Function
    vectorised: bool
    affine: bool


_LAYOUTS: weakref.WeakKeyDictionary[Model, _Layout] = weakref.WeakKeyDictionary()


def _layout(model: Model) -> _Layout:
    layout = _LAYOUTS.get(model)
    if layout is None:
        x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
        p = ca.SX.sym("p", model.n_params)
        acc = model.dynamics(x, u, p)[list(model.speeds)]
        vectorised = not model.tendon_states and not (
            model.activation_states and ca.depends_on(acc, u))
        a_states, controls = _muscle_layout(model)
        a = x[a_states] if a_states else u[controls]
        affine = vectorised and bool(a.numel()) and not ca.depends_on(ca.jacobian(acc, a), a)
        layout = _LAYOUTS[model] = _Layout(ca.Function("accelerations", [x, u, p], [acc]),
                                           vectorised, affine)
    return layout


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


def _apply_rows(model: Model, x: np.ndarray, a: np.ndarray, p: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The states and controls (k, nx), (k, nu) of activations ``a`` (k, n) in the postures
    ``x`` (k, nx) (:func:`_apply` row by row unless the layout is vectorised; then the
    controls of a model with activation states are zero, which its accelerations ignore)."""
    if not _layout(model).vectorised:
        rows = [_apply(model, xi, ai, pi) for xi, ai, pi in zip(x, a, p, strict=True)]
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    a_states, controls = _muscle_layout(model)
    x = x.copy()
    u = np.zeros((len(x), model.nu))
    if a_states:
        x[:, a_states] = a
    else:
        u[:, controls] = a
    return x, u


def _columns(rows: np.ndarray) -> ca.DM:
    """Rows (k, n) as the columns of a DM, one column if every row is the same (CasADi repeats
    an argument of one column for every column of the others)."""
    if len(rows) and (rows == rows[0]).all():
        return _column(rows[0].tobytes())
    return ca.DM(rows.T.tolist())


@lru_cache(maxsize=32)
def _column(row: bytes) -> ca.DM:
    """The DM column of a row of floats (its bytes; the same rows recur from call to call)."""
    return ca.DM(np.frombuffer(row))


def _accelerations_rows(model: Model, x: np.ndarray, u: np.ndarray, p: np.ndarray
                        ) -> np.ndarray:
    """q'' (k, n_speeds) of the rows of ``x``, ``u``, ``p``: one call of the model's own
    dynamics (speed rows), evaluated column by column."""
    # a DM from nested lists: the same floats, in half the time of one from an array
    out = _layout(model).accelerations(ca.DM(x.T.tolist()), _columns(u), _columns(p))
    return np.asarray(out).T.reshape(len(x), -1)


@lru_cache(maxsize=8)
def _faces(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every face of the box [0, 1]^n: (free mask, at-upper-bound mask), each (3^n, n)."""
    status = np.array(list(itertools.product((0, 1, 2), repeat=n)))  # free, at 0, at 1
    return (status == 0).astype(float), (status == 2).astype(float)


def _face_minimisers(weighted: np.ndarray, target: np.ndarray, free: np.ndarray,
                     upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each face's minimiser of ``|a|² + |J a - s|²`` (its free variables; the others at their
    bound) and its cost, infinite where it leaves the box: (k, f, n), (k, f). By Givens
    rotations of ``[I; J_free]`` (stable, whatever the rank of J_free)."""
    k, m, n = weighted.shape
    jac = weighted[:, None] * free[None, :, None, :]            # (k, f, m, n)
    rhs = target[:, None] - np.einsum("kmn,fn->kfm", weighted, upper)
    r = np.broadcast_to(np.eye(n), (k, len(free), n, n)).copy()
    q = np.zeros((k, len(free), n))
    for row in range(m):
        bottom, t = jac[:, :, row].copy(), rhs[:, :, row].copy()
        for j in range(n):
            h = np.hypot(r[..., j, j], bottom[..., j])
            c, s = (r[..., j, j] / h)[..., None], (bottom[..., j] / h)[..., None]
            rj, bj = r[..., j, j:].copy(), bottom[..., j:].copy()
            r[..., j, j:], bottom[..., j:] = c * rj + s * bj, c * bj - s * rj
            qj = q[..., j].copy()
            q[..., j], t = c[..., 0] * qj + s[..., 0] * t, c[..., 0] * t - s[..., 0] * qj
    a = np.zeros_like(q)
    for j in reversed(range(n)):
        a[..., j] = (q[..., j] - np.sum(r[..., j, j + 1:] * a[..., j + 1:], -1)) / r[..., j, j]
    a = a * free + upper
    misfit = np.einsum("kmn,kfn->kfm", weighted, a) - target[:, None]
    cost = np.sum(a**2, -1) + np.sum(misfit**2, -1)
    cost[~np.all((a >= 0) & (a <= 1), -1)] = np.inf            # the vertices are feasible
    return a, cost


@lru_cache(maxsize=8)
def _lower_faces(n: int) -> np.ndarray:
    """The indices into :func:`_faces` of the faces with no variable at its upper bound."""
    status = np.array(list(itertools.product((0, 1, 2), repeat=n)))
    return np.flatnonzero(np.all(status != 2, axis=1))


def _optimal_faces(weighted: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The index into :func:`_faces` of the optimal face of ``min |a|² + |J a - s|²`` over
    ``0 <= a <= 1`` for each row (``weighted`` J (k, m, n), ``target`` s (k, m)): the feasible
    face minimiser of least cost (the optimum of a strictly convex problem over a box is the
    minimiser on the face whose relative interior holds it). The 2^n faces without an upper
    bound first; a row whose best of them fails the optimality test (a gradient component
    < 0 on a variable at 0) and costs 1 or more (what any face with a variable at 1 costs at
    least) is enumerated over all 3^n."""
    n = weighted.shape[2]
    free, upper = _faces(n)
    lower = _lower_faces(n)
    a, cost = _face_minimisers(weighted, target, free[lower], upper[lower])
    best = np.argmin(cost, 1)
    rows = np.arange(len(best))
    point = a[rows, best]
    gradient = point + np.einsum("kmn,km->kn", weighted,
                                 np.einsum("kmn,kn->km", weighted, point) - target)
    at_zero = free[lower][best] == 0
    least = cost[rows, best]
    optimal = np.isfinite(least) & np.all(~at_zero | (gradient > 0), axis=1)
    out = lower[best]
    # A face with a variable at 1 costs at least 1 (|a|² >= 1; the computed cost too, a sum of
    # non-negative floats one of which is 1.0), so a row whose best face without one costs
    # less is that face whatever the test says (the enumeration of every face would return
    # it: its costs of these faces are the same floats, row by row and face by face).
    again = np.flatnonzero(~optimal & ~(least < 1.0))
    if len(again):
        out[again] = np.argmin(_face_minimisers(weighted[again], target[again], free,
                                                upper)[1], 1)
    return out


def _bounded_least_squares(lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``argmin |lhs a - rhs|`` over ``0 <= a <= 1`` for each row of ``lhs`` (k, m + n, n) =
    ``[W J; I]`` and ``rhs`` (k, m + n) = ``[W s; 0]``: scipy's bvls result, from the last
    least-squares solve of bvls on the optimal face (:func:`_optimal_faces`)."""
    rows, n = lhs.shape[1:]
    if n > MAX_ENUMERATED:
        return np.array([lsq_linear(a, b, bounds=(0.0, 1.0), method="bvls").x
                         for a, b in zip(lhs, rhs, strict=True)])
    free, upper = _faces(n)
    faces = _optimal_faces(lhs[:, :rows - n], rhs[:, :rows - n])
    out = upper[faces]  # the bound values; the free ones solved face by face below
    for face in np.unique(faces).tolist():
        columns = np.flatnonzero(free[face])
        if not len(columns):
            continue
        group = np.flatnonzero(faces == face)
        if len(columns) == n:  # the unbounded solution is feasible (lsq_linear's first solve)
            out[group] = _lstsq(lhs[group], rhs[group], -1.0)
        else:                  # bvls's solve on the free columns, the others at their bound
            bound = rhs[group] - np.matmul(lhs[group], out[group][..., None])[..., 0]
            out[np.ix_(group, columns)] = _lstsq(lhs[group][:, :, columns], bound, None)
    return np.clip(out, 0.0, 1.0) + 0.0  # inside the bounds as bvls keeps them, no -0.0


def _lstsq(a: np.ndarray, b: np.ndarray, rcond: float | None) -> np.ndarray:
    """``numpy.linalg.lstsq(a[i], b[i], rcond)[0]`` for each i: the same LAPACK solve (numpy's
    own kernel, which broadcasts over the stack), so the same floats, in one call."""
    m, n = a.shape[-2:]
    if rcond is None:
        rcond = np.finfo(float).eps * max(n, m)
    kernel = getattr(np.linalg, "_umath_linalg", None)
    if kernel is None or not hasattr(kernel, "lstsq"):  # numpy without it: row by row
        return np.array([np.linalg.lstsq(ai, bi, rcond=rcond)[0]
                         for ai, bi in zip(a, b, strict=True)])
    with np.errstate(invalid="ignore", over="ignore", divide="ignore", under="ignore"):
        return kernel.lstsq(a, b[..., None], rcond, signature="ddd->ddid")[0][..., 0]


def _steps(a: np.ndarray, step: float = STEP) -> np.ndarray:
    """The finite-difference points of each activation of ``a`` (k, n): ``a + step``, or
    ``a - step`` past the upper bound."""
    up = a + step
    return np.where(up <= 1.0, up, a - step)


def _evaluate(model: Model, x: np.ndarray, a: np.ndarray, p: np.ndarray, differenced: np.ndarray,
              step: float = STEP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """States, controls and accelerations of activations ``a`` (k, n) in the postures ``x``,
    and of the ``n`` finite-difference points of the rows ``differenced`` (NaN elsewhere),
    all in one evaluation: ``(x_a, u_a, q''(a), q''(a + step e_j))`` ((k, n, n_speeds) last)."""
    k, n = a.shape
    steps = np.repeat(a[differenced][:, None], n, 1)           # (r, n points, n)
    steps[:, np.arange(n), np.arange(n)] = _steps(a[differenced], step)
    every_x = np.concatenate([x, np.repeat(x[differenced], n, 0)])
    every_p = np.concatenate([p, np.repeat(p[differenced], n, 0)])
    xs, us = _apply_rows(model, every_x, np.concatenate([a, steps.reshape(-1, n)]), every_p)
    acc = _accelerations_rows(model, xs, us, every_p)
    trial = np.full((k, n, acc.shape[1]), np.nan)
    trial[differenced] = acc[k:].reshape(len(differenced), n, acc.shape[1])
    return xs[:k], us[:k], acc[:k], trial


def describe(model: Model, x: np.ndarray) -> str:
    """The posture of ``x`` in degrees, e.g. ``theta_elbow = 45.0°``."""
    return ", ".join(f"{model.states[i]} = {math.degrees(x[i]):.1f}°"
                     for i in model.coordinates)


def _gauss_newton(model: Model, x: np.ndarray, p: np.ndarray, tolerance: float, affine: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Gauss–Newton steps of :func:`hold_postures` from zero activations: ``(a, x_a, u_a,
    q''(a))`` of every row. ``affine`` (the layout's): one step, on the Jacobian of
    differences over a unit step (exact for an affine ``q''``)."""
    k, n = len(x), len(_muscle_layout(model)[1])
    a = np.zeros((k, n))
    step = 1.0 if affine else STEP
    xa, ua, acc, trial = _evaluate(model, x, a, p, np.arange(k), step)
    rows = np.arange(k)  # the rows still iterating
    for _ in range(MAX_STEPS):
        rows = rows[~((np.max(np.abs(acc[rows]), 1) <= tolerance) & ~np.any(a[rows], 1))]
        if not len(rows):
            break
        ar, accr = a[rows], acc[rows]
        jac = np.ascontiguousarray(np.swapaxes(
            (trial[rows] - accr[:, None]) / (_steps(ar, step) - ar)[..., None], 1, 2))
        # min |a|² + W² |jac (a_new - a) + acc|², 0 <= a_new <= 1 (as hold_posture writes it)
        lhs = np.concatenate([MATCH_WEIGHT * jac, np.broadcast_to(np.eye(n), (len(jac), n, n))],
                             axis=1)
        rhs = np.concatenate([MATCH_WEIGHT * (np.matmul(jac, ar[..., None])[..., 0] - accr),
                              np.zeros((len(jac), n))], axis=1)
        a_new = _bounded_least_squares(lhs, rhs)
        converged = np.max(np.abs(a_new - ar), 1) < 1e-10
        if affine:  # the step solved the problem
            converged[:] = True
        a[rows] = a_new
        # the new point's accelerations, and the next step's differences where one follows
        xa[rows], ua[rows], acc[rows], trial[rows] = _evaluate(model, x[rows], a_new, p[rows],
                                                               np.flatnonzero(~converged), step)
        rows = rows[~converged]
    return a, xa, ua, acc


def hold_postures(model: Model, x: np.ndarray, p: np.ndarray | None = None,
                  tolerance: float = HOLD_TOLERANCE, controls: bool = True
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`hold_posture` of each row of ``x`` (k, nx), with parameters ``p`` (np,) or
    (k, np) (default: the model's), all rows together.

    Returns:
        ``(x_eq, u_eq)`` (k, nx), (k, nu); ``u_eq`` is None with ``controls=False`` (the
        steady excitations, a root-finding per muscle and row, are then not computed).

    Raises:
        PostureNotHeldError: for the first row that cannot be held (as :func:`hold_posture`).
    """
    x = np.array(x, dtype=float, ndmin=2)
    k = len(x)
    p = np.broadcast_to(model.p_default if p is None else np.asarray(p, dtype=float),
                        (k, model.n_params))
    x[:, list(model.speeds)] = 0.0
    muscles = _muscle_layout(model)[1]
    if not muscles:
        return x, np.zeros((k, model.nu)) if controls else None
    affine = _layout(model).affine
    a, xa, ua, acc = _gauss_newton(model, x, p, tolerance, affine)
    if affine:  # a row the exact step left outside the tolerance (roundoff): the general way
        again = np.flatnonzero(~(np.max(np.abs(acc), 1) <= tolerance))
        if len(again):
            a[again], xa[again], ua[again], acc[again] = _gauss_newton(
                model, x[again], p[again], tolerance, False)
    worst = np.max(np.abs(acc), 1)
    bad = np.flatnonzero(~(worst <= tolerance))
    if len(bad):
        i = bad[0]
        raise PostureNotHeldError(
            f"model {model.name!r} cannot be held at rest at {describe(model, x[i])}: with "
            f"the best activations in [0, 1] ({', '.join(f'{v:.3f}' for v in a[i])}) the "
            f"joints still accelerate at {worst[i]:.3g} rad/s² (allowed: {tolerance:g})",
            row=int(i))
    if not controls:
        return xa, None
    if _layout(model).vectorised and model.activation_states:
        ua = np.array([steady_excitations(model, xi, pi) for xi, pi in zip(xa, p, strict=True)])
    return xa, ua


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
    xs, us = hold_postures(model, np.asarray(x, dtype=float)[None], p, tolerance)
    assert us is not None
    return xs[0], us[0]


__all__ = ["HOLD_TOLERANCE", "PostureNotHeldError", "describe", "hold_posture",
           "hold_postures", "steady_excitations"]
