"""Tasks: the problem statement shared by trajectory optimisation and reinforcement learning.

A :class:`Task` is a model, a duration, boundary conditions, a parameter schedule and cost terms.
The transcriptions (``brachium.ocp.transcriptions``) turn it into an NLP; the RL environments turn
the same cost terms into rewards.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice, check_positive, check_range
from brachium.models.arm import PRESETS as PRESETS_BY_NAME
from brachium.models.arm import arm as arm_model
from brachium.models.elbow import elbow as elbow_model
from brachium.models.model import Model
from brachium.models.musculature import equilibrate_tendons
from brachium.ocp import costs
from brachium.ocp.static import static_activations
from brachium.trajectory import Trajectory

Guess = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class Task:
    """An optimal-control problem on a model.

    Attributes:
        name: task name (``circle``, ``reach``, ``point-to-point``).
        model: the model.
        duration: final time T [s] (the initial guess of T when ``free_time``).
        terms: the cost terms; the objective is Σ weight × term.
        initial_state: state values fixed at t = 0 (others free within bounds).
        final_state: state values fixed at t = T.
        periodic: states constrained to x(T) = x(0).
        hold: (duration [s], values): the named states are held at these values over the last
            ``duration`` seconds.
        x_lb, x_ub: state bounds (default: the model's).
        parameters: ``t -> p``, a CasADi Function giving the model parameters over time.
        free_time: optimise T within ``time_bounds`` [s].
        guess: ``t -> (X (len(t), nx), U (len(t), nu))``, the default initial guess.
        reference: ``t -> (len(t), 2)`` hand reference [m] for metrics and figures, or None.
        exo_delay: exoskeleton delay δ [s]; θ(t - δ) is taken from the grid.
        joint_reference: ``t -> θ_ref`` (SX), the joint angles an exoskeleton pulls towards.
        metadata: task options, for provenance.
    """

    name: str
    model: Model
    duration: float
    terms: tuple[costs.CostTerm, ...]
    parameters: ca.Function
    guess: Guess
    initial_state: Mapping[str, float] = field(default_factory=dict)
    final_state: Mapping[str, float] = field(default_factory=dict)
    periodic: tuple[str, ...] = ()
    hold: tuple[float, Mapping[str, float]] | None = None
    x_lb: np.ndarray | None = None
    x_ub: np.ndarray | None = None
    free_time: bool = False
    time_bounds: tuple[float, float] = (0.05, 5.0)
    reference: Callable[[np.ndarray], np.ndarray] | None = None
    exo_delay: float = 0.0
    joint_reference: Callable[[ca.SX], ca.SX] | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    @property
    def lower(self) -> np.ndarray:
        """State lower bounds."""
        return self.model.x_lb if self.x_lb is None else self.x_lb

    @property
    def upper(self) -> np.ndarray:
        """State upper bounds."""
        return self.model.x_ub if self.x_ub is None else self.x_ub

    def parameter_values(self, t: np.ndarray) -> np.ndarray:
        """Parameters (len(t), np) at times t [s]."""
        return np.asarray(self.parameters.map(len(t))(np.asarray(t)[None, :])).T

    def metrics(self, traj: Trajectory) -> dict[str, float]:
        """Task-specific figures of merit of a trajectory."""
        out: dict[str, float] = {}
        if self.reference is not None and "hand_x" in traj:
            ref = self.reference(traj.t)
            err = np.hypot(traj["hand_x"] - ref[:, 0], traj["hand_y"] - ref[:, 1])
            out["rms_tracking_error_m"] = float(np.sqrt(np.mean(err**2)))
            out["max_tracking_error_m"] = float(np.max(err))
        end = self.metadata.get("end_m")
        if end is not None and "hand_x" in traj:
            out["final_hand_error_m"] = float(np.hypot(traj["hand_x"][-1] - end[0],
                                                       traj["hand_y"][-1] - end[1]))
        target = self.metadata.get("target_rad")
        if target is not None:
            out["final_angle_error_deg"] = math.degrees(abs(traj["theta_elbow"][-1] - target))
        return out


def constant_parameters(model: Model, values: Mapping[str, float] | None = None) -> ca.Function:
    """A parameter schedule that is constant in time."""
    t = ca.SX.sym("t")
    p = ca.DM(model.parameter_vector(values))
    return ca.Function("parameters", [t], [p + 0 * t])


def with_exoskeleton(task: Task, joint: str, gain: float, delay: float = 0.0) -> Task:
    """The task with an exoskeleton ``τ = K (θ_ref(t) - θ(t - δ))`` on ``joint``.

    θ_ref is the task's own reference: the inverse kinematics of the circle, or the reach
    target. ``gain`` [N m/rad] >= 0, ``delay`` [s] >= 0.
    """
    check_choice("exoskeleton joint", joint, ("shoulder", "elbow"))
    if gain < 0:
        raise ParameterError(f"exo gain must be >= 0 N m/rad, got {gain}")
    if delay < 0:
        raise ParameterError(f"exo delay must be >= 0 s, got {delay}")
    model = task.model
    if f"exo_gain_{joint}" not in model.parameters:
        raise ParameterError(f"model {model.name!r} has no exoskeleton on the {joint}")
    reference = task.joint_reference
    if reference is None:
        raise ParameterError(f"task {task.name!r} defines no joint reference for an exoskeleton")
    t = ca.SX.sym("t")
    p = task.parameters(t)
    p[model.parameter_index(f"exo_gain_{joint}")] = gain
    p[model.parameter_index(f"exo_ref_{joint}")] = reference(t)[0 if joint == "shoulder" else
                                                                 -1]
    meta = {**task.metadata, "exo_joint": joint, "exo_gain": gain, "exo_delay_s": delay}
    return replace(task, parameters=ca.Function("parameters", [t], [p]), exo_delay=delay,
                   metadata=meta)


# ---------------------------------------------------------------------------------------------
# geometry of the two-link arm


def inverse_kinematics(hand: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Joint angles (N, 2) [rad] that put the hand at ``hand`` (N, 2) [m], elbow flexed (θ2 >= 0).

    Raises ParameterError naming the first unreachable point.
    """
    hand = np.atleast_2d(hand)
    d2 = np.sum(hand**2, axis=1)
    c2 = (d2 - l1**2 - l2**2) / (2 * l1 * l2)
    bad = np.nonzero(np.abs(c2) > 1)[0]
    if len(bad):
        x, y = hand[bad[0]]
        raise ParameterError(
            f"hand position ({x:.3f}, {y:.3f}) m is {math.sqrt(d2[bad[0]]):.3f} m from the "
            f"shoulder; the arm reaches from {abs(l1 - l2):.3f} to {l1 + l2:.3f} m"
        )
    th2 = np.arccos(c2)
    th1 = np.arctan2(hand[:, 0], -hand[:, 1]) - np.arctan2(l2 * np.sin(th2), l1 + l2 * np.cos(th2))
    return np.column_stack([th1, th2])


def _check_joint_range(model: Model, q: np.ndarray, what: str) -> None:
    for j, name in enumerate(("theta_shoulder", "theta_elbow")):
        i = model.state_index(name)
        lo, hi = model.x_lb[i], model.x_ub[i]
        if np.any(q[:, j] < lo) or np.any(q[:, j] > hi):
            raise ParameterError(
                f"{what} needs {name} in [{math.degrees(q[:, j].min()):.1f}, "
                f"{math.degrees(q[:, j].max()):.1f}] deg, outside the joint range "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
            )


def _arm_guess(model: Model, q_of_t: Callable[[np.ndarray], np.ndarray], level: float,
               parameters: ca.Function) -> Guess:
    """Kinematics from ``q_of_t`` (velocities and accelerations by differences) and the
    static-optimisation activations that produce them (:func:`static_activations`); a
    compliant-tendon model gets activations at ``level`` and tendons in equilibrium."""

    def guess(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = q_of_t(t)
        qd = np.gradient(q, t, axis=0) if len(t) > 2 else np.zeros_like(q)
        qdd = np.gradient(qd, t, axis=0) if len(t) > 2 else np.zeros_like(q)
        x = np.tile(model.x0, (len(t), 1))
        for j, joint in enumerate(("shoulder", "elbow")):
            x[:, model.state_index(f"theta_{joint}")] = q[:, j]
            x[:, model.state_index(f"omega_{joint}")] = qd[:, j]
        a_states = [i for i, name in enumerate(model.states) if name.startswith("a_")]
        if any(name.startswith("fT_") for name in model.states):
            x[:, a_states] = level
            x = np.array([equilibrate_tendons(model, row) for row in x])
            return x, np.full((len(t), model.nu), level)
        p = np.asarray(parameters(0.0)).ravel()
        a = static_activations(model, x, qdd, p)
        if a_states:
            x[:, a_states] = a
        return x, a  # the controls: excitations equal to the steady activations

    return guess


def default_arm(preset: str = "table2") -> Model:
    """The arm used by the optimiser: seed 1's own (ko2018) curves, rigid tendon, activation
    dynamics on (excitations are the controls), Table II or Lan 2008 segments.

    The De Groote curves are smoother, but with Table II's muscles and the Pigeon lengths the
    biceps works at 0.54 l_opt when the elbow passes 90°, where De Groote's force–length curve
    gives a third of ko2018's force: the arm then cannot flex the elbow far enough to follow
    the default circle (9.8 mm RMS error at full biceps excitation, against 0.13 mm with
    ko2018)."""
    return arm_model(curves="ko2018", activation_dynamics=True, preset=preset)


def circle(
    model: Model | None = None,
    *,
    preset: str = "table2",
    centre: tuple[float, float] | None = None,
    radius: float = 0.075,
    period: float | None = None,
    revolutions: float = 1.0,
    periodic: bool = True,
    tracking_weight: float = 1e4,
    effort_weight: float = 1.0,
    effort_kind: str = "excitation2",
    smoothness_weight: float = 1e-4,
    parameters: Mapping[str, float] | None = None,
) -> Task:
    """The hand tracks a circle counter-clockwise.

    Defaults: Table II arm, centre (0.30, -0.30) m from the shoulder, radius 0.075 m, one
    revolution in 1 s; ``preset="lan2008"``: the released code's arm, centre (0.5, -0.5) m,
    0.5 s. The circle starts at its lowest point. ``periodic`` asks for a steady cycle
    (x(T) = x(0)); otherwise the arm starts at rest on the circle.
    """
    model = model or default_arm(preset)
    seg = PRESETS_BY_NAME[model.options.get("preset", preset)]
    centre = centre or ((0.5, -0.5) if preset == "lan2008" else (0.30, -0.30))
    period = period or (0.5 if preset == "lan2008" else 1.0)
    check_positive("radius", radius, "m")
    check_positive("period", period, "s")
    check_positive("revolutions", revolutions)
    duration = period * revolutions
    cx, cy = centre

    def ref_np(t: np.ndarray) -> np.ndarray:
        phi = -math.pi / 2 + 2 * math.pi * np.asarray(t) / period
        return np.column_stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)])

    def ref_sx(t: ca.SX) -> ca.SX:
        phi = -math.pi / 2 + 2 * math.pi * t / period
        return ca.vertcat(cx + radius * ca.cos(phi), cy + radius * ca.sin(phi))

    def joint_reference(t: ca.SX) -> ca.SX:
        hand = ref_sx(t)
        c2 = (ca.sumsqr(hand) - seg.l1**2 - seg.l2**2) / (2 * seg.l1 * seg.l2)
        th2 = ca.acos(c2)
        th1 = ca.atan2(hand[0], -hand[1]) - ca.atan2(seg.l2 * ca.sin(th2),
                                                     seg.l1 + seg.l2 * ca.cos(th2))
        return ca.vertcat(th1, th2)

    probe = np.linspace(0, period, 721)
    q_probe = inverse_kinematics(ref_np(probe), seg.l1, seg.l2)
    _check_joint_range(model, q_probe, f"the circle of radius {radius} m about {centre} m")

    terms = [costs.hand_tracking(model, ref_sx, tracking_weight),
             costs.effort(model, effort_weight, effort_kind)]
    if smoothness_weight > 0:
        terms.append(costs.smoothness(smoothness_weight))
    initial: dict[str, float] = {}
    if not periodic:
        q0 = q_probe[0]
        initial = {"theta_shoulder": q0[0], "theta_elbow": q0[1], "omega_shoulder": 0.0,
                   "omega_elbow": 0.0}
    params = constant_parameters(model, parameters)
    return Task(
        name="circle", model=model, duration=duration, terms=tuple(terms),
        parameters=params,
        guess=_arm_guess(model, lambda t: inverse_kinematics(ref_np(t), seg.l1, seg.l2), 0.1,
                         params),
        initial_state=initial,
        periodic=tuple(model.states) if periodic else (),
        reference=ref_np,
        metadata={"task": "circle", "centre_m": list(centre), "radius_m": radius,
                  "period_s": period, "revolutions": revolutions, "periodic": periodic,
                  "preset": preset, "tracking_weight": tracking_weight,
                  "effort_weight": effort_weight, "effort_kind": effort_kind},
        joint_reference=joint_reference,
    )


