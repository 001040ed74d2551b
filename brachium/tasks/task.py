"""The :class:`Task`: the problem statement shared by trajectory optimisation and RL.

A task is a model, a duration, boundary conditions, cost terms and a *task instance* ``c``: the
few numbers that change from one episode or one sweep point to the next (a reach target, a
circle phase, a hand target). Everything that depends on the instance (the cost integrands, the
parameter schedule with its exoskeleton reference, the hand reference) takes ``c`` as an input,
so one compiled function serves every instance. The families (:mod:`brachium.tasks.reach`,
:mod:`~brachium.tasks.circle`, :mod:`~brachium.tasks.point_to_point`) build tasks; a task built by
a family remembers its :class:`TaskSpec` and pickles as that spec: the receiving process
(a pool or Dask worker) rebuilds the same task, and no CasADi object crosses the wire.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import BrachiumError, ParameterError, check_choice
from brachium.models.model import Model
from brachium.tasks import costs
from brachium.tasks.costs import CostTerm

EXO_JOINTS = ("shoulder", "elbow")


@dataclass(frozen=True)
class TaskSpec:
    """A family name and its keyword options (the model as its own spec): enough to rebuild
    the task anywhere (:meth:`build`)."""

    family: str
    options: tuple[tuple[str, Any], ...] = ()

    def build(self, model: Model | None = None) -> Task:
        """The task (a new, identical instance); ``model``: the model to build it on instead of
        rebuilding the one the spec names (it must be that model: its spec equals the spec's)."""
        family = importlib.import_module("brachium.tasks").FAMILIES[self.family]
        return family.build(**self.kwargs(model))

    def kwargs(self, model: Model | None = None) -> dict[str, Any]:
        """The options as keyword arguments of the family's builder (the model rebuilt, or
        ``model`` if its spec is the spec's model)."""
        out = dict(self.options)
        if model is not None and model.spec is not None and model.spec == out.get("model"):
            out["model"] = model
        elif out.get("model") is not None:
            out["model"] = out["model"].build()
        if out.get("parameters") is not None:  # stored as sorted (name, value) pairs
            out["parameters"] = dict(out["parameters"])
        return out

    def replace(self, **options: Any) -> TaskSpec:
        """The spec with some options replaced."""
        merged = dict(self.options)
        for key, value in options.items():
            if isinstance(value, Model):
                value = value.spec
            elif key == "parameters" and isinstance(value, Mapping):
                value = tuple(sorted(value.items()))
            merged[key] = value
        return TaskSpec(self.family, tuple(sorted(merged.items())))


def make_spec(family: str, model: Model | None, options: Mapping[str, Any]) -> TaskSpec | None:
    """The spec of a family call; None when the model cannot be rebuilt (no factory spec)."""
    if model is not None and model.spec is None:
        return None
    items = {**options, "model": None if model is None else model.spec}
    return TaskSpec(family, tuple(sorted(items.items())))


@dataclass(frozen=True)
class Target:
    """What a task must reach, read from the task instance.

    ``kind`` is ``state`` or ``output``; ``names`` the variables compared with
    ``c[instance_slice]`` at the final time; ``tolerance`` the success radius in their units
    (rad or m); ``speed_names`` the variables whose magnitude must stay below
    ``speed_tolerance`` for success (rad/s or m/s).
    """

    kind: str
    names: tuple[str, ...]
    instance_slice: tuple[int, int]
    tolerance: float
    speed_names: tuple[str, ...]
    speed_tolerance: float

    def values(self, c: np.ndarray) -> np.ndarray:
        """The target values in the instance ``c``."""
        lo, hi = self.instance_slice
        return np.asarray(c, dtype=float)[lo:hi]


@dataclass(frozen=True)
class Exoskeleton:
    """``τ = K (θ_ref(t) - θ(t - δ))`` on ``joint`` [N m/rad, s]; θ_ref is the task's joint
    reference."""

    joint: str
    gain: float
    delay: float = 0.0

    def __post_init__(self) -> None:
        check_choice("exo_joint", self.joint, EXO_JOINTS)
        if not np.isfinite(self.gain) or self.gain < 0:
            raise ParameterError(f"exo_gain must be finite and >= 0 N m/rad, got {self.gain}")
        if not np.isfinite(self.delay) or self.delay < 0:
            raise ParameterError(f"exo_delay must be finite and >= 0 s, got {self.delay}")


@dataclass(frozen=True, eq=False)
class Task:
    """An optimal-control problem on a model, for one task instance.

    Attributes:
        name: family name (``circle``, ``reach``, ``point-to-point``) or a user's name.
        model: the model.
        duration: final time T [s] (the initial guess of T when ``free_time``).
        terms: the cost terms; the objective is Σ weight × term.
        instance_names, instance: the task instance ``c`` (names and values).
        parameters: ``(t, c) -> p``, the model parameters over time (None: the model's
            defaults).
        initial_state: state values fixed at t = 0 (others free within bounds).
        final_state: state values fixed at t = T.
        periodic: states constrained to x(T) = x(0).
        hold: (duration [s], values): the named states are held at these values over the last
            ``duration`` seconds.
        x_lb, x_ub: state bounds (default: the model's).
        free_time: optimise T within ``time_bounds`` [s].
        reference: ``(t, c) -> (hand_x, hand_y)`` [m], the hand reference, or None.
        joint_reference: ``(t, c) -> θ_ref`` [rad] per joint of the model, the angles an
            exoskeleton pulls towards, or None.
        joint_path: ``(t, c) -> θ`` [rad], a nominal joint path (initial guesses), or None.
        target: what must be reached at T, or None.
        exoskeleton: the exoskeleton, or None.
        guess_activation: the activation level of initial guesses along ``joint_path``; None
            asks for static optimisation (rigid tendons) or 0.1 with tendons in equilibrium.
        spec: how to rebuild the task (None for a hand-made task, which then cannot be sent
            to another process).
        metadata: task options, for provenance.
    """

    name: str
    model: Model
    duration: float
    terms: tuple[CostTerm, ...]
    instance_names: tuple[str, ...] = ()
    instance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    parameters: ca.Function | None = None
    initial_state: Mapping[str, float] = field(default_factory=dict)
    final_state: Mapping[str, float] = field(default_factory=dict)
    periodic: tuple[str, ...] = ()
    hold: tuple[float, Mapping[str, float]] | None = None
    x_lb: np.ndarray | None = None
    x_ub: np.ndarray | None = None
    free_time: bool = False
    time_bounds: tuple[float, float] = (0.05, 5.0)
    reference: ca.Function | None = None
    joint_reference: ca.Function | None = None
    joint_path: ca.Function | None = None
    target: Target | None = None
    exoskeleton: Exoskeleton | None = None
    guess_activation: float | None = 0.1
    spec: TaskSpec | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __reduce__(self) -> tuple[Callable[[TaskSpec], Task], tuple[TaskSpec]]:
        if self.spec is None:
            raise BrachiumError(
                f"task {self.name!r} was not built by a task family and cannot be sent to "
                "another process; build it with brachium.tasks.circle/reach/point_to_point"
            )
        return _rebuild, (self.spec,)

    # ----------------------------------------------------------------- bounds and delay

    @property
    def lower(self) -> np.ndarray:
        """State lower bounds."""
        return self.model.x_lb if self.x_lb is None else self.x_lb

    @property
    def upper(self) -> np.ndarray:
        """State upper bounds."""
        return self.model.x_ub if self.x_ub is None else self.x_ub

    @property
    def exo_delay(self) -> float:
        """The exoskeleton's feedback delay δ [s] (0 without one)."""
        return 0.0 if self.exoskeleton is None else self.exoskeleton.delay

    # ----------------------------------------------------------------- instance-bound views

    def parameter_function(self, c: np.ndarray | None = None) -> ca.Function:
        """``t -> p`` for instance ``c`` (default: the task's own)."""
        t = ca.SX.sym("t")
        if self.parameters is None:
            return ca.Function("parameters", [t], [ca.DM(self.model.p_default) + 0 * t])
        return ca.Function("parameters", [t], [self.parameters(t, self._c(c))])

    def parameter_values(self, t: np.ndarray, c: np.ndarray | None = None) -> np.ndarray:
        """Parameters (len(t), np) at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        if self.parameters is None:
            return np.tile(self.model.p_default, (len(t), 1))
        c = self._c(c)
        return np.asarray(self.parameters.map(len(t))(t[None, :], np.tile(c, (len(t), 1)).T)).T

    def reference_values(self, t: np.ndarray, c: np.ndarray | None = None) -> np.ndarray | None:
        """The hand reference (len(t), 2) [m] at ``t`` [s], or None."""
        if self.reference is None:
            return None
        t = np.asarray(t, dtype=float)
        c = self._c(c)
        return np.asarray(self.reference.map(len(t))(t[None, :], np.tile(c, (len(t), 1)).T)).T

    def bound(self, fn: ca.Function, c: np.ndarray | None = None) -> ca.Function:
        """A cost integrand ``(t, x, u, p, c)`` or terminal ``(x, p, c)`` with ``c`` fixed."""
        c = ca.DM(self._c(c))
        symbols = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in() - 1)]
        return ca.Function(fn.name(), symbols, [fn(*symbols, c)])

    def _c(self, c: np.ndarray | None) -> np.ndarray:
        c = self.instance if c is None else np.asarray(c, dtype=float).reshape(-1)
        if c.size != len(self.instance_names):
            raise ParameterError(
                f"the instance of task {self.name!r} has {len(self.instance_names)} entries "
                f"({', '.join(self.instance_names)}), got {c.size}"
            )
        return c


def _rebuild(spec: TaskSpec) -> Task:
    return spec.build()


def parameter_schedule(model: Model, parameters: Mapping[str, float] | None,
                       exoskeleton: Exoskeleton | None, joint_reference: ca.Function | None,
                       n_instance: int) -> ca.Function | None:
    """``(t, c) -> p``: the model's defaults with ``parameters`` replaced and, with an
    exoskeleton, its gain and its reference ``joint_reference(t, c)`` for its joint."""
    if exoskeleton is None and not parameters:
        return None
    base = model.parameter_vector(parameters)
    if not np.all(np.isfinite(base)):
        raise ParameterError(f"parameters must be finite, got {dict(parameters or {})}")
    t = ca.SX.sym("t")
    c = ca.SX.sym("c", n_instance)
    p = ca.SX(ca.DM(base)) + 0 * t
    if exoskeleton is not None:
        joint = exoskeleton.joint
        if f"exo_gain_{joint}" not in model.parameters or joint not in model.joints:
            raise ParameterError(f"model {model.name!r} has no exoskeleton on the {joint}; "
                                 f"its joints: {', '.join(model.joints) or 'none'}")
        if joint_reference is None:
            raise ParameterError("this task defines no joint reference for an exoskeleton")
        p[model.parameter_index(f"exo_gain_{joint}")] = exoskeleton.gain
        p[model.parameter_index(f"exo_ref_{joint}")] = joint_reference(t, c)[
            model.joints.index(joint)]
    return ca.Function("parameters", [t, c], [p], ["t", "c"], ["p"])


def effort_terms(model: Model, n_instance: int, effort_weight: float, effort_kind: str,
                 smoothness_weight: float, metabolic_weight: float, jerk_weight: float = 0.0,
                 jerk_outputs: tuple[str, ...] | None = None,
                 metabolic_output: str = "metabolic_power",
                 final_rest_weight: float = 0.0,
                 acceleration_weight: float = 0.0) -> list[CostTerm]:
    """The terms every family shares: effort, then smoothness, metabolic energy (the model
    output ``metabolic_output``), jerk and squared acceleration (of the joint angles or of
    ``jerk_outputs``) and the final joint accelerations (:func:`costs.final_acceleration`)
    where their weights are > 0."""
    terms = [costs.effort(model, effort_weight, effort_kind, n_instance)]
    if smoothness_weight > 0:
        terms.append(costs.smoothness(smoothness_weight))
    if metabolic_weight > 0:
        terms.append(costs.metabolic(model, metabolic_weight, metabolic_output,
                                     n_instance=n_instance))
    if jerk_weight > 0:
        terms.append(costs.jerk(model, jerk_weight, n_instance, jerk_outputs))
    if acceleration_weight > 0:
        terms.append(costs.jerk(model, acceleration_weight, n_instance, jerk_outputs, order=2))
    if final_rest_weight > 0:
        terms.append(costs.final_acceleration(model, final_rest_weight, n_instance))
    return terms


def exoskeleton_metadata(exo: Exoskeleton | None) -> dict[str, Any]:
    """The exoskeleton's entries of a task's metadata."""
    if exo is None:
        return {}
    return {"exo_joint": exo.joint, "exo_gain": exo.gain, "exo_delay_s": exo.delay}


def with_exoskeleton(task: Task, joint: str, gain: float, delay: float = 0.0) -> Task:
    """The task rebuilt with an exoskeleton ``τ = K (θ_ref(t) - θ(t - δ))`` on ``joint``
    (gain [N m/rad] >= 0, delay [s] >= 0); θ_ref is the task's joint reference (the inverse
    kinematics of the circle, or the reach target)."""
    Exoskeleton(joint, gain, delay)  # validate before rebuilding
    if task.spec is None:
        raise ParameterError(f"task {task.name!r} was not built by a task family; pass the "
                             "exoskeleton to the family's builder instead")
    return task.spec.replace(exo_joint=joint, exo_gain=gain, exo_delay=delay).build()


def replace_instance(task: Task, **options: Any) -> Task:
    """The task rebuilt with some of its family's options replaced (a new instance), on the
    same model unless ``options`` replace it."""
    if task.spec is None:
        raise ParameterError(f"task {task.name!r} was not built by a task family")
    return task.spec.replace(**options).build(None if "model" in options else task.model)


__all__ = ["Exoskeleton", "Target", "Task", "TaskSpec", "make_spec", "parameter_schedule",
           "replace_instance", "with_exoskeleton"]
