"""Circle: the hand tracks a circle counter-clockwise (the task of Ko et al. 2018, on the Table II
arm).

Instance ``c = (phase,)`` [rad]: the angle on the circle at t = 0, measured from its lowest
point (0: the circle starts at the bottom, as in the OCP). The distribution of instances: phase
uniform in [0, 2π).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_positive
from brachium.models.arm import PRESETS
from brachium.models.arm import arm as arm_model
from brachium.models.model import Model
from brachium.models.skeleton import Segments, hand_jacobian, inverse_kinematics, reach_error
from brachium.tasks import costs
from brachium.tasks.task import (
    Exoskeleton,
    Task,
    effort_terms,
    exoskeleton_metadata,
    make_spec,
    parameter_schedule,
)

NAME = "circle"
INSTANCE = ("phase",)


def default_model(preset: str = "table2", passive: str | None = None) -> Model:
    """The arm used by the optimiser: the curves of Ko et al. 2018 (ko2018), rigid tendon,
    activation dynamics on (excitations are the controls), Table II or Lan 2008 segments.

    ``passive`` (:mod:`brachium.models.passive`): by default ``physiological`` for Table II
    (as the reach and point-to-point tasks: the ko2018 passive fibre force of seed 1's arm, an
    extending elbow torque of 1.2–5.0 N m with no relaxed angle, is replaced by Wiegner &
    Watts' spring and a joint viscosity; the optimal circle then tracks to 0.02 mm RMS with
    63 % less effort, docs/validation.md "Movement shape") and ``seed`` for ``lan2008``, the
    released code's arm, whose segments carry their own 0.5 N m s/rad of joint damping (with
    ``physiological`` on top, the 0.5 s circle is tracked to 12.8 mm RMS instead of 5.1 mm).

    The De Groote curves are smoother, but with Table II's muscles and the Pigeon lengths the
    biceps works at 0.54 l_opt when the elbow passes 90°, where De Groote's force–length curve
    gives a third of ko2018's force: the arm then cannot flex the elbow far enough to follow
    the default circle (9.87 mm RMS error at full biceps excitation, against 0.13 mm with
    ko2018). ``arm(geometry="calibrated", curves="degroote2016")`` tracks it to 0.13 mm
    (docs/models.md)."""
    passive = default_passive(preset) if passive is None else passive
    return arm_model(curves="ko2018", activation_dynamics=True, preset=preset, passive=passive)


def default_passive(preset: str = "table2") -> str:
    """The circle's passive preset for the arm ``preset``: ``seed`` for ``lan2008`` (the
    released code's arm), else ``physiological`` (:func:`default_model`)."""
    return "seed" if preset == "lan2008" else "physiological"


def segments(model: Model) -> Segments:
    """The arm's segments."""
    return PRESETS[model.options.get("preset", "table2")]


def check_joint_range(model: Model, q: np.ndarray, what: str) -> None:
    """Raise ParameterError if joint angles ``q`` (N, 2) [rad] leave the model's range."""
    for j, name in enumerate(("theta_shoulder", "theta_elbow")):
        i = model.state_index(name)
        lo, hi = model.x_lb[i], model.x_ub[i]
        if np.any(q[:, j] < lo) or np.any(q[:, j] > hi):
            raise ParameterError(
                f"{what} needs {name} in [{math.degrees(q[:, j].min()):.1f}, "
                f"{math.degrees(q[:, j].max()):.1f}] deg, outside the joint range "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
            )


def _functions(seg: Segments, centre: tuple[float, float], radius: float, period: float
               ) -> tuple[ca.Function, ca.Function]:
    t, c = ca.SX.sym("t"), ca.SX.sym("c", 1)
    phi = -math.pi / 2 + c[0] + 2 * math.pi * t / period
    hand = ca.vertcat(centre[0] + radius * ca.cos(phi), centre[1] + radius * ca.sin(phi))
    reference = ca.Function("reference", [t, c], [hand], ["t", "c"], ["hand"])
    q = ca.Function("joint_reference", [t, c], [inverse_kinematics(seg, hand)], ["t", "c"],
                    ["q"])
    return reference, q


