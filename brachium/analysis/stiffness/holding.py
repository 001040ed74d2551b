"""Holding a posture with constant controls: static optimisation, then a drift check."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from brachium.analysis.stiffness.layout import layout
from brachium.analysis.stiffness.layout import parameters as parameter_vector
from brachium.errors import ParameterError, SolverError, check_range
from brachium.models.model import Model
from brachium.models.simulate import simulate

#: default RK4 step of the drift check and the perturbations [s]
DEFAULT_DT = 2.5e-4


@dataclass(frozen=True, eq=False)
class HeldPosture:
    """A posture held by constant controls: equilibrium state, controls and checks.

    Attributes:
        theta: joint angles [rad].
        x: equilibrium state.
        u: constant controls.
        p: parameter vector (hand force zero).
        co_contraction: lower bound of every control while holding.
        residual: max |ẋ| at the solution.
        drift_angle: max |Δθ| over the drift check [rad] (NaN: not checked).
        drift_hand: max |Δhand| over the drift check [m].
        drift_duration: length of the drift check [s].
        controls: the control names.
    """

    theta: np.ndarray
    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    co_contraction: float
    residual: float
    drift_angle: float = math.nan
    drift_hand: float = math.nan
    drift_duration: float = 0.0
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
    lay = layout(model)
    q, other = list(lay.q), list(lay.other)
    co_contraction = check_range("co_contraction", co_contraction, 0.0, 1.0)
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.size != 2 or not np.all(np.isfinite(theta)):
        raise ParameterError(f"theta must be two finite joint angles [rad], got {theta}")
    p = parameter_vector(model, parameters)
    p[list(lay.force)] = 0.0
    nu, nz = model.nu, len(other)
    w = ca.SX.sym("w", nu + nz)
    x = ca.SX.zeros(model.nx)
    x[q[0]], x[q[1]] = theta[0], theta[1]
    for k, i in enumerate(other):
        x[i] = w[nu + k]
    u = w[:nu]
    xdot = model.dynamics(x, u, ca.DM(p))
    rows = [i for i in range(model.nx) if i not in q]  # θ rows are ω = 0 identically
    g = xdot[rows]
    lbw = np.concatenate([np.maximum(model.u_lb, co_contraction if nu else 0.0),
                          model.x_lb[other]])
    ubw = np.concatenate([model.u_ub, model.x_ub[other]])
    if np.any(lbw > ubw):
        raise ParameterError(
            f"co_contraction {co_contraction} exceeds the control upper bounds {model.u_ub}"
        )
    w0 = np.concatenate([np.clip(np.full(nu, max(0.1, co_contraction)), lbw[:nu], ubw[:nu]),
                         model.x0[other]])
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
    xeq[q] = theta
    xeq[other] = wopt[nu:]
    held = HeldPosture(theta, xeq, wopt[:nu], p, co_contraction, residual,
                       controls=model.controls)
    if drift_duration > 0:
        traj = simulate(model, xeq, wopt[:nu], drift_duration, dt=min(dt, drift_duration),
                        method="rk4", parameters=dict(zip(model.parameters, p, strict=True)))
        if not traj.complete:
            raise SolverError(f"drift check of posture {label} failed: "
                              f"{traj.metadata.get('error')}")
        hand = np.column_stack([traj["hand_x"], traj["hand_y"]])
        held = replace(held, drift_angle=float(np.max(np.abs(traj.x[:, q] - theta))),
                       drift_hand=float(np.max(np.linalg.norm(hand - hand[0], axis=1))),
                       drift_duration=drift_duration)
    return held