def reach(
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
    parameters: Mapping[str, float] | None = None,
) -> Task:
    """The elbow moves from ``initial_deg`` to ``target_deg`` and stops there (seed 2's task).

    From rest with the muscles relaxed; at T the angle equals the target with zero velocity, and
    with ``hold`` > 0 it stays there for the last ``hold`` seconds. ``minimum_time`` makes T free
    and minimises T + effort_weight × effort. The small default smoothness term (∫|du/dt|²,
    weight 1e-4) suppresses the excitation chattering between collocation points that a pure
    effort cost allows; it changes the effort by < 10 % and makes schemes agree.
    """
    model = model or elbow_model(curves="degroote2016", activation_dynamics=True)
    i = model.state_index("theta_elbow")
    lo, hi = math.degrees(model.x_lb[i]), math.degrees(model.x_ub[i])
    check_range("initial_deg", initial_deg, lo, hi, "deg")
    check_range("target_deg", target_deg, lo, hi, "deg")
    check_positive("duration", duration, "s")
    if not 0 <= hold < duration:
        raise ParameterError(f"hold must lie in [0, duration={duration}) s, got {hold} s")
    th0, th1 = math.radians(initial_deg), math.radians(target_deg)
    start = model.state(**{n: 0.0 for n in model.states if n != "theta_elbow"},
                        theta_elbow=th0)
    start = equilibrate_tendons(model, start)  # a compliant tendon starts in equilibrium
    initial = dict(zip(model.states, start.tolist(), strict=True))
    final = {"theta_elbow": th1, "omega_elbow": 0.0}
    terms = [costs.effort(model, effort_weight, effort_kind)]
    if smoothness_weight > 0:
        terms.append(costs.smoothness(smoothness_weight))

    def guess(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(t) / max(duration - hold, 1e-9), 0, 1)
        blend = 3 * s**2 - 2 * s**3
        x = np.tile(model.state(**initial), (len(t), 1))
        x[:, i] = th0 + (th1 - th0) * blend
        x[:, model.state_index("omega_elbow")] = np.gradient(x[:, i], t) if len(t) > 1 else 0
        for k, name in enumerate(model.states):
            if name.startswith("a_"):
                x[:, k] = 0.1
        return x, np.full((len(t), model.nu), 0.1)

    return Task(
        name="reach", model=model, duration=duration, terms=tuple(terms),
        parameters=constant_parameters(model, parameters), guess=guess,
        initial_state=initial, final_state=final,
        hold=(hold, final) if hold > 0 else None, free_time=minimum_time,
        metadata={"task": "reach", "initial_deg": initial_deg, "target_deg": target_deg,
                  "target_rad": th1, "duration_s": duration, "hold_s": hold,
                  "minimum_time": minimum_time, "effort_weight": effort_weight,
                  "effort_kind": effort_kind},
        joint_reference=lambda t: ca.vertcat(th1 + 0 * t),
    )


