"""Curves of the DDQN elbow paper (Noorani et al. 2025, "seed 2").

- active force–length: the paper's 5-term Fourier fit (its eq. 3), valid only near the optimum:
  set to zero outside its support around l = 1, i.e. outside [0.46978, 1.79192], the two roots
  that bracket the main lobe (the series turns positive again outside them);
- force–velocity (its eq. 4, velocity positive in *shortening* there): ``(b - a s)/(b + s)``
  shortening (clamped at zero past s = 1), and the corrected lengthening branch
  ``1.4 - 0.4 exp(-|v|/b)`` (the paper prints ``exp(+|v|/b)``, which turns negative), a = b = 0.25;
- no passive force (the paper omits it);
- tendon: the paper uses rigid tendons only; for a compliant tendon the De Groote 2016 curve is
  borrowed;
- activation: the paper applies activation directly; when activation dynamics are switched on,
  the De Groote 2016 first-order form with the time constants of OpenSim's
  Millard2012EquilibriumMuscle defaults (10 ms / 40 ms).
"""

from __future__ import annotations

from typing import final

import casadi as ca

from brachium.models.curves.base import CurveFamily, Sym
from brachium.models.curves.degroote2016 import activation_rate_tanh, tendon_length_degroote
from brachium.models.muscle import MuscleParameters

FL_A0 = 1.10
FL_A = (-4.3e-2, 6.0e-2, -4.6e-2, 2.0e-2, -0.6e-2)
FL_B = (-47.7e-2, 7.2e-2, 1.5e-2, -1.0e-2, 0.1e-2)
FL_OMEGA = 4.43
#: roots of the Fourier series bracketing its main lobe (computed with scipy.optimize.brentq)
FL_SUPPORT = (0.4697776199453595, 1.791918356352639)
FV_A = FV_B = 0.25
FV_S = 1.4
TAU_ACT, TAU_DEACT = 0.010, 0.040


def fourier_force_length(l: Sym) -> Sym:
    """The raw Fourier series of the paper's eq. 3 (not clamped)."""
    total = FL_A0 / 2
    for n, (a_n, b_n) in enumerate(zip(FL_A, FL_B, strict=True), start=1):
        total = total + a_n * ca.cos(n * FL_OMEGA * l) + b_n * ca.sin(n * FL_OMEGA * l)
    return total


@final
class Noorani2025(CurveFamily):
    """Fourier force–length, rational/exponential force–velocity, no passive force."""

    name = "noorani2025"
    fv_range = (0.0, FV_S)

    def active_force_length(self, l: Sym) -> Sym:
        inside = ca.logic_and(l > FL_SUPPORT[0], l < FL_SUPPORT[1])
        return ca.if_else(inside, ca.fmax(fourier_force_length(l), 0.0), 0.0)

    def force_velocity(self, v: Sym) -> Sym:
        s = -v  # the paper's velocity: shortening positive
        concentric = ca.fmax((FV_B - FV_A * s) / (FV_B + s), 0.0)
        eccentric = FV_S + (1.0 - FV_S) * ca.exp(-ca.fabs(s) / FV_B)
        return ca.if_else(s >= 0, concentric, eccentric)

    def force_velocity_inverse(self, fv: Sym) -> Sym:
        shortening = FV_B * (1.0 - fv) / (fv + FV_A)
        lengthening = -FV_B * ca.log((FV_S - fv) / (FV_S - 1.0))
        return ca.if_else(fv < 1.0, -shortening, lengthening)

    def passive_force_length(self, l: Sym) -> Sym:
        return 0.0 * l

    def tendon_length(self, f: Sym, muscle: MuscleParameters) -> Sym:
        return tendon_length_degroote(f, muscle)

    def activation_rate(self, u: Sym, a: Sym) -> Sym:
        return activation_rate_tanh(u, a, TAU_ACT, TAU_DEACT)
