"""The curve-family interface and the smooth helpers the families share.

Conventions (all families): normalised fibre length ``l = l_M / l_opt``; normalised fibre
velocity ``v = v_M / v_max`` with **lengthening positive**; normalised force ``f = F / F_max``.
A family converts to its paper's own convention inside its methods.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import casadi as ca

from brachium.models.muscle import MuscleParameters

Sym = ca.SX | ca.MX


def smooth_max(x: Sym, floor: float, width: float) -> Sym:
    """A C-infinity ``max(x, floor)``: softplus with transition width ``width``.

    Written as ``max(d, 0) + w log1p(exp(-|d|/w))`` so that it never overflows.
    """
    d = x - floor
    return floor + ca.fmax(d, 0.0) + width * ca.log1p(ca.exp(-ca.fabs(d) / width))


def clamp(x: Sym, low: float, high: float) -> Sym:
    """Hard clamp ``low <= x <= high`` (piecewise linear)."""
    return ca.fmin(ca.fmax(x, low), high)


class CurveFamily(ABC):
    """One family of normalised Hill-type curves plus its activation dynamics.

    Subclasses are final: each is one paper's set of curves, written once, with its source.
    """

    name: str
    #: range of the force–velocity multiplier: ``(fv(v -> -inf), fv(v -> +inf))``.
    fv_range: tuple[float, float]

    @abstractmethod
    def active_force_length(self, l: Sym) -> Sym:
        """Active force–length multiplier, >= 0, 1 at l = 1 [-]."""

    @abstractmethod
    def force_velocity(self, v: Sym) -> Sym:
        """Force–velocity multiplier, >= 0, 1 at v = 0; v lengthening positive [-]."""

    @abstractmethod
    def force_velocity_inverse(self, fv: Sym) -> Sym:
        """Normalised velocity at which the multiplier equals ``fv`` (inside ``fv_range``)."""

    @abstractmethod
    def passive_force_length(self, l: Sym) -> Sym:
        """Passive fibre force, normalised by F_max [-]."""

    @abstractmethod
    def tendon_length(self, f: Sym, muscle: MuscleParameters) -> Sym:
        """Tendon length [m] carrying normalised force ``f`` (inverse of the force–strain curve)."""

    @abstractmethod
    def activation_rate(self, u: Sym, a: Sym) -> Sym:
        """Activation dynamics da/dt [1/s] for excitation ``u`` and activation ``a``."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
