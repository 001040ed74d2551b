"""Curves of the upper-limb muscle dynamics paper (Ko et al. 2018, "seed 1").

The "virtual hopper" muscle after Zajac (1989) and Lichtwark & Wilson (2008), as read from the
paper's released code (docs/models.md §2). The paper writes velocities in m/s with shortening
negative and ``Vmax < 0``; here ``v = V / |Vmax|`` (lengthening positive), so ``V / Vmax = -v``.
"""

from __future__ import annotations

from typing import final

import casadi as ca

from brachium.models.curves.base import CurveFamily, Sym
from brachium.models.muscle import MuscleParameters

# active force–length exp(-|(l^b - 1)/s|^a)
FL_A, FL_B, FL_S = 3.1108, 0.8698, 0.3914
# force–velocity: concentric curvature 0.17, eccentric 1.8 - 0.8 (1 - v) / (1 + 7.56 v / 0.17)
FV_K = 0.17
FV_ECC_K = 7.56 / FV_K
# passive 0.0238 exp(5.31 (l - 1))
FP_C, FP_K = 0.0238, 5.31
# Zajac activation time constants [s]
TAU_ACT, TAU_DEACT = 0.0329, 0.0905


@final
class Ko2018(CurveFamily):
    """Zajac / Lichtwark–Wilson curves used for the hopper and the two-link arm of seed 1.

    - force–length: ``exp(-|(l^0.8698 - 1)/0.3914|^3.1108)``;
    - force–velocity: ``(1 + v)/(1 - v/0.17)`` shortening (0 below ``v = -1``),
      ``1.8 - 0.8 (1 - v)/(1 + 7.56 v/0.17)`` lengthening (tends to 1.818);
    - passive: ``0.0238 exp(5.31 (l - 1))`` (2.4 % of F_max at l = 1);
    - tendon: ``dLt = [F + F_max/20 ln(10 - 9 exp(-20 F/F_max))] / kT`` (toe stiffness kT/10,
      then linear kT), extended linearly with the toe stiffness below zero force;
    - activation (Zajac 1989): ``da/dt = u/Ta - (B + (1 - B) u) a / Ta``, ``B = Ta/Td``,
      ``Ta = 0.0329 s``, ``Td = 0.0905 s``.
    """

    name = "ko2018"
    fv_range = (0.0, 1.8 + 0.8 / FV_ECC_K)

    def active_force_length(self, l: Sym) -> Sym:
        # floor at l = 0.01 (where fl is e^-18) so that l^b stays real; a hard max is enough
        # there and costs no exp/log in the hot path
        l_safe = ca.fmax(l, 1e-2)
        # x^k as exp(k ln x) (x > 0 here, and ln 0 = -inf gives 0^k = 0): two cheap libm calls
        # instead of one pow, equal to pow to a few units in the last place
        z = ca.fabs((ca.exp(FL_B * ca.log(l_safe)) - 1.0) * (1.0 / FL_S))
        return ca.exp(-ca.exp(FL_A * ca.log(z)))

    def force_velocity(self, v: Sym) -> Sym:
        concentric = ca.fmax((1.0 + v) / (1.0 - v * (1.0 / FV_K)), 0.0)
        eccentric = 1.8 - 0.8 * (1.0 - v) / (1.0 + FV_ECC_K * v)
        return ca.if_else(v < 0, ca.if_else(v < -1.0, 0.0, concentric), eccentric)

    def force_velocity_inverse(self, fv: Sym) -> Sym:
        concentric = (fv - 1.0) / (1.0 + fv / FV_K)
        g = (1.8 - fv) / 0.8
        eccentric = (1.0 - g) / (1.0 + g * FV_ECC_K)
        return ca.if_else(fv < 1.0, concentric, eccentric)

    def passive_force_length(self, l: Sym) -> Sym:
        return FP_C * ca.exp(FP_K * (l - 1.0))

    def tendon_length(self, f: Sym, muscle: MuscleParameters) -> Sym:
        scale = muscle.f_max / muscle.k_tendon
        f_pos = ca.fmax(f, 0.0)
        toe_and_linear = f_pos + ca.log(10.0 - 9.0 * ca.exp(-20.0 * f_pos)) / 20.0
        stretch = ca.if_else(f < 0, 10.0 * f, toe_and_linear)
        return muscle.l_slack + scale * stretch

    def activation_rate(self, u: Sym, a: Sym) -> Sym:
        b = TAU_ACT / TAU_DEACT
        return u / TAU_ACT - (b + (1.0 - b) * u) * a / TAU_ACT