def instance(model: Model, task: Task, options: Mapping[str, float]
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, c)`` for ``phase``: on the circle at that phase, moving with the reference
    (joint velocities from the hand Jacobian), muscles relaxed."""
    c = np.array([float(options["phase"])])
    q = np.asarray(task.joint_reference(0.0, c)).ravel()
    seg = segments(model)
    eps = 1e-6
    v = (task.reference_values(np.array([eps]), c) - task.reference_values(np.array([-eps]),
                                                                             c))[0] / (2 * eps)
    qd = np.linalg.solve(np.asarray(hand_jacobian(seg, ca.DM(q))), v)
    x = model.x0.copy()
    x[[model.state_index("theta_shoulder"), model.state_index("theta_elbow")]] = q
    x[[model.state_index("omega_shoulder"), model.state_index("omega_elbow")]] = qd
    for i in model.activation_states:
        x[i] = 0.0
    from brachium.models.musculature import equilibrate_tendons

    return equilibrate_tendons(model, x), c


def sample(rng: np.random.Generator, model: Model, fixed: Mapping[str, float]
           ) -> dict[str, float]:
    """``phase`` from ``fixed`` or uniform in [0, 2π)."""
    phase = fixed.get("phase")
    return {"phase": float(phase) if phase is not None else float(rng.uniform(0, 2 * math.pi))}


def build(
    model: Model | None = None,
    *,
    preset: str = "table2",
    centre: tuple[float, float] | None = None,
    radius: float = 0.075,
    period: float | None = None,
    revolutions: float = 1.0,
    periodic: bool = True,
    phase: float = 0.0,
    tracking_weight: float = 1e4,
    effort_weight: float = 1.0,
    effort_kind: str = "excitation2",
    smoothness_weight: float = 1e-4,
    metabolic_weight: float = 0.0,
    parameters: Mapping[str, float] | None = None,
    exo_joint: str | None = None,
    exo_gain: float = 0.0,
    exo_delay: float = 0.0,
) -> Task:
    """The hand tracks a circle counter-clockwise.

    Defaults: Table II arm, centre (0.30, -0.30) m from the shoulder, radius 0.075 m, one
    revolution in 1 s; ``preset="lan2008"``: the released code's arm, centre (0.5, -0.5) m,
    0.5 s. The circle starts at its lowest point (``phase`` 0). ``periodic`` asks for a steady
    cycle (x(T) = x(0)); otherwise the arm starts at rest on the circle. An exoskeleton pulls
    its joint towards the inverse kinematics of the circle.
    """
    options: dict[str, Any] = dict(
        preset=preset, centre=None if centre is None else tuple(centre), radius=radius,
        period=period, revolutions=revolutions, periodic=periodic, phase=phase,
        tracking_weight=tracking_weight, effort_weight=effort_weight, effort_kind=effort_kind,
        smoothness_weight=smoothness_weight, metabolic_weight=metabolic_weight,
        parameters=None if parameters is None else tuple(sorted(parameters.items())),
        exo_joint=exo_joint, exo_gain=exo_gain, exo_delay=exo_delay)
    spec = make_spec(NAME, model, options)
    model = model or default_model(preset)
    seg = segments(model)
    centre = tuple(centre) if centre is not None else (
        (0.5, -0.5) if preset == "lan2008" else (0.30, -0.30))
    period = period if period is not None else (0.5 if preset == "lan2008" else 1.0)
    check_positive("radius", radius, "m")
    check_positive("period", period, "s")
    check_positive("revolutions", revolutions)
    duration = period * revolutions
    reference, joint_reference = _functions(seg, centre, radius, period)
    c0 = np.array([phase])

    probe = np.linspace(0, period, 721)
    hand = np.asarray(reference.map(len(probe))(probe[None, :], c0)).T
    problem = reach_error(seg, hand)
    if problem:
        raise ParameterError(problem)
    q_probe = np.asarray(joint_reference.map(len(probe))(probe[None, :], c0)).T
    check_joint_range(model, q_probe, f"the circle of radius {radius} m about {centre} m")

    n = len(INSTANCE)
    terms = [costs.hand_tracking(model, lambda t, c: reference(t, c), tracking_weight, n),
             *effort_terms(model, n, effort_weight, effort_kind, smoothness_weight,
                           metabolic_weight)]
    initial: dict[str, float] = {}
    if not periodic:
        q0 = q_probe[0]
        initial = {"theta_shoulder": q0[0], "theta_elbow": q0[1], "omega_shoulder": 0.0,
                   "omega_elbow": 0.0}
    exo = None if exo_joint is None else Exoskeleton(exo_joint, exo_gain, exo_delay)
    return Task(
        name=NAME, model=model, duration=duration, terms=tuple(terms),
        instance_names=INSTANCE, instance=c0,
        parameters=parameter_schedule(model, parameters, exo, joint_reference, n),
        initial_state=initial,
        periodic=tuple(model.states) if periodic else (),
        reference=reference, joint_reference=joint_reference, joint_path=joint_reference,
        exoskeleton=exo, guess_activation=None, spec=spec,
        metadata={"task": NAME, "centre_m": list(centre), "radius_m": radius,
                  "period_s": period, "revolutions": revolutions, "periodic": periodic,
                  "preset": preset, "tracking_weight": tracking_weight,
                  "effort_weight": effort_weight, "effort_kind": effort_kind,
                  **exoskeleton_metadata(exo)},
    )
