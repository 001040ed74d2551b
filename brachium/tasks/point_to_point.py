"""Point-to-point: the hand moves from a start point to a target point, at rest at both ends
(two-link arm; the task behind ``brachium/ArmReach-v0``).

Instance ``c = (target_x, target_y)`` [m]. The distribution of instances: start and target
drawn in joint space (shoulder :data:`SHOULDER_RANGE_DEG`, elbow :data:`ELBOW_RANGE_DEG`), so
that every point lies inside the reachable workspace and the joint range. Success: the hand
within :data:`TOLERANCE_M` of the target moving slower than :data:`SPEED_TOLERANCE`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_positive
from brachium.models.arm import arm as arm_model
from brachium.models.equilibrium import PostureNotHeldError, hold_posture
from brachium.models.model import Model
from brachium.models.skeleton import hand_position, inverse_kinematics, reach_error
from brachium.tasks.circle import check_joint_range, segments
from brachium.tasks.reach import rest_parameters
from brachium.tasks.task import (
    Exoskeleton,
    Target,
    Task,
    effort_terms,
    exoskeleton_metadata,
    make_spec,
    parameter_schedule,
)

NAME = "point-to-point"
INSTANCE = ("target_x", "target_y")
SHOULDER_RANGE_DEG = (10.0, 80.0)
ELBOW_RANGE_DEG = (30.0, 120.0)
TOLERANCE_M = 0.01
SPEED_TOLERANCE = 0.1
#: default weight of the squared hand acceleration ∫ |d²hand/dt²|² dt [m²/s³]
#: (docs/validation.md, "Movement shape": hand jerk makes Ipopt stall on seed 1's curves,
#: whose force–velocity slope jumps at v = 0; the acceleration does not differentiate it)
ACCELERATION_WEIGHT = 1e-2
#: default weight of the final joint accelerations q''(T)² [rad²/s⁴]: the hand ends at rest
FINAL_REST_WEIGHT = 1.0


def _ik(model: Model, points: np.ndarray) -> np.ndarray:
    seg = segments(model)
    problem = reach_error(seg, points)
    if problem:
        raise ParameterError(problem)
    return np.array([np.asarray(inverse_kinematics(seg, ca.DM(p))).ravel() for p in points])


def default_model(preset: str = "table2", passive: str = "physiological") -> Model:
    """The arm of :func:`brachium.tasks.circle.default_model` (seed 1's curves, rigid tendons,
    activation dynamics) with physiological passive dynamics (:mod:`brachium.models.passive`);
    ``passive="seed"`` gives the model of the earlier releases."""
    return arm_model(curves="ko2018", activation_dynamics=True, preset=preset, passive=passive)


def start_state(model: Model, start: tuple[float, float],
                parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """The state at rest with the hand at ``start`` [m]: zero velocity, the activations (and
    tendon forces) of the static optimisation that hold the posture against gravity and the
    passive torques (:func:`brachium.models.equilibrium.hold_posture`, parameters as
    :func:`brachium.tasks.reach.rest_parameters`).

    Raises:
        PostureNotHeldError: the muscles cannot hold the start (the message names it).
    """
    q = _ik(model, np.array([start]))[0]
    x = np.zeros(model.nx)
    x[list(model.coordinates)] = q
    try:
        return hold_posture(model, x, rest_parameters(model, parameters))[0]
    except PostureNotHeldError as err:
        raise PostureNotHeldError(f"point-to-point from rest at start = ({start[0]:g}, "
                             f"{start[1]:g}) m is refused: {err}") from None


def instance(model: Model, options: Mapping[str, Any],
             parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, c)`` for the instance with ``start`` and ``end`` hand points [m]; x0 at rest
    (:func:`start_state`; ``parameters`` as the task's ``parameters`` option)."""
    return (start_state(model, tuple(options["start"]), parameters),
            np.asarray(options["end"], dtype=float))


def sample(rng: np.random.Generator, model: Model, fixed: Mapping[str, Any]
           ) -> dict[str, Any]:
    """``start`` and ``end`` from ``fixed`` or drawn in joint space."""
    seg = segments(model)
    out = {}
    for key in ("start", "end"):
        if fixed.get(key) is not None:
            out[key] = tuple(float(v) for v in fixed[key])
            continue
        q = np.radians([rng.uniform(*SHOULDER_RANGE_DEG), rng.uniform(*ELBOW_RANGE_DEG)])
        out[key] = tuple(float(v) for v in np.asarray(hand_position(seg, ca.DM(q))).ravel())
    return out


