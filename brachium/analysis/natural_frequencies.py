"""Natural frequencies of the two-link arm with one joint locked (Ko et al. 2018,
section IV).

For each locked case the free joint is a compound pendulum. Linearised about the equilibrium
that the locked case actually has (the paper's formulas evaluated at θ = (0, π/2) give 0 Hz for
the elbow, and its printed values come from a slip in its code, docs/models.md):

- shoulder free, elbow locked at θ2: ``τ_G1 = A sin θ1 + B sin(θ1 + θ2)``, equilibrium where it
  vanishes, stiffness ``sqrt(A² + B² + 2 A B cos θ2)``, inertia ``M11(θ2) = α + 2 β cos θ2``;
- elbow free, shoulder locked at θ1: equilibrium ``θ1 + θ2 = 0``, stiffness ``m2 g r2``,
  inertia ``M22 = δ``;

``f = sqrt(stiffness / inertia) / 2π``. Beside it the frequency is measured from simulated
oscillations (small, and the paper's large swing from θ = (0, π/2)), by the mean period between
successive upward crossings of the equilibrium angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from brachium.errors import SolverError, check_choice
from brachium.models.skeleton import TABLE_II, Segments

LOCKED = ("elbow", "shoulder")


@dataclass(frozen=True)
class LockedPendulum:
    """The one-DOF pendulum left when one joint of the arm is locked."""

    free_joint: str
    inertia: float  # [kg m²]
    stiffness: float  # [N m/rad], gravity stiffness at the equilibrium
    equilibrium: float  # [rad], free joint angle at rest
    gravity_torque: ca.Function  # θ_free -> τ_G [N m]

    @property
    def frequency_hz(self) -> float:
        """Linearised natural frequency [Hz]."""
        return math.sqrt(self.stiffness / self.inertia) / (2 * math.pi)


def locked_pendulum(locked: str, locked_angle: float, segments: Segments = TABLE_II,
                    g: float = 9.81) -> LockedPendulum:
    """Closed-form pendulum of the free joint when ``locked`` ("elbow"/"shoulder") is fixed."""
    check_choice("locked joint", locked, LOCKED)
    s = segments
    th = ca.SX.sym("theta")
    if locked == "elbow":
        a, b = (s.m1 * s.r1 + s.m2 * s.l1) * g, s.m2 * g * s.r2
        tau = a * ca.sin(th) + b * ca.sin(th + locked_angle)
        # A sin θ + B sin(θ + θ2) = R sin(θ + φ), R = |A + B e^{iθ2}|
        phi = math.atan2(b * math.sin(locked_angle), a + b * math.cos(locked_angle))
        stiffness = math.hypot(a + b * math.cos(locked_angle), b * math.sin(locked_angle))
        return LockedPendulum("shoulder", s.alpha + 2 * s.beta * math.cos(locked_angle),
                              stiffness, -phi, ca.Function("tau_g", [th], [tau]))
    tau = s.m2 * g * s.r2 * ca.sin(locked_angle + th)
    return LockedPendulum("elbow", s.delta, s.m2 * g * s.r2, -locked_angle,
                          ca.Function("tau_g", [th], [tau]))


def simulated_frequency(p: LockedPendulum, theta0: float, duration: float = 10.0,
                        dt: float = 1e-3) -> float:
    """Frequency [Hz] of the pendulum released at rest from ``theta0`` [rad], measured from the
    simulated motion (CVODES, tolerances 1e-10) as the mean period between upward crossings
    of the equilibrium."""
    x = ca.SX.sym("x", 2)
    ode = ca.vertcat(x[1], -p.gravity_torque(x[0]) / p.inertia)
    grid = np.arange(1, int(round(duration / dt)) + 1) * dt
    integ = ca.integrator("pendulum", "cvodes", {"x": x, "ode": ode}, 0.0, grid,
                          {"reltol": 1e-10, "abstol": 1e-10})
    theta = np.concatenate([[theta0], np.asarray(integ(x0=[theta0, 0.0])["xf"])[0]])
    t = np.concatenate([[0.0], grid])
    d = theta - p.equilibrium
    idx = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0]
    if len(idx) < 2:
        raise SolverError(
            f"the {p.free_joint} released at {math.degrees(theta0):.4g} deg makes fewer than two "
            f"oscillations in {duration:g} s (its equilibrium is "
            f"{math.degrees(p.equilibrium):.4g} deg); start further from it or simulate longer")
    crossings = t[idx] - d[idx] * dt / (d[idx + 1] - d[idx])  # linear interpolation
    return 1.0 / float(np.mean(np.diff(crossings)))


def natural_frequencies(segments: Segments = TABLE_II, g: float = 9.81,
                        initial: tuple[float, float] = (0.0, math.pi / 2),
                        small_amplitude: float = 0.01) -> dict[str, dict[str, float]]:
    """Shoulder (elbow locked at ``initial[1]``) and elbow (shoulder locked at ``initial[0]``)
    natural frequencies [Hz]: linearised, simulated small oscillation, and the paper's large
    swing from ``initial`` [rad]."""
    result = {}
    for locked, locked_angle, start in (("elbow", initial[1], initial[0]),
                                        ("shoulder", initial[0], initial[1])):
        p = locked_pendulum(locked, locked_angle, segments, g)
        result[p.free_joint] = {
            "locked_joint": locked,
            "locked_angle_deg": math.degrees(locked_angle),
            "equilibrium_deg": math.degrees(p.equilibrium),
            "linearised_hz": p.frequency_hz,
            "small_oscillation_hz": simulated_frequency(p, p.equilibrium + small_amplitude),
            "large_swing_hz": simulated_frequency(p, start),
            "large_swing_amplitude_deg": math.degrees(abs(start - p.equilibrium)),
        }
    return result
