"""Metabolic power of one muscle [W].

Two models, both functions of activation and fibre state:

- :func:`alexander_power` — the formula of the family of Alexander (1997) used by Ko et al. 2018
  (docs/models.md §5.1): ``P = F_max a |v_max| phi(r)``, ``r = -v_M / v_max`` (shortening positive),
  ``phi = 0.23 - 0.16 exp(-8 r)`` shortening, ``0.01 - 0.11 r + 0.06 exp(23 r)`` lengthening.
- :func:`umberger_power` — Umberger, Gerritsen & Martin (2003), Comput Methods Biomech Biomed
  Engin 6:99, with activation used for both excitation and activation, 50 % fast-twitch fibres,
  a maximum fibre velocity of 12 l_opt/s for fast-twitch (2.5 times the slow-twitch value) and
  the aerobic scale S = 1.5; the negative-work clamp of the original is omitted.
"""

from __future__ import annotations

import casadi as ca

from brachium.models.curves.base import Sym
from brachium.models.muscle import MuscleParameters

#: muscle density [kg/m^3] and specific tension [Pa] (Umberger et al. 2003)
MUSCLE_DENSITY = 1059.7
SPECIFIC_TENSION = 0.25e6


def alexander_power(muscle: MuscleParameters, a: Sym, vm: Sym) -> Sym:
    """Alexander-type metabolic power [W] of Ko et al. 2018, activation ``a``, fibre velocity
    [m/s]."""
    r = -vm / muscle.v_max
    shortening = 0.23 - 0.16 * ca.exp(-8.0 * r)
    lengthening = 0.01 - 0.11 * r + 0.06 * ca.exp(23.0 * r)
    phi = ca.if_else(r >= 0, shortening, lengthening)
    return muscle.f_max * a * muscle.v_max * phi


def muscle_mass(muscle: MuscleParameters) -> float:
    """Muscle mass [kg] from F_max / specific tension * l_opt * density."""
    return MUSCLE_DENSITY * muscle.f_max / SPECIFIC_TENSION * muscle.l_opt


def umberger_power(
    muscle: MuscleParameters,
    a: Sym,
    lm: Sym,
    vm: Sym,
    fibre_force_active: Sym,
    fl: Sym,
    fast_twitch: float = 0.5,
) -> Sym:
    """Umberger 2003 metabolic power [W]: activation/maintenance, shortening/lengthening, work.

    Args:
        muscle: the muscle's parameters.
        a: activation [-].
        lm: fibre length [m].
        vm: fibre velocity [m/s], lengthening positive.
        fibre_force_active: contractile-element force [N].
        fl: active force–length multiplier [-] (scales the heat rates above l_opt).
        fast_twitch: fraction of fast-twitch fibres [-].
    """
    scale = 1.5
    v_ft = 12.0
    v_st = v_ft / 2.5
    alpha_st, alpha_ft = 100.0 / v_st, 153.0 / v_ft
    alpha_l = 4.0 * alpha_st
    v_bar = vm / muscle.l_opt  # [l_opt/s]
    long_fibre = lm > muscle.l_opt
    # a**0.6 of an activation a solver left a hair below 0 (Ipopt relaxes bounds by ~1e-8)
    # would be NaN: the power law is evaluated at max(a, 0)
    h_am = (1.28 * 100 * fast_twitch + 25.0) * ca.fmax(a, 0.0) ** 0.6 * scale
    h_am = ca.if_else(long_fibre, (0.4 + 0.6 * fl) * h_am, h_am)
    short = (-alpha_st * v_bar * (1 - fast_twitch) - alpha_ft * v_bar * fast_twitch) * a**2
    heat_sl = ca.if_else(v_bar <= 0, short, alpha_l * v_bar * a) * scale
    heat_sl = ca.if_else(long_fibre, fl * heat_sl, heat_sl)
    mass = muscle_mass(muscle)
    work = -fibre_force_active * vm
    return mass * (h_am + heat_sl) + work