def point_to_point(
    model: Model | None = None,
    *,
    start: tuple[float, float] = (0.25, -0.35),
    end: tuple[float, float] = (0.35, -0.20),
    duration: float = 0.6,
    effort_weight: float = 1.0,
    effort_kind: str = "excitation2",
    parameters: Mapping[str, float] | None = None,
) -> Task:
    """The hand moves from ``start`` to ``end`` [m], at rest at both ends (two-link arm)."""
    model = model or default_arm()
    seg = PRESETS_BY_NAME[model.options.get("preset", "table2")]
    check_positive("duration", duration, "s")
    q = inverse_kinematics(np.array([start, end]), seg.l1, seg.l2)
    _check_joint_range(model, q, "the point-to-point movement")
    initial = {"theta_shoulder": q[0, 0], "theta_elbow": q[0, 1], "omega_shoulder": 0.0,
               "omega_elbow": 0.0}
    final = {"theta_shoulder": q[1, 0], "theta_elbow": q[1, 1], "omega_shoulder": 0.0,
             "omega_elbow": 0.0}

    params = constant_parameters(model, parameters)

    def q_of_t(t: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(t) / duration, 0, 1)[:, None]
        return q[0] + (q[1] - q[0]) * (10 * s**3 - 15 * s**4 + 6 * s**5)

    return Task(
        name="point-to-point", model=model, duration=duration,
        terms=(costs.effort(model, effort_weight, effort_kind),),
        parameters=params, guess=_arm_guess(model, q_of_t, 0.1, params),
        initial_state=initial, final_state=final,
        metadata={"task": "point-to-point", "start_m": list(start), "end_m": list(end),
                  "duration_s": duration},
    )


TASKS = {"circle": circle, "reach": reach, "point-to-point": point_to_point}
