"""Torques from outside the muscles: exoskeleton, hand force, joint limits.

- Exoskeleton (Ko et al. 2018, eq. 13, with a real delay): ``τ_exo = K (θ_ref(t) - θ(t - δ))``
  per joint.
  The model takes ``exo_gain_<j>`` [N m/rad], ``exo_ref_<j>`` [rad], ``exo_delayed_<j>`` [rad]
  (θ(t - δ), supplied by the caller from the state history) and ``exo_delay_on`` (0: use the
  current angle, exact for δ = 0; 1: use ``exo_delayed_<j>``).
- Hand force ``F = (hand_force_x, hand_force_y)`` [N] enters as ``τ = Jᵀ F``.
- Joint limits: a one-sided quadratic spring ``k (max(0, lo - θ)² - max(0, θ - hi)²)``, C¹, zero
  inside the range, ``k = 1000 N m/rad²`` (10° past a limit: 30 N m).
"""

from __future__ import annotations

import casadi as ca

from brachium.models.curves.base import Sym
from brachium.models.model import ModelBuilder

JOINT_LIMIT_STIFFNESS = 1000.0


def exoskeleton_torque(b: ModelBuilder, joint: str, theta: Sym, delay_on: Sym) -> Sym:
    """Declare the exoskeleton parameters of ``joint`` and return its torque [N m].

    ``theta`` must be the state ``theta_<joint>``; the delayed angle ``exo_delayed_<joint>`` is
    recorded as its delayed copy, switched by ``exo_delay_on``."""
    gain = b.parameter(f"exo_gain_{joint}", 0.0)
    ref = b.parameter(f"exo_ref_{joint}", 0.0)
    delayed = b.parameter(f"exo_delayed_{joint}", 0.0)
    b.delayed(f"exo_delayed_{joint}", f"theta_{joint}", "exo_delay_on")
    used = theta + delay_on * (delayed - theta)
    return gain * (ref - used)


def joint_limit_torque(theta: Sym, low: float, high: float) -> Sym:
    """Restoring torque [N m] of a soft joint limit at ``[low, high]`` [rad]."""
    below = ca.fmax(low - theta, 0.0)
    above = ca.fmax(theta - high, 0.0)
    return JOINT_LIMIT_STIFFNESS * (below**2 - above**2)
