"""Rigid-body mechanics of the planar two-link arm (Ko et al. 2018, eqs. 1–7).

θ1 (shoulder) and θ2 (elbow) are zero with the arm hanging down, positive lifting it forward;
x forward, y up, origin at the shoulder. ``M q'' + C q' + τ_G = τ``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from brachium.errors import check_positive
from brachium.models.curves.base import Sym


@dataclass(frozen=True)
class Segments:
    """Mass [kg], length [m], COM distance from the proximal joint [m], inertia about the COM
    [kg m²] of the upper arm (1) and forearm (2), and viscous joint damping [N m s/rad]."""

    m1: float
    l1: float
    r1: float
    i1: float
    m2: float
    l2: float
    r2: float
    i2: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        for name in ("m1", "l1", "r1", "i1", "m2", "l2", "r2", "i2"):
            check_positive(name, getattr(self, name))
        if self.damping < 0:
            raise ValueError(f"damping must be >= 0 N m s/rad, got {self.damping}")

    @property
    def alpha(self) -> float:
        """Eq. 2: I1 + I2 + m1 r1² + m2 (l1² + r2²) [kg m²]."""
        return self.i1 + self.i2 + self.m1 * self.r1**2 + self.m2 * (self.l1**2 + self.r2**2)

    @property
    def beta(self) -> float:
        """Eq. 3: m2 l1 r2 [kg m²]."""
        return self.m2 * self.l1 * self.r2

    @property
    def delta(self) -> float:
        """Eq. 4: I2 + m2 r2² [kg m²] (forearm inertia about the elbow)."""
        return self.i2 + self.m2 * self.r2**2


#: Ko et al. 2018, Table II (humerus; ulna + radius), inertias in kg m² (the table's unit is a
#: misprint).
TABLE_II = Segments(m1=1.79, l1=0.30, r1=0.1308, i1=0.01321, m2=1.09, l2=0.2525, r2=0.1004,
                    i2=0.00563)
#: The arm of the released RL code of Ko et al. 2018 (Lan 2008): COM at mid-link, I = m l²/3
#: about the joint, i.e. m l²/12 about the COM, damping 0.5 N m s/rad.
LAN2008 = Segments(m1=2.1, l1=0.30, r1=0.15, i1=2.1 * 0.30**2 / 12, m2=1.0, l2=0.51, r2=0.255,
                   i2=1.0 * 0.51**2 / 12, damping=0.5)


def mass_matrix(s: Segments, q: Sym) -> Sym:
    """Eq. 5: the inertia matrix M(q) [kg m²]."""
    c2 = ca.cos(q[1])
    return ca.blockcat([[s.alpha + 2 * s.beta * c2, s.delta + s.beta * c2],
                        [s.delta + s.beta * c2, s.delta]])


def coriolis_matrix(s: Segments, q: Sym, qd: Sym) -> Sym:
    """Eq. 6: C(q, q') [kg m²/s], so that C q' are the Coriolis and centrifugal torques."""
    s2 = ca.sin(q[1])
    b = s.beta
    return ca.blockcat([[-b * s2 * qd[1], -b * s2 * (qd[0] + qd[1])], [b * s2 * qd[0], 0]])


def gravity_torque(s: Segments, q: Sym, g: Sym) -> Sym:
    """Eq. 7: τ_G(q) [N m] for gravitational acceleration ``g`` [m/s²]."""
    t12 = s.m2 * g * s.r2 * ca.sin(q[0] + q[1])
    return ca.vertcat((s.m1 * s.r1 + s.m2 * s.l1) * g * ca.sin(q[0]) + t12, t12)


def potential_energy(s: Segments, q: Sym, g: Sym) -> Sym:
    """Gravitational potential energy [J], zero with both COMs at the shoulder height."""
    return -(s.m1 * s.r1 + s.m2 * s.l1) * g * ca.cos(q[0]) - s.m2 * g * s.r2 * ca.cos(q[0] + q[1])


def hand_position(s: Segments, q: Sym) -> Sym:
    """Hand (forearm tip) position (x, y) [m]."""
    return ca.vertcat(
        s.l1 * ca.sin(q[0]) + s.l2 * ca.sin(q[0] + q[1]),
        -s.l1 * ca.cos(q[0]) - s.l2 * ca.cos(q[0] + q[1]),
    )


def hand_jacobian(s: Segments, q: Sym) -> Sym:
    """d(hand position)/dq [m/rad], 2 × 2."""
    c1, c12 = ca.cos(q[0]), ca.cos(q[0] + q[1])
    s1, s12 = ca.sin(q[0]), ca.sin(q[0] + q[1])
    return ca.blockcat([[s.l1 * c1 + s.l2 * c12, s.l2 * c12],
                        [s.l1 * s1 + s.l2 * s12, s.l2 * s12]])


def forward_dynamics(s: Segments, q: Sym, qd: Sym, tau: Sym, g: Sym) -> Sym:
    """q'' [rad/s²] from eq. 1 with viscous damping: M q'' = τ - C q' - τ_G - b q'."""
    rhs = tau - coriolis_matrix(s, q, qd) @ qd - gravity_torque(s, q, g) - s.damping * qd
    m = mass_matrix(s, q)
    inv_det = 1.0 / (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])  # M is SPD: det > 0
    return inv_det * ca.vertcat(m[1, 1] * rhs[0] - m[0, 1] * rhs[1],
                                m[0, 0] * rhs[1] - m[1, 0] * rhs[0])


def inverse_kinematics(s: Segments, hand: Sym) -> Sym:
    """Joint angles (θ1, θ2) [rad] that put the hand at ``hand`` (x, y) [m], elbow flexed
    (θ2 >= 0); symbolic (SX/MX) or a numeric 2-vector. Unreachable points give NaN: check
    with :func:`reach_error` first."""
    c2 = (hand[0] ** 2 + hand[1] ** 2 - s.l1**2 - s.l2**2) / (2 * s.l1 * s.l2)
    th2 = ca.acos(c2)
    th1 = ca.atan2(hand[0], -hand[1]) - ca.atan2(s.l2 * ca.sin(th2), s.l1 + s.l2 * ca.cos(th2))
    return ca.vertcat(th1, th2)


def reach_error(s: Segments, hand: np.ndarray) -> str | None:
    """None if every row of ``hand`` (N, 2) [m] is reachable, else a message naming the first
    point that is not."""
    hand = np.atleast_2d(hand)
    d = np.hypot(hand[:, 0], hand[:, 1])
    bad = np.nonzero((d > s.l1 + s.l2) | (d < abs(s.l1 - s.l2)))[0]
    if not len(bad):
        return None
    x, y = hand[bad[0]]
    return (f"hand position ({x:.3f}, {y:.3f}) m is {d[bad[0]]:.3f} m from the shoulder; the "
            f"arm reaches from {abs(s.l1 - s.l2):.3f} to {s.l1 + s.l2:.3f} m")
