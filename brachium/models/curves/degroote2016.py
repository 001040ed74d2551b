"""Smooth curves of De Groote et al. (2016), Ann Biomed Eng 44:2922–2936.

The usual choice for direct collocation: every curve is C-infinity. Constants as in the paper and
in OpenSim's ``DeGrooteFregly2016Muscle`` (whose passive curve, with a minimum normalised fibre
length of 0.2, and whose corrected constants are used here so that brachium and OpenSim can be
compared one to one: b11 = 0.81507 so that fl(1) = 1; d1, d4 re-solved so that fv passes through
(-1, 0) and (0, 1); tendon c2 = 1, c3 = 0.2 so that the tendon carries no force at slack length,
and kT = ln(6)/0.049 so that the strain at F_max is 4.9 %).
"""

from __future__ import annotations

import math
from typing import final

import casadi as ca

from brachium.models.curves.base import CurveFamily, Sym, smooth_max
from brachium.models.muscle import MuscleParameters

# active force–length: three Gaussians b1 exp(-0.5 (l - b2)^2 / (b3 + b4 l)^2)
FL_TERMS = (
    (0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
    (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
    (0.1, 1.0, 0.353553390593274, 0.0),
)
# force–velocity d1 asinh(d2 v + d3) + d4, v normalised by v_max (10 l_opt/s in the paper)
FV_D1, FV_D2, FV_D3, FV_D4 = -0.3211346127989808, -8.149, -0.374, 0.8825327733249912
# passive: (exp(kPE (l - 1)/e0) - offset) / (exp(kPE) - offset), zero at l = 0.2
FP_KPE, FP_E0, FP_LMIN = 4.0, 0.6, 0.2
# tendon: f = c1 exp(kT (lt/l_slack - c2)) - c3
T_C1, T_C2, T_C3 = 0.2, 1.0, 0.2
T_KT = math.log((1.0 + T_C3) / T_C1) / 0.049
# activation: tanh-smoothed first-order dynamics [s]
TAU_ACT, TAU_DEACT, ACT_B = 0.015, 0.060, 10.0


def tendon_length_degroote(f: Sym, muscle: MuscleParameters) -> Sym:
    """Tendon length [m] for normalised force f, inverse of De Groote's exponential curve."""
    f_safe = smooth_max(f, -0.15, 0.01)
    return muscle.l_slack * (T_C2 + ca.log((f_safe + T_C3) / T_C1) / T_KT)


def activation_rate_tanh(u: Sym, a: Sym, tau_act: float, tau_deact: float) -> Sym:
    """De Groote 2016 eq. (1)-(2): first-order activation, smoothed switch ``tanh(b (u - a))``
    with the paper's b = 10 (OpenSim's ``activation_dynamics_smoothing`` defaults to 0.1, a
    much softer switch; set it to 10 there to compare)."""
    switch = 0.5 * ca.tanh(ACT_B * (u - a))
    rate_act = (switch + 0.5) / (tau_act * (0.5 + 1.5 * a))
    rate_deact = (0.5 + 1.5 * a) * (0.5 - switch) / tau_deact
    return (rate_act + rate_deact) * (u - a)


@final
class DeGroote2016(CurveFamily):
    """De Groote et al. 2016 smooth curves and tanh-smoothed activation (Ta 15 ms, Td 60 ms)."""

    name = "degroote2016"
    fv_range = (0.0, float("inf"))

    def active_force_length(self, l: Sym) -> Sym:
        total = 0
        for b1, b2, b3, b4 in FL_TERMS:
            total = total + b1 * ca.exp(-0.5 * (l - b2) ** 2 / (b3 + b4 * l) ** 2)
        return total

    def force_velocity(self, v: Sym) -> Sym:
        return ca.fmax(FV_D1 * ca.asinh(FV_D2 * v + FV_D3) + FV_D4, 0.0)

    def force_velocity_inverse(self, fv: Sym) -> Sym:
        return (ca.sinh((fv - FV_D4) / FV_D1) - FV_D3) / FV_D2

    def passive_force_length(self, l: Sym) -> Sym:
        offset = ca.exp(FP_KPE * (FP_LMIN - 1.0) / FP_E0)
        return (ca.exp(FP_KPE * (l - 1.0) / FP_E0) - offset) / (ca.exp(FP_KPE) - offset)

    def tendon_length(self, f: Sym, muscle: MuscleParameters) -> Sym:
        return tendon_length_degroote(f, muscle)

    def activation_rate(self, u: Sym, a: Sym) -> Sym:
        return activation_rate_tanh(u, a, TAU_ACT, TAU_DEACT)
