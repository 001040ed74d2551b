"""Muscle–tendon lengths as functions of joint angles [m, rad].

Moment arms are never written separately: every model takes ``MA = -dL/dθ`` of these lengths by
automatic differentiation, so that each muscle does exactly the work its length change implies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca

from brachium.models.curves.base import Sym

DEG = math.pi / 180.0

#: Pigeon et al. (1996) elbow moment arms [mm] as polynomials in the elbow angle [deg]
#: (lowest order first), as printed in Ko et al. 2018 and its code.
PIGEON_MA_BB = (14.660, 4.5322e-1, 1.8047e-3, -2.9883e-5)
PIGEON_MA_TB = (-23.287, -3.0284e-1, 12.886e-3, -19.092e-5, 13.277e-7, -3.5171e-9)
#: MTU lengths at θ = 0 [m] (the code of Ko et al. 2018: 378.06 mm and 260.5 mm)
PIGEON_L0_BB = 0.37806
PIGEON_L0_TB = 0.2605

#: Shoulder MTU lengths of the code of Ko et al. 2018: linear in θ, 200 mm (AD) and 180 mm (PD)
#: at θ = 0, changing by 80 mm over 120°: a constant moment arm of 80/120 mm/deg = 38.2 mm.
SHOULDER_L0_AD = 0.200
SHOULDER_L0_PD = 0.180
SHOULDER_MOMENT_ARM = 0.080 / (120.0 * DEG)
#: The moment arms of the digitised Holzbaur polynomials of Ko et al. 2018 at θ = 0 [m]
#: (AD 10.3 mm, PD 22.6 mm), which their code used for the joint torques while its lengths imply
#: 38.2 mm. The arm's default: it reproduces the hand-loop turning senses of Ko et al. 2018 and
#: holds postures against gravity.
SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0 = (0.0103, 0.0226)
#: The constant moment arms (AD, PD) [m] that the linear shoulder MTU lengths of the code of
#: Ko et al. 2018 imply (38.2 mm each), the alternative to the default.
SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS = (SHOULDER_MOMENT_ARM, SHOULDER_MOMENT_ARM)


def polynomial_moment_arm(coefficients: Sequence[float], theta: Sym) -> Sym:
    """A Pigeon-type moment arm [m] at angle ``theta`` [rad] (coefficients in mm and degrees)."""
    theta_deg = theta / DEG
    return 1e-3 * sum(c * theta_deg**k for k, c in enumerate(coefficients))


def integrated_length(coefficients: Sequence[float], length_at_zero: float, theta: Sym) -> Sym:
    """MTU length [m] ``L(θ) = L(0) - ∫_0^θ MA dθ'`` for a Pigeon-type moment-arm polynomial.

    This replaces the length polynomials of Ko et al. 2018, whose terms of order k >= 2 are k
    times too large.
    """
    integral = sum(
        c * (1.0 / DEG) ** k * theta ** (k + 1) / (k + 1) for k, c in enumerate(coefficients)
    )
    return length_at_zero - 1e-3 * integral


def biceps_length_pigeon(theta: Sym) -> Sym:
    """Biceps brachii MTU length [m] at elbow angle ``theta`` [rad]."""
    return integrated_length(PIGEON_MA_BB, PIGEON_L0_BB, theta)


def triceps_length_pigeon(theta: Sym) -> Sym:
    """Triceps brachii MTU length [m] at elbow angle ``theta`` [rad]."""
    return integrated_length(PIGEON_MA_TB, PIGEON_L0_TB, theta)


def anterior_deltoid_length(theta: Sym, moment_arm: float = SHOULDER_MOMENT_ARM) -> Sym:
    """Anterior deltoid MTU length [m] at shoulder angle ``theta`` [rad] (flexor), with a
    constant ``moment_arm`` [m]."""
    return SHOULDER_L0_AD - moment_arm * theta


def posterior_deltoid_length(theta: Sym, moment_arm: float = SHOULDER_MOMENT_ARM) -> Sym:
    """Posterior deltoid MTU length [m] at shoulder angle ``theta`` [rad] (extensor), with a
    constant ``moment_arm`` [m]."""
    return SHOULDER_L0_PD + moment_arm * theta


def law_of_cosines_length(l_arm: float, d: float, theta: Sym, flexor: bool) -> Sym:
    """Straight-line MTU length [m] of Noorani et al. 2025 (their eq. 1 with the missing square
    root).

    Flexor (biceps): ``sqrt(l² + d² + 2 d l cos θ)``; extensor (triceps):
    ``sqrt(l² + d² - 2 d l cos θ)``, with ``l`` the upper-arm length and ``d`` the insertion
    distance from the elbow.
    """
    sign = 1.0 if flexor else -1.0
    return ca.sqrt(l_arm**2 + d**2 + sign * 2.0 * d * l_arm * ca.cos(theta))
