"""Passive joint dynamics: the presets that say where a model's passive elasticity and viscosity
come from.

Two presets (option ``passive=`` of :func:`brachium.models.elbow` and
:func:`brachium.models.arm`):

- ``seed`` (the factories' default; the models as the seed papers have them): the passive fibre
  force of the curve family in every muscle, no joint element, the joint damping of the arm's
  segment preset (0 for Table II, 0.5 N m s/rad for Lan 2008), none at the elbow model.
- ``physiological``: the passive fibre force is dropped and the joint's passive properties are
  lumped into one visco-elastic joint torque ``τ_p = -k (θ - θ_r) - b θ'`` per joint, with the
  relaxed ("neutral") elbow angle θ_r = 107° and an elbow stiffness k = 0.5 N m/rad inside the
  range of Wiegner & Watts (1986: 19 relaxed subjects, stiffness 0.40–1.8 N m/rad, neutral
  angle 107° ± 10°), and the viscosity b = 0.5 N m s/rad of the arm in seed 1's released code
  (Lan 2008). A lumped passive joint moment fitted to joint measurements is the usual practice
  where the muscles' own passive curves are not calibrated to the joint (Riener & Edrich 1999):
  with seed 2's and seed 1's muscle lengths the fibres' passive force gives a passive elbow
  torque of up to 4.7 N m (De Groote curves) that no measurement supports.

The shoulder has no measured anchor here: in ``physiological`` it gets the same viscosity and no
elastic term (gravity's 5.5 N m/rad about the hanging arm dominates any plausible passive
shoulder stiffness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from brachium.errors import ParameterError, check_choice
from brachium.models.curves.base import Sym
from brachium.models.model import Model


@dataclass(frozen=True)
class JointPassive:
    """A linear visco-elastic joint element ``τ = -k (θ - θ_r) - b θ'`` [N m].

    Attributes:
        stiffness: k [N m/rad], >= 0.
        rest_angle: θ_r [rad], where the elastic torque is zero.
        damping: b [N m s/rad], >= 0.
    """

    stiffness: float
    rest_angle: float
    damping: float

    def __post_init__(self) -> None:
        for name, value, unit in (("stiffness", self.stiffness, "N m/rad"),
                                  ("damping", self.damping, "N m s/rad")):
            if not math.isfinite(value) or value < 0:
                raise ParameterError(f"passive joint {name} must be finite and >= 0 {unit}, "
                                     f"got {value}")
        if not math.isfinite(self.rest_angle):
            raise ParameterError(f"passive joint rest_angle must be finite, got "
                                 f"{self.rest_angle} rad")

    def torque(self, theta: Sym, omega: Sym) -> Sym:
        """The passive torque [N m] at angle ``theta`` [rad] and speed ``omega`` [rad/s]."""
        return -self.stiffness * (theta - self.rest_angle) - self.damping * omega


@dataclass(frozen=True)
class PassivePreset:
    """Where a model's passive dynamics come from.

    Attributes:
        name: the preset's name.
        fibre_passive: True keeps the curve family's passive fibre force in every muscle.
        elbow: the elbow's joint element, or None.
        shoulder: the shoulder's joint element (arm only), or None.
        fibre_damping: linear fibre damping β [-] of every muscle, ``β F_max v_M / v_max``
            (OpenSim's ``DeGrooteFregly2016Muscle.fiber_damping``; rigid tendons only). 0 in
            both presets: the joint viscosity lumps it (docs/models.md §8.1).
    """

    name: str
    fibre_passive: bool
    elbow: JointPassive | None = None
    shoulder: JointPassive | None = None
    fibre_damping: float = 0.0


#: Wiegner & Watts 1986: relaxed elbow stiffness 0.40–1.8 N m/rad, neutral angle 107° ± 10°
ELBOW_STIFFNESS = 0.5
ELBOW_REST_ANGLE = math.radians(107.0)
#: joint viscosity of the arm in seed 1's released code (Lan 2008) [N m s/rad]
JOINT_DAMPING = 0.5

PASSIVE_PRESETS: dict[str, PassivePreset] = {
    "seed": PassivePreset("seed", fibre_passive=True),
    "physiological": PassivePreset(
        "physiological", fibre_passive=False,
        elbow=JointPassive(ELBOW_STIFFNESS, ELBOW_REST_ANGLE, JOINT_DAMPING),
        shoulder=JointPassive(0.0, 0.0, JOINT_DAMPING)),
}


def passive_preset(name: str | PassivePreset) -> PassivePreset:
    """The preset called ``name`` (``seed`` or ``physiological``), or ``name`` itself if it is
    a :class:`PassivePreset` (a custom one)."""
    if isinstance(name, PassivePreset):
        return name
    return PASSIVE_PRESETS[check_choice("passive preset", name, PASSIVE_PRESETS)]


def joint_torque(element: JointPassive | None, theta: Sym, omega: Sym) -> Sym:
    """The element's torque [N m], or zero without an element."""
    return 0.0 * theta if element is None else element.torque(theta, omega)


def passive_torque(model: Model, joint: str, angles: np.ndarray) -> np.ndarray:
    """The passive torque [N m] about ``joint`` (``elbow`` or ``shoulder``) at ``angles``
    [rad], everything else at the model's default state: muscles silent (zero activation,
    tendons in isometric equilibrium), zero velocity, no gravity, joint limits excluded. It is
    the muscles' passive fibre torque plus the joint element's (``tau_muscle_<joint>`` +
    ``tau_passive_<joint>``)."""
    from brachium.models.musculature import equilibrate_tendons

    angles = np.atleast_1d(np.asarray(angles, dtype=float))
    p = model.parameter_vector({"gravity": 0.0} if "gravity" in model.parameters else None)
    i = model.state_index(f"theta_{joint}")
    out = np.empty(len(angles))
    for k, angle in enumerate(angles):
        x = model.x0.copy()
        x[list(model.speeds)] = 0.0
        x[list(model.activation_states)] = 0.0
        x[i] = angle
        u = np.zeros(model.nu)
        x = equilibrate_tendons(model, x, u, p)
        y = np.asarray(model.output_function(x, u, p)).ravel()
        passive = y[model.output_index(f"tau_passive_{joint}")] \
            if f"tau_passive_{joint}" in model.outputs else 0.0
        out[k] = y[model.output_index(f"tau_muscle_{joint}")] + passive
    return out


def relaxed_angle(model: Model, joint: str = "elbow", bracket_deg: tuple[float, float] = (
        60.0, 150.0)) -> tuple[float, float]:
    """The relaxed (neutral) angle [rad] where :func:`passive_torque` vanishes inside
    ``bracket_deg`` [deg], and the passive stiffness ``-dτ/dθ`` there [N m/rad] (central
    difference over ±0.5°)."""
    lo, hi = (math.radians(v) for v in bracket_deg)
    angle = brentq(lambda th: float(passive_torque(model, joint, np.array([th]))[0]), lo, hi,
                   xtol=1e-10)
    h = math.radians(0.5)
    tau = passive_torque(model, joint, np.array([angle - h, angle + h]))
    return angle, float(-(tau[1] - tau[0]) / (2 * h))
