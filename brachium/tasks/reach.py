"""Reach: the elbow moves from one angle to a target and stops there (seed 2's task).

Instance ``c = (target_angle,)`` [rad]. The distribution of instances (RL episodes, compare):
initial angle and target uniform over the joint range less :data:`MARGIN_DEG` at each end.
Success (seed 2): within ±5° of the target with |ω| < 1.57 rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_positive, check_range
from brachium.models.elbow import elbow as elbow_model
from brachium.models.equilibrium import PostureNotHeldError, hold_postures
from brachium.models.model import Model
from brachium.tasks.task import (
    Exoskeleton,
    Target,
    Task,
    effort_terms,
    exoskeleton_metadata,
    make_spec,
    parameter_schedule,
)

NAME = "reach"
INSTANCE = ("target_angle",)
#: margin [deg] kept from each end of the joint range when drawing angles
MARGIN_DEG = 5.0
#: success band (seed 2): ±5° and |ω| < 1.57 rad/s
TOLERANCE_DEG = 5.0
SPEED_TOLERANCE = 1.57
#: default weight of the squared joint jerk ∫ (d³θ/dt³)² [rad²/s⁵] (docs/validation.md,
#: "Movement shape": the smallest decade with which the optimal reaches stop swinging)
JERK_WEIGHT = 1e-6
#: default weight of the final acceleration θ''(T)² [rad²/s⁴]: the reach ends at rest
FINAL_REST_WEIGHT = 1.0


def default_model(passive: str = "physiological") -> Model:
    """Seed 2's elbow with De Groote's curves, activation dynamics (excitations) and
    physiological passive dynamics (Wiegner & Watts' passive stiffness and neutral angle, joint
    viscosity: :mod:`brachium.models.passive`); ``passive="seed"`` gives the model of the
    earlier releases (the muscles' passive fibre force, no joint viscosity)."""
    return elbow_model(curves="degroote2016", activation_dynamics=True, passive=passive)


def joint_range_deg(model: Model) -> tuple[float, float]:
    """The elbow's range [deg]."""
    i = model.state_index("theta_elbow")
    return math.degrees(model.x_lb[i]), math.degrees(model.x_ub[i])


def rest_parameters(model: Model, parameters: Mapping[str, float] | None = None
                    ) -> np.ndarray:
    """The parameters a start at rest is held with: the model's defaults with ``parameters``
    replaced (a task's ``parameters`` option) and every exoskeleton gain zero (the
    exoskeleton engages at t = 0; the muscles hold the start alone)."""
    p = model.parameter_vector(parameters)
    for i, name in enumerate(model.parameters):
        if name.startswith("exo_gain_"):
            p[i] = 0.0
    return p


def start_states(model: Model, initial_deg: Sequence[float],
                 parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """The states (k, nx) at rest at each angle of ``initial_deg`` [deg]: zero velocity, the
    activations (and tendon forces) of the static optimisation that hold the angle
    (:func:`brachium.models.equilibrium.hold_postures`, all rows together), with the
    parameters of :func:`rest_parameters`.

    Raises:
        PostureNotHeldError: the muscles cannot hold an angle (the message names the first).
    """
    x = np.zeros((len(initial_deg), model.nx))
    x[:, model.state_index("theta_elbow")] = [math.radians(v) for v in initial_deg]
    try:
        return hold_postures(model, x, rest_parameters(model, parameters), controls=False)[0]
    except PostureNotHeldError as err:
        raise PostureNotHeldError(f"reach from rest at initial_deg = {initial_deg[err.row]:g}° "
                                  f"is refused: {err}") from None


def start_state(model: Model, initial_deg: float,
                parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """The state at rest at ``initial_deg`` [deg] (:func:`start_states` of one angle).

    Raises:
        PostureNotHeldError: the muscles cannot hold ``initial_deg`` (the message names it).
    """
    return start_states(model, [initial_deg], parameters)[0]


def instances(model: Model, options: Sequence[Mapping[str, float]],
              parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(X0, C)`` (k, nx), (k, 1) of the instances with ``initial_deg`` and ``target_deg``:
    each x0 at rest (:func:`start_states`; ``parameters`` as the task's ``parameters``
    option)."""
    return (start_states(model, [o["initial_deg"] for o in options], parameters),
            np.array([[math.radians(o["target_deg"])] for o in options]).reshape(-1, 1))


def instance(model: Model, options: Mapping[str, float],
             parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, c)`` of the instance with ``initial_deg`` and ``target_deg`` (one row of
    :func:`instances`)."""
    x0, c = instances(model, [options], parameters)
    return x0[0], c[0]


def sample_rows(rngs: Sequence[np.random.Generator], model: Model,
                fixed: Sequence[Mapping[str, float]]) -> list[dict[str, float]]:
    """:func:`sample` for each generator with its ``fixed`` options (the joint range read
    once)."""
    lo, hi = joint_range_deg(model)
    lo, hi = lo + MARGIN_DEG, hi - MARGIN_DEG
    out = []
    for rng, keep in zip(rngs, fixed, strict=True):
        if keep.get("initial_deg") is None and keep.get("target_deg") is None:
            # both drawn: one call of two draws, the same floats as two calls in turn
            initial, target = rng.uniform(lo, hi, 2).tolist()
            out.append({"initial_deg": initial, "target_deg": target})
            continue
        row = {}
        for key in ("initial_deg", "target_deg"):
            row[key] = float(keep[key]) if keep.get(key) is not None else \
                float(rng.uniform(lo, hi))
        out.append(row)
    return out


def sample(rng: np.random.Generator, model: Model, fixed: Mapping[str, float]
           ) -> dict[str, float]:
    """Instance options: those in ``fixed``, the others uniform over the range."""
    return sample_rows([rng], model, [fixed])[0]


def build(
    model: Model | None = None,
    *,
    initial_deg: float = 45.0,
    target_deg: float = 110.0,
    duration: float = 0.5,
    hold: float = 0.0,
    minimum_time: bool = False,
    effort_weight: float = 1.0,
    effort_kind: str = "excitation2",
    smoothness_weight: float = 1e-4,
    metabolic_weight: float = 0.0,
    metabolic_output: str = "metabolic_power",
    jerk_weight: float = JERK_WEIGHT,
    final_rest_weight: float = FINAL_REST_WEIGHT,
    parameters: Mapping[str, float] | None = None,
    exo_joint: str | None = None,
    exo_gain: float = 0.0,
    exo_delay: float = 0.0,
) -> Task:
    """The elbow moves from ``initial_deg`` to ``target_deg`` and stops there.

    From rest: zero velocity and the muscle activations that hold ``initial_deg``
    (:func:`start_state`; an angle the muscles cannot hold is refused); at T the angle equals
    the target with zero velocity, and with ``hold`` > 0 it stays there for the last ``hold``
    seconds. ``minimum_time`` makes T free
    and minimises T + effort_weight × effort. The small default smoothness term (∫|du/dt|²,
    weight 1e-4) suppresses the excitation chattering between collocation points that a pure
    effort cost allows; it changes the effort by < 10 % and makes schemes agree. The jerk
    term (``jerk_weight`` × ∫ (d³θ/dt³)² dt, Flash & Hogan 1985) and the final-rest term
    (``final_rest_weight`` × θ''(T)²) make the optimum a reach rather than a swing on the
    passive spring (docs/validation.md, "Movement shape"); set both to 0 for the earlier
    cost. An exoskeleton
    (``exo_joint="elbow"``) pulls towards the target.
    """
    options: dict[str, Any] = dict(
        initial_deg=initial_deg, target_deg=target_deg, duration=duration, hold=hold,
        minimum_time=minimum_time, effort_weight=effort_weight, effort_kind=effort_kind,
        smoothness_weight=smoothness_weight, metabolic_weight=metabolic_weight,
        metabolic_output=metabolic_output, jerk_weight=jerk_weight,
        final_rest_weight=final_rest_weight,
        parameters=None if parameters is None else tuple(sorted(parameters.items())),
        exo_joint=exo_joint, exo_gain=exo_gain, exo_delay=exo_delay)
    spec = make_spec(NAME, model, options)
    model = model or default_model()
    lo, hi = joint_range_deg(model)
    check_range("initial_deg", initial_deg, lo, hi, "deg")
    check_range("target_deg", target_deg, lo, hi, "deg")
    check_positive("duration", duration, "s")
    if not 0 <= hold < duration:
        raise ParameterError(f"hold must lie in [0, duration={duration}) s, got {hold} s")
    th0, th1 = math.radians(initial_deg), math.radians(target_deg)
    start = start_state(model, initial_deg, parameters)
    initial = dict(zip(model.states, start.tolist(), strict=True))
    final = {"theta_elbow": th1, "omega_elbow": 0.0}
    n = len(INSTANCE)
    terms = effort_terms(model, n, effort_weight, effort_kind, smoothness_weight,
                         metabolic_weight, jerk_weight, None, metabolic_output,
                         final_rest_weight)
    t, c = ca.SX.sym("t"), ca.SX.sym("c", n)
    joint_reference = ca.Function("joint_reference", [t, c], [c[0] + 0 * t], ["t", "c"], ["q"])
    s = ca.fmin(ca.fmax(t / max(duration - hold, 1e-9), 0), 1)
    path = ca.Function("joint_path", [t, c], [th0 + (c[0] - th0) * (3 * s**2 - 2 * s**3)],
                       ["t", "c"], ["q"])
    exo = None if exo_joint is None else Exoskeleton(exo_joint, exo_gain, exo_delay)
    return Task(
        name=NAME, model=model, duration=duration, terms=tuple(terms),
        instance_names=INSTANCE, instance=np.array([th1]),
        parameters=parameter_schedule(model, parameters, exo, joint_reference, n),
        initial_state=initial, final_state=final,
        hold=(hold, final) if hold > 0 else None, free_time=minimum_time,
        joint_reference=joint_reference, joint_path=path,
        target=Target("state", ("theta_elbow",), (0, 1), math.radians(TOLERANCE_DEG),
                      ("omega_elbow",), SPEED_TOLERANCE),
        exoskeleton=exo, spec=spec,
        metadata={"task": NAME, "initial_deg": initial_deg, "target_deg": target_deg,
                  "target_rad": th1, "duration_s": duration, "hold_s": hold,
                  "minimum_time": minimum_time, "effort_weight": effort_weight,
                  "effort_kind": effort_kind, "jerk_weight": jerk_weight,
                  "final_rest_weight": final_rest_weight,
                  **exoskeleton_metadata(exo)},
    )
