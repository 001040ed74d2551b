"""Endpoint stiffness of the arm by hand-force perturbations (seed 3; docs/stiffness.md).

Protocol (Sapounaki et al.): hold a posture with constant muscle activations, apply a constant
hand force ``F`` for ``duration`` (100 ms) in ``n`` directions 45° apart, record the hand
displacement ``dx`` at the end, and fit the endpoint stiffness ``K`` by least squares over the
directions of one force level.

Conventions (all SI, angles in radians inside, degrees in reports):

- ``F`` is the force *applied to* the hand (parameters ``hand_force_x/y``); the arm's restoring
  force is ``-F``, so the paper's ``K dx = -dF_end`` (restoring force) reads ``K dx = F`` here
  and a stable posture has a positive-definite symmetric part of ``K``.
- ``K`` is fitted in force space, ``min_K Σ_i |K dx_i - F_i|²`` (2 × 2, not forced symmetric),
  ``K = F dXᵀ (dX dXᵀ)⁻¹``; ``R² = 1 - Σ|F_i - K dx_i|² / Σ|F_i - mean F|²`` of that regression.
- Ellipse (paper eqs. 4–6): ``K = U S Vᵀ``; orientation of the major axis
  ``atan(U_y1 / U_x1)`` in degrees, in (-90°, 90°]; shape ``σ_min/σ_max``; area
  ``π σ_min σ_max`` [N²/m²].
- Holding: static optimisation ``min Σ u²`` over the controls (activations, or excitations with
  activation dynamics, whose steady state is ``a = u``) and any muscle states (tendon forces)
  subject to ``ẋ = 0`` at the posture with zero velocity, ``0 ≤ u ≤ 1``; with co-contraction
  ``C`` every control is at least ``C`` (``u_i ≥ C``). Joint-limit torques are part of the
  dynamics and so of the balance.
- Gravity: the human experiments of Table I are done in the horizontal plane with the arm
  supported; ``run_stiffness`` therefore defaults to ``gravity = 0``. With ``g = 9.81`` in the
  sagittal plane of the brachium arm only the Extended posture can be held: at shoulder angles
  ≥ 75° the anterior deltoid works at l/l_opt ≈ 0.45 and cannot lift the arm (see
  docs/validation-engines.md and the report).
- The Initial posture has no shoulder angle in the paper; 75° (the Literature shoulder angle) is
  used and recorded in ``summary.json``.
- Exclusion: a force level is excluded when ``|τ_limit|`` of either joint exceeds 8 N m at any
  time of any direction's perturbation.
- Analytic stiffness: the quasi-static linearisation of the held equilibrium,
  ``dx*/dF = -(∂f/∂x)⁻¹ ∂f/∂F`` (all states, so a compliant tendon is included),
  ``C = ∂hand/∂x · dx*/dF``, ``K_x = C⁻¹``; at zero hand force this equals
  ``J⁻ᵀ K_q J⁻¹`` with ``K_q = -M ∂q̈/∂q = -∂(τ_muscle + τ_limit - τ_G)/∂q`` (the geometric
  term ``∂Jᵀ/∂q F`` vanishes at F = 0). ``K_q`` is reported too. The perturbation is dynamic
  (100 ms is about a quarter to a half of the arm's natural period), so the perturbation ``K``
  differs from the static one; ``linear_dynamic_stiffness`` gives what the *linearised*
  dynamics predict for the same 100 ms protocol (``expm`` of the Jacobian), which the simulated
  perturbations must match at small force.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import expm

from brachium.errors import ParameterError, SolverError, check_positive, check_range
from brachium.models.integrators import rk4_step
from brachium.models.model import Model
from brachium.models.simulate import simulate

#: (shoulder, elbow) [deg] of the paper's Table II; Initial's shoulder angle is our choice.
INITIAL_SHOULDER_DEG = 75.0
POSTURES_DEG: dict[str, tuple[float, float]] = {
    "extended": (69.0, 22.0),
    "eating": (82.0, 129.0),
    "literature": (75.0, 93.0),
    "initial": (INITIAL_SHOULDER_DEG, 87.0),
}
DEFAULT_FORCES = (0.5, 1.0, 2.0, 5.0, 10.0)
#: joint-limit torque above which a force level is excluded [N m]
LIMIT_EXCLUSION_TORQUE = 8.0
#: default RK4 step of the perturbations [s]
DEFAULT_DT = 2.5e-4
#: angle range accepted for custom postures [deg]
ANGLE_RANGE_DEG = (-180.0, 180.0)


# ---------------------------------------------------------------------------------------------
# postures


def parse_postures(specs: str | Iterable[str]) -> dict[str, tuple[float, float]]:
    """Posture names or ``"θ1,θ2"`` [deg] (one string with ``;``-separated entries, or a list)
    to ``{label: (shoulder_deg, elbow_deg)}``.

    Named postures may also be given as a comma list (``"literature,eating"``).
    """
    if isinstance(specs, str):
        specs = [specs]
    out: dict[str, tuple[float, float]] = {}
    for spec in specs:
        for part in str(spec).split(";"):
            part = part.strip()
            if not part:
                continue
            items = [p.strip() for p in part.split(",") if p.strip()]
            if all(_is_number(p) for p in items):
                if len(items) != 2:
                    raise ParameterError(
                        f"a custom posture needs two angles 'shoulder,elbow' in degrees, "
                        f"got {part!r}"
                    )
                th = tuple(check_range(f"posture angle {n}", float(v), *ANGLE_RANGE_DEG, "deg")
                           for n, v in zip(("shoulder", "elbow"), items, strict=True))
                out[f"custom_{th[0]:g}_{th[1]:g}"] = (th[0], th[1])
                continue
            for name in items:
                if _is_number(name):
                    raise ParameterError(
                        f"cannot mix posture names and angles in {part!r}; give a custom "
                        f"posture as its own 'shoulder,elbow' entry"
                    )
                key = name.lower()
                if key not in POSTURES_DEG:
                    from brachium.errors import unknown_option

                    raise unknown_option("posture", name,
                                         [*POSTURES_DEG, "'shoulder,elbow' in degrees"])
                out[key] = POSTURES_DEG[key]
    if not out:
        raise ParameterError("no posture given")
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------------------------------------
# model helpers


@dataclass(frozen=True)
class _Layout:
    q: list[int]
    qd: list[int]
    other: list[int]
    force: list[int]
    hand: list[int]
    limit: list[int]


def _layout(model: Model) -> _Layout:
    q = [i for i, n in enumerate(model.states) if n.startswith("theta_")]
    qd = [i for i, n in enumerate(model.states) if n.startswith("omega_")]
    if len(q) != 2 or len(qd) != 2:
        raise ParameterError(
            f"the stiffness experiment needs a two-joint arm (states theta_*/omega_*); "
            f"model {model.name!r} has states {list(model.states)}"
        )
    other = [i for i in range(model.nx) if i not in q and i not in qd]
    force = [model.parameter_index("hand_force_x"), model.parameter_index("hand_force_y")]
    hand = [model.output_index("hand_x"), model.output_index("hand_y")]
    limit = [i for i, n in enumerate(model.outputs) if n.startswith("tau_limit_")]
    return _Layout(q, qd, other, force, hand, limit)


def _parameters(model: Model, parameters: Mapping[str, float] | None) -> np.ndarray:
    p = model.parameter_vector(parameters)
    if not np.all(np.isfinite(p)):
        raise ParameterError("parameters must be finite")
    return p


# ---------------------------------------------------------------------------------------------
# holding a posture


@dataclass
class HeldPosture:
    """A posture held by constant controls: equilibrium state, controls and checks."""

    theta: np.ndarray  # [rad]
    x: np.ndarray  # equilibrium state
    u: np.ndarray  # constant controls
    p: np.ndarray  # parameter vector (hand force zero)
    co_contraction: float
    residual: float  # max |ẋ| at the solution
    drift_angle: float = math.nan  # max |Δθ| over the drift check [rad]
    drift_hand: float = math.nan  # max |Δhand| over the drift check [m]
    drift_duration: float = 0.0  # [s]
    controls: tuple[str, ...] = field(default_factory=tuple)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "theta_deg": np.degrees(self.theta).tolist(),
            # Ipopt may end a hair below the 0 bound: report clipped values (and no "-0.000")
            "controls": dict(zip(self.controls, (np.maximum(self.u, 0.0) + 0.0).tolist(),
                                 strict=True)),
            "co_contraction": self.co_contraction,
            "residual": self.residual,
            "drift_angle_rad": self.drift_angle,
            "drift_hand_m": self.drift_hand,
            "drift_duration_s": self.drift_duration,
        }


def hold_posture(
    model: Model,
    theta: Sequence[float],
    co_contraction: float = 0.0,
    *,
    parameters: Mapping[str, float] | None = None,
    drift_duration: float = 0.1,
    dt: float = DEFAULT_DT,
    tol: float = 1e-7,
) -> HeldPosture:
    """Controls holding the arm still at joint angles ``theta`` [rad] (shoulder, elbow).

    Minimum ``Σ u²`` with ``ẋ = 0`` at zero velocity (the torque balance of muscles, gravity and
    joint limits; steady activation and tendon states), ``u_lb ≤ u ≤ u_ub`` and, for
    ``co_contraction = C > 0``, every control ``≥ C`` (C in [0, 1]). Then simulates
    ``drift_duration`` [s] with RK4 (step ``dt``) and records the drift of the joint angles and
    of the hand.

    Raises:
        SolverError: the posture cannot be held (Ipopt fails, or the balance residual stays above
            ``tol``), with the posture and the remaining residual in the message.
    """
    lay = _layout(model)
    co_contraction = check_range("co_contraction", co_contraction, 0.0, 1.0)
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.size != 2 or not np.all(np.isfinite(theta)):
        raise ParameterError(f"theta must be two finite joint angles [rad], got {theta}")
    p = _parameters(model, parameters)
    p[lay.force] = 0.0
    nu, nz = model.nu, len(lay.other)
    w = ca.SX.sym("w", nu + nz)
    x = ca.SX.zeros(model.nx)
    x[lay.q[0]], x[lay.q[1]] = theta[0], theta[1]
    for k, i in enumerate(lay.other):
        x[i] = w[nu + k]
    u = w[:nu]
    xdot = model.dynamics(x, u, ca.DM(p))
    rows = [i for i in range(model.nx) if i not in lay.q]  # θ rows are ω = 0 identically
    g = xdot[rows]
    lbw = np.concatenate([np.maximum(model.u_lb, co_contraction if nu else 0.0),
                          model.x_lb[lay.other]])
    ubw = np.concatenate([model.u_ub, model.x_ub[lay.other]])
    if np.any(lbw > ubw):
        raise ParameterError(
            f"co_contraction {co_contraction} exceeds the control upper bounds {model.u_ub}"
        )
    w0 = np.concatenate([np.clip(np.full(nu, max(0.1, co_contraction)), lbw[:nu], ubw[:nu]),
                         model.x0[lay.other]])
    solver = ca.nlpsol("hold", "ipopt", {"x": w, "f": ca.sumsqr(u), "g": g}, {
        "print_time": False,
        "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "constr_viol_tol": 1e-12,
                  "max_iter": 500},
    })
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
    wopt = np.asarray(sol["x"]).ravel()
    residual = float(np.max(np.abs(np.asarray(sol["g"]).ravel()))) if g.numel() else 0.0
    status = solver.stats().get("return_status", "?")
    label = f"({math.degrees(theta[0]):.1f}°, {math.degrees(theta[1]):.1f}°)"
    if not solver.stats().get("success", False) or residual > tol:
        extra = ""
        if "gravity" in model.parameters and p[model.parameter_index("gravity")] != 0:
            extra = " (with gravity; the protocol's horizontal plane is gravity=0)"
        raise SolverError(
            f"posture {label} cannot be held by model {model.name!r} with controls in "
            f"[{lbw[:nu].min():g}, {ubw[:nu].max():g}] (co_contraction {co_contraction:g})"
            f"{extra}: Ipopt {status}, remaining |ẋ| = {residual:.3g}"
        )
    xeq = np.zeros(model.nx)
    xeq[lay.q] = theta
    xeq[lay.other] = wopt[nu:]
    held = HeldPosture(theta, xeq, wopt[:nu], p, co_contraction, residual,
                       controls=model.controls)
    if drift_duration > 0:
        traj = simulate(model, xeq, wopt[:nu], drift_duration, dt=min(dt, drift_duration),
                        method="rk4", parameters=dict(zip(model.parameters, p, strict=True)))
        if not traj.complete:
            raise SolverError(f"drift check of posture {label} failed: "
                              f"{traj.metadata.get('error')}")
        held.drift_angle = float(np.max(np.abs(traj.x[:, lay.q] - theta)))
        hand = np.column_stack([traj["hand_x"], traj["hand_y"]])
        held.drift_hand = float(np.max(np.linalg.norm(hand - hand[0], axis=1)))
        held.drift_duration = drift_duration
    return held


# ---------------------------------------------------------------------------------------------
# fitting and ellipses


def fit_stiffness(dx: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares ``K`` (2 × 2) with ``K dx_i ≈ F_i``; returns ``(K, R²)``.

    ``dx`` and ``forces`` are (n, 2) [m, N], n ≥ 2 with the displacements spanning the plane.
    """
    dx = np.asarray(dx, dtype=float).reshape(-1, 2)
    forces = np.asarray(forces, dtype=float).reshape(-1, 2)
    if dx.shape != forces.shape or len(dx) < 2:
        raise ParameterError(f"need matching (n >= 2, 2) displacements and forces, got "
                             f"{dx.shape} and {forces.shape}")
    gram = dx.T @ dx
    if np.linalg.cond(gram) > 1e12:
        raise SolverError("hand displacements do not span the plane; stiffness undefined")
    K = np.linalg.solve(gram, dx.T @ forces).T
    resid = forces - dx @ K.T
    total = forces - forces.mean(axis=0)
    ss_tot = float(np.sum(total**2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else math.nan
    return K, r2


def ellipse(K: np.ndarray) -> dict[str, float]:
    """Stiffness ellipse of ``K``: major-axis orientation [deg] in (-90, 90], shape, area,
    and the half-axes ``sigma_max``, ``sigma_min`` (singular values) [N/m]."""
    K = np.asarray(K, dtype=float).reshape(2, 2)
    U, S, _ = np.linalg.svd(K)
    ux, uy = U[0, 0], U[1, 0]
    phi = math.degrees(math.atan2(uy, ux))
    if phi <= -90.0:
        phi += 180.0
    elif phi > 90.0:
        phi -= 180.0
    return {
        "orientation_deg": phi,
        "shape": float(S[1] / S[0]) if S[0] > 0 else math.nan,
        "area": float(math.pi * S[0] * S[1]),
        "sigma_max": float(S[0]),
        "sigma_min": float(S[1]),
    }


def directions_unit(n: int = 8) -> np.ndarray:
    """(n, 2) unit vectors ``(cos, sin)`` of ``n`` directions ``360°/n`` apart, from 0°."""
    angles = 2 * np.pi * np.arange(n) / n
    return np.column_stack([np.cos(angles), np.sin(angles)])


# ---------------------------------------------------------------------------------------------
# analytic stiffness


def _linearise(model: Model, held: HeldPosture) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At the held posture: A = ∂f/∂x, B = ∂f/∂(hand force), H = ∂(hand position)/∂x."""
    lay = _layout(model)
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", model.n_params)
    f = model.dynamics(x, held.u, p)
    hand = model.output_function(x, held.u, p)[lay.hand]
    jac = ca.Function("linearised", [x, p], [ca.jacobian(f, x), ca.jacobian(f, p)[:, lay.force],
                                      ca.jacobian(hand, x)])
    A, B, H = (np.asarray(v) for v in jac(held.x, held.p))
    return A, B, H


def analytic_stiffness(model: Model, held: HeldPosture) -> dict[str, np.ndarray]:
    """Quasi-static endpoint stiffness ``K_x`` [N/m] and joint stiffness ``K_q`` [N m/rad] of
    the linearised equilibrium (zero hand force); also the hand Jacobian ``J`` [m/rad]."""
    lay = _layout(model)
    A, B, H = _linearise(model, held)
    dxdF = -np.linalg.solve(A, B)
    C = H @ dxdF  # hand compliance [m/N]
    K = np.linalg.inv(C)
    J = H[:, lay.q]
    Kq = J.T @ K @ J
    return {"K": K, "K_q": Kq, "J": J, "compliance": C}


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
    lay = _layout(model)
    free = lay.q + lay.other
    z = ca.SX.sym("z", len(free))
    fv = ca.SX.sym("F", 2)
    x = ca.SX.zeros(model.nx)
    for k, i in enumerate(free):
        x[i] = z[k]
    p = ca.SX(held.p)
    p[lay.force[0]], p[lay.force[1]] = fv[0], fv[1]
    rows = [i for i in range(model.nx) if i not in lay.q]
    residual = model.dynamics(x, held.u, p)[rows]
    hand = model.output_function(x, held.u, p)[lay.hand]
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


# ---------------------------------------------------------------------------------------------
# batched perturbations


_BATCH_CACHE: dict[tuple[int, float, int, int], ca.Function] = {}


def _batch_function(model: Model, dt: float, n_steps: int, n_cases: int) -> ca.Function:
    """``(x0, u, P) -> (X_end, hand, tau_limit)`` for ``n_cases`` parameter columns of P: one
    RK4 step mapaccum'd over time and mapped over the cases, a single CasADi call."""
    key = (id(model), dt, n_steps, n_cases)
    if key in _BATCH_CACHE:
        return _BATCH_CACHE[key]
    lay = _layout(model)
    step = rk4_step(model, dt)
    roll = step.mapaccum("roll", n_steps)
    x0 = ca.MX.sym("x0", model.nx)
    u = ca.MX.sym("u", model.nu)
    p = ca.MX.sym("p", model.n_params)
    X = roll(x0, ca.repmat(u, 1, n_steps), ca.repmat(p, 1, n_steps))
    xs, us, ps = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_params)
    y = model.output_function(xs, us, ps)
    sel = ca.Function("sel", [xs, us, ps], [y[lay.hand], y[lay.limit] if lay.limit else 0])
    hand, limit = sel.map(n_steps)(X, ca.repmat(u, 1, n_steps), ca.repmat(p, 1, n_steps))
    single = ca.Function("perturb", [x0, u, p], [X[:, -1], hand, limit])
    batch = single.map(n_cases)
    _BATCH_CACHE[key] = batch
    return batch


@dataclass
class Perturbations:
    """Raw perturbation results of one posture."""

    forces: np.ndarray  # (nF,) force levels [N]
    unit: np.ndarray  # (nD, 2) directions
    dx: np.ndarray  # (nF, nD, 2) hand displacement at the end [m]
    path: np.ndarray  # (nF, nD, n_steps, 2) hand displacement over time [m]
    max_limit: np.ndarray  # (nF, nD) max |τ_limit| over time and joints [N m]
    drift: float  # hand displacement after `duration` without force [m]
    wall: float  # [s] of the batched CasADi call


def perturb(model: Model, held: HeldPosture, forces: Sequence[float], directions: int = 8,
            duration: float = 0.1, dt: float = DEFAULT_DT) -> Perturbations:
    """Apply every (force level, direction) from the held posture for ``duration`` [s] in one
    batched RK4 call (plus one unforced case measuring the drift)."""
    lay = _layout(model)
    forces = np.asarray(forces, dtype=float)
    unit = directions_unit(directions)
    n_steps = max(1, int(round(duration / dt)))
    dt = duration / n_steps
    cases = [np.zeros(2)] + [f * d for f in forces for d in unit]
    P = np.tile(held.p[:, None], (1, len(cases)))
    P[lay.force, :] = np.array(cases).T
    fun = _batch_function(model, dt, n_steps, len(cases))
    t0 = time.perf_counter()
    _, hand, limit = fun(held.x, held.u, P)
    wall = time.perf_counter() - t0
    hand = np.asarray(hand).reshape(2, len(cases), n_steps)  # columns: case-major
    hand0 = np.asarray(model.output_function(held.x, held.u, held.p)).ravel()[lay.hand]
    path = np.transpose(hand, (1, 2, 0)) - hand0  # (cases, steps, 2)
    if lay.limit:
        lim = np.abs(np.asarray(limit)).reshape(len(lay.limit), len(cases), n_steps)
        max_limit = lim.max(axis=(0, 2))
    else:
        max_limit = np.zeros(len(cases))
    nF, nD = len(forces), directions
    return Perturbations(
        forces=forces, unit=unit, dx=path[1:, -1].reshape(nF, nD, 2),
        path=path[1:].reshape(nF, nD, n_steps, 2), max_limit=max_limit[1:].reshape(nF, nD),
        drift=float(np.max(np.linalg.norm(path[0], axis=1))), wall=wall,
    )


# ---------------------------------------------------------------------------------------------
# the experiment


def posture_stiffness(model: Model, theta_deg: tuple[float, float], forces: Sequence[float],
                      directions: int = 8, duration: float = 0.1, co_contraction: float = 0.0,
                      *, parameters: Mapping[str, float] | None = None,
                      dt: float = DEFAULT_DT) -> dict[str, Any]:
    """Hold one posture, perturb it, fit K per force level; returns a JSON-ready dict plus the
    raw :class:`Perturbations` under ``"_raw"``."""
    held = hold_posture(model, np.radians(theta_deg), co_contraction, parameters=parameters,
                        drift_duration=duration, dt=dt)
    raw = perturb(model, held, forces, directions, duration, dt)
    ana = analytic_stiffness(model, held)
    k_dyn = linear_dynamic_stiffness(model, held, duration, directions)
    levels = []
    for i, level in enumerate(raw.forces):
        K, r2 = fit_stiffness(raw.dx[i], level * raw.unit)
        levels.append({
            "force": float(level),
            "K": K.tolist(),
            "K_symmetric": (0.5 * (K + K.T)).tolist(),
            "R2": r2,
            **ellipse(K),
            "max_limit_torque": float(raw.max_limit[i].max()),
            "excluded": bool(raw.max_limit[i].max() > LIMIT_EXCLUSION_TORQUE),
            "max_displacement_mm": float(1e3 * np.linalg.norm(raw.dx[i], axis=1).max()),
        })
    return {
        "theta_deg": list(map(float, theta_deg)),
        "hold": held.as_dict(),
        "drift_batched_m": raw.drift,
        "analytic": {"K": ana["K"].tolist(), "K_q": ana["K_q"].tolist(), **ellipse(ana["K"])},
        "linear_dynamic": {"K": k_dyn.tolist(), **ellipse(k_dyn)},
        "levels": levels,
        "wall_time_s": raw.wall,
        "_raw": raw,
    }


def run_stiffness(
    model: Model,
    postures: str | Iterable[str] | Mapping[str, tuple[float, float]] = tuple(POSTURES_DEG),
    forces: Sequence[float] = DEFAULT_FORCES,
    directions: int = 8,
    duration: float = 0.1,
    co_contraction: float = 0.0,
    out_dir: str | Path | None = None,
    *,
    gravity: float | None = 0.0,
    dt: float = DEFAULT_DT,
    figures: bool = True,
) -> dict[str, Any]:
    """The stiffness protocol over postures and force levels.

    Args:
        model: a two-joint arm with ``hand_force_x/y`` parameters (``brachium.models.arm()``).
        postures: names (extended, eating, literature, initial), ``"θ1,θ2"`` [deg] strings, or
            a mapping ``label -> (shoulder_deg, elbow_deg)``.
        forces: force levels [N], each > 0.
        directions: number of directions (≥ 3), 360°/n apart from 0° (+x).
        duration: perturbation time [s].
        co_contraction: lower bound on every control while holding (0..1).
        out_dir: where to write ``summary.json``, ``table.md`` and ``figures/`` (None: nothing).
        gravity: gravity [m/s²] during the experiment; 0 (default) is the horizontal-plane
            protocol of the human experiments; None keeps the model's default.
        dt: RK4 step [s].
        figures: write figures (when ``out_dir`` is given).

    Returns the summary dict (as written to ``summary.json``); per posture also the raw
    perturbations under ``"_raw"`` (not written).
    """
    postures_deg = dict(postures) if isinstance(postures, Mapping) else parse_postures(postures)
    forces = [check_positive("force level", f, "N") for f in forces]
    if not forces:
        raise ParameterError("at least one force level is needed")
    if int(directions) != directions or not 3 <= directions <= 64:
        raise ParameterError(f"directions must be an integer in [3, 64], got {directions}")
    directions = int(directions)
    duration = check_range("duration", duration, 1e-3, 5.0, "s")
    dt = check_positive("dt", dt, "s")
    co_contraction = check_range("co_contraction", co_contraction, 0.0, 1.0)
    parameters = None if gravity is None else {"gravity": float(gravity)}
    t0 = time.perf_counter()
    results = {}
    failed = {}
    for label, th in postures_deg.items():
        try:
            results[label] = posture_stiffness(model, th, forces, directions, duration,
                                               co_contraction, parameters=parameters, dt=dt)
        except SolverError as exc:
            failed[label] = {"theta_deg": list(map(float, th)), "error": str(exc)}
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {
        "model": model.name,
        "model_options": {k: v for k, v in model.options.items() if k != "segments"},
        "protocol": {
            "forces_N": forces, "directions": directions, "duration_s": duration, "dt_s": dt,
            "co_contraction": co_contraction, "co_contraction_rule": "every control >= C",
            "gravity": None if gravity is None else float(gravity),
            "initial_shoulder_deg": INITIAL_SHOULDER_DEG,
            "fit": "K dx = F (F applied to the hand; = -dF_end of the paper), least squares",
            "exclusion": f"|tau_limit| > {LIMIT_EXCLUSION_TORQUE} N m at any time",
        },
        "postures": results,
        "failed": failed,
        "wall_time_s": wall,
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
        (out / "table.md").write_text(stiffness_table(summary))
        if figures:
            from brachium.analysis.stiffness_figures import stiffness_figures

            summary["figures"] = [str(p) for p in stiffness_figures(summary, out / "figures")]
    return summary


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _jsonable(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.floating | np.integer | np.bool_):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def stiffness_table(summary: Mapping[str, Any]) -> str:
    """Markdown tables like the paper's Table III, one per posture (N/m)."""
    lines = []
    for label, res in summary["postures"].items():
        th = res["theta_deg"]
        lines += [f"## {label} (shoulder {th[0]:g}°, elbow {th[1]:g}°)", "",
                  "| Force [N] | K_xx | K_xy | K_yx | K_yy | R² | orientation [°] | shape | "
                  "area [N²/m²] | excluded |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        rows = [(f"{lv['force']:g}", lv["K"], lv["R2"], lv, "yes" if lv["excluded"] else "")
                for lv in res["levels"]]
        rows.append(("analytic (static)", res["analytic"]["K"], math.nan, res["analytic"], ""))
        rows.append(("linearised, same protocol", res["linear_dynamic"]["K"], math.nan,
                     res["linear_dynamic"], ""))
        for name, K, r2, el, exc in rows:
            r2s = "" if not math.isfinite(r2) else f"{r2:.3f}"
            lines.append(
                f"| {name} | {K[0][0]:.1f} | {K[0][1]:.1f} | {K[1][0]:.1f} | {K[1][1]:.1f} | "
                f"{r2s} | {el['orientation_deg']:.1f} | {el['shape']:.3f} | {el['area']:.4g} | "
                f"{exc} |"
            )
        hold = res["hold"]
        acts = ", ".join(f"{k} {v:.3f}" for k, v in hold["controls"].items())
        lines += ["", f"Controls: {acts}. Drift over {hold['drift_duration_s']:g} s: "
                  f"{hold['drift_hand_m']:.2e} m.", ""]
    for label, res in summary.get("failed", {}).items():
        lines += [f"## {label}: not held", "", res["error"], ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# command line


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``brachium stiffness`` on an ``add_subparsers()`` object."""
    sp = subparsers.add_parser(
        "stiffness", help="endpoint stiffness by hand-force perturbations",
        description="Hold postures, perturb the hand in several directions and force levels, "
        "fit the endpoint stiffness; writes summary.json, table.md and figures/ into --out.")
    sp.add_argument("--model", default="arm", help="arm (the only two-joint muscle model)")
    sp.add_argument("--posture", action="append", default=None,
                    help="extended, eating, literature, initial or 'shoulder,elbow' [deg]; "
                    "repeatable or a comma list (default: all four)")
    sp.add_argument("--forces", default="0.5,1,2,5,10", help="force levels [N]")
    sp.add_argument("--directions", type=int, default=8, help="number of directions (3..64)")
    sp.add_argument("--duration", type=float, default=0.1, help="perturbation time [s]")
    sp.add_argument("--co-contraction", type=float, default=0.0,
                    help="minimum control of every muscle while holding (0..1)")
    sp.add_argument("--gravity", type=float, default=0.0,
                    help="gravity [m/s²] (default 0: horizontal-plane protocol)")
    sp.add_argument("--curves", help="curve family: ko2018, noorani2025, degroote2016")
    sp.add_argument("--tendon", help="rigid or compliant")
    sp.add_argument("--dt", type=float, default=DEFAULT_DT, help="RK4 step [s]")
    sp.add_argument("--no-figures", dest="figures", action="store_false")
    sp.add_argument("--out", required=True, help="output directory")
    sp.set_defaults(func=cmd_stiffness)
    return sp


def cmd_stiffness(args: argparse.Namespace) -> int:
    """Run the stiffness protocol from parsed arguments; prints a short table."""
    from brachium.errors import check_choice
    from brachium.models.arm import arm

    check_choice("model for the stiffness experiment", args.model, ("arm",))
    try:
        forces = [float(v) for v in args.forces.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(
            f"--forces must be comma-separated numbers > 0 [N], got {args.forces!r}") from None
    kwargs: dict[str, Any] = {}
    if args.curves:
        kwargs["curves"] = args.curves
    if args.tendon:
        kwargs["tendon"] = args.tendon
    model = arm(**kwargs)
    postures = parse_postures(args.posture or list(POSTURES_DEG))
    summary = run_stiffness(model, postures, forces, args.directions, args.duration,
                            args.co_contraction, args.out, gravity=args.gravity, dt=args.dt,
                            figures=args.figures)
    for label, res in summary["postures"].items():
        ka = np.array(res["analytic"]["K"])
        print(f"{label}: analytic K = [[{ka[0, 0]:.0f}, {ka[0, 1]:.0f}], "
              f"[{ka[1, 0]:.0f}, {ka[1, 1]:.0f}]] N/m")
        for lv in res["levels"]:
            K = lv["K"]
            print(f"  {lv['force']:g} N: K = [[{K[0][0]:.0f}, {K[0][1]:.0f}], [{K[1][0]:.0f}, "
                  f"{K[1][1]:.0f}]] N/m, R² {lv['R2']:.2f}"
                  f"{', EXCLUDED' if lv['excluded'] else ''}")
    for label, res in summary["failed"].items():
        print(f"{label}: NOT HELD: {res['error']}")
    print(f"wrote {Path(args.out) / 'summary.json'} in {summary['wall_time_s']:.2f} s")
    return 1 if summary["failed"] else 0