def build(
    model: Model | None = None,
    *,
    start: tuple[float, float] = (0.25, -0.35),
    end: tuple[float, float] = (0.35, -0.20),
    duration: float = 0.6,
    effort_weight: float = 1.0,
    effort_kind: str = "excitation2",
    smoothness_weight: float = 0.0,
    metabolic_weight: float = 0.0,
    metabolic_output: str = "metabolic_power",
    jerk_weight: float = 0.0,
    acceleration_weight: float = ACCELERATION_WEIGHT,
    final_rest_weight: float = FINAL_REST_WEIGHT,
    parameters: Mapping[str, float] | None = None,
    exo_joint: str | None = None,
    exo_gain: float = 0.0,
    exo_delay: float = 0.0,
) -> Task:
    """The hand moves from ``start`` to ``end`` [m], at rest at both ends (two-link arm).

    Starts in static equilibrium (:func:`start_state`; a start the muscles cannot hold is
    refused). Cost: ``effort_weight`` × effort, plus ``acceleration_weight`` × ∫ |hand''|² dt
    and ``final_rest_weight`` × |q''(T)|² (straight, single-peaked hand paths, docs/validation.md
    "Movement shape"), and optionally smoothness, metabolic energy (``metabolic_output``) and
    hand jerk (``jerk_weight``); set ``acceleration_weight`` and ``final_rest_weight`` to 0
    for the earlier cost.
    """
    options: dict[str, Any] = dict(
        start=tuple(start), end=tuple(end), duration=duration, effort_weight=effort_weight,
        effort_kind=effort_kind, smoothness_weight=smoothness_weight,
        metabolic_weight=metabolic_weight, metabolic_output=metabolic_output,
        jerk_weight=jerk_weight, acceleration_weight=acceleration_weight,
        final_rest_weight=final_rest_weight,
        parameters=None if parameters is None else tuple(sorted(parameters.items())),
        exo_joint=exo_joint, exo_gain=exo_gain, exo_delay=exo_delay)
    spec = make_spec(NAME, model, options)
    model = model or default_model()
    check_positive("duration", duration, "s")
    q = _ik(model, np.array([start, end]))
    check_joint_range(model, q, "the point-to-point movement")
    initial = dict(zip(model.states, start_state(model, tuple(start), parameters).tolist(),
                       strict=True))
    final = {"theta_shoulder": q[1, 0], "theta_elbow": q[1, 1], "omega_shoulder": 0.0,
             "omega_elbow": 0.0}
    n = len(INSTANCE)
    seg = segments(model)
    t, c = ca.SX.sym("t"), ca.SX.sym("c", n)
    q_end = inverse_kinematics(seg, c)
    joint_reference = ca.Function("joint_reference", [t, c], [q_end + 0 * t], ["t", "c"], ["q"])
    s = ca.fmin(ca.fmax(t / duration, 0), 1)
    path = ca.Function("joint_path", [t, c],
                       [ca.DM(q[0]) + (q_end - ca.DM(q[0])) * (10 * s**3 - 15 * s**4 + 6 * s**5)],
                       ["t", "c"], ["q"])
    terms = effort_terms(model, n, effort_weight, effort_kind, smoothness_weight,
                         metabolic_weight, jerk_weight, ("hand_x", "hand_y"), metabolic_output,
                         final_rest_weight, acceleration_weight)
    exo = None if exo_joint is None else Exoskeleton(exo_joint, exo_gain, exo_delay)
    return Task(
        name=NAME, model=model, duration=duration, terms=tuple(terms),
        instance_names=INSTANCE, instance=np.asarray(end, dtype=float),
        parameters=parameter_schedule(model, parameters, exo, joint_reference, n),
        initial_state=initial, final_state=final,
        joint_reference=joint_reference, joint_path=path,
        target=Target("output", ("hand_x", "hand_y"), (0, 2), TOLERANCE_M,
                      ("hand_vx", "hand_vy"), SPEED_TOLERANCE),
        exoskeleton=exo, guess_activation=None, spec=spec,
        metadata={"task": NAME, "start_m": list(start), "end_m": list(end),
                  "duration_s": duration, "acceleration_weight": acceleration_weight,
                  "final_rest_weight": final_rest_weight, "jerk_weight": jerk_weight,
                  **exoskeleton_metadata(exo)},
    )


