"""Point-to-point: the hand moves from a start point to a target point, at rest at both ends
(two-link arm; the task behind ``brachium/ArmReach-v0``).

Instance ``c = (target_x, target_y)`` [m]. The distribution of instances: start and target
drawn in joint space (shoulder :data:`SHOULDER_RANGE_DEG`, elbow :data:`ELBOW_RANGE_DEG`), so
that every point lies inside the reachable workspace and the joint range. Success: the hand
within :data:`TOLERANCE_M` of the target moving slower than :data:`SPEED_TOLERANCE`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_positive
from brachium.models.arm import arm as arm_model
from brachium.models.equilibrium import PostureNotHeldError, hold_postures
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


def _columns(points: np.ndarray) -> tuple[ca.DM, ca.DM]:
    """Points (k, 2) as the pair of column DMs that the kinematics of
    :mod:`brachium.models.skeleton` evaluate element by element: every point in one
    evaluation, each with the same floats as on its own."""
    return ca.DM(points[:, 0]), ca.DM(points[:, 1])


def _rows(value: ca.DM, k: int) -> np.ndarray:
    """The (2k,) result of the kinematics on :func:`_columns` as k rows (k, 2)."""
    return np.asarray(value).reshape(2, k).T


def _ik(model: Model, points: np.ndarray) -> np.ndarray:
    seg = segments(model)
    problem = reach_error(seg, points)
    if problem:
        raise ParameterError(problem)
    return _rows(inverse_kinematics(seg, _columns(points)), len(points))


def default_model(preset: str = "table2", passive: str = "physiological") -> Model:
    """The arm of :func:`brachium.tasks.circle.default_model` (seed 1's curves, rigid tendons,
    activation dynamics) with physiological passive dynamics (:mod:`brachium.models.passive`);
    ``passive="seed"`` gives the model of the earlier releases."""
    return arm_model(curves="ko2018", activation_dynamics=True, preset=preset, passive=passive)


def start_states(model: Model, starts: np.ndarray,
                 parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """The states (k, nx) at rest with the hand at each row of ``starts`` (k, 2) [m]: zero
    velocity, the activations (and tendon forces) of the static optimisation that hold the
    posture against gravity and the passive torques
    (:func:`brachium.models.equilibrium.hold_postures`, parameters as
    :func:`brachium.tasks.reach.rest_parameters`), all rows together.

    Raises:
        PostureNotHeldError: the muscles cannot hold a start (the message names the first).
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    x = np.zeros((len(starts), model.nx))
    x[:, list(model.coordinates)] = _ik(model, starts)
    try:
        return hold_postures(model, x, rest_parameters(model, parameters), controls=False)[0]
    except PostureNotHeldError as err:
        start = starts[err.row]
        raise PostureNotHeldError(f"point-to-point from rest at start = ({start[0]:g}, "
                                  f"{start[1]:g}) m is refused: {err}") from None


def start_state(model: Model, start: tuple[float, float],
                parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """The state at rest with the hand at ``start`` [m] (:func:`start_states` of one row).

    Raises:
        PostureNotHeldError: the muscles cannot hold the start (the message names it).
    """
    return start_states(model, np.array([start], dtype=float), parameters)[0]


def instances(model: Model, options: Sequence[Mapping[str, Any]],
              parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(X0, C)`` (k, nx), (k, 2) of the instances with ``start`` and ``end`` hand points [m]:
    each x0 at rest (:func:`start_states`; ``parameters`` as the task's ``parameters``
    option)."""
    return (start_states(model, np.array([o["start"] for o in options], dtype=float),
                         parameters),
            np.array([o["end"] for o in options], dtype=float).reshape(len(options), 2))


def instance(model: Model, options: Mapping[str, Any],
             parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, c)`` for the instance with ``start`` and ``end`` hand points [m] (one row of
    :func:`instances`)."""
    x0, c = instances(model, [options], parameters)
    return x0[0], c[0]


def sample_rows(rngs: Sequence[np.random.Generator], model: Model,
                fixed: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """:func:`sample` for each generator with its ``fixed`` options (drawn in the same order);
    the hand points of every row in one evaluation of the kinematics."""
    out: list[dict[str, Any]] = []
    drawn: list[tuple[int, str]] = []
    joints = []
    for i, (rng, keep) in enumerate(zip(rngs, fixed, strict=True)):
        row: dict[str, Any] = {}
        for key in ("start", "end"):
            if keep.get(key) is not None:
                row[key] = tuple(float(v) for v in keep[key])
                continue
            row[key] = None
            joints.append(np.radians([rng.uniform(*SHOULDER_RANGE_DEG),
                                      rng.uniform(*ELBOW_RANGE_DEG)]))
            drawn.append((i, key))
        out.append(row)
    if drawn:
        hands = _rows(hand_position(segments(model), _columns(np.array(joints))), len(joints))
        for (i, key), hand in zip(drawn, hands.tolist(), strict=True):
            out[i][key] = tuple(hand)
    return out


def sample(rng: np.random.Generator, model: Model, fixed: Mapping[str, Any]
           ) -> dict[str, Any]:
    """``start`` and ``end`` from ``fixed`` or drawn in joint space."""
    return sample_rows([rng], model, [fixed])[0]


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


