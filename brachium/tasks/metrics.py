"""The one scoring path: every figure of merit of a Trajectory as a solution of a task instance.

OCP solutions, RL rollouts, simulations and any future controller are scored here, by
:func:`trajectory_metrics`, and by nothing else: ``brachium evaluate``, ``brachium compare``,
sweeps and the OCP's summary all call it, so two Trajectories of one instance are compared on
equal terms whatever produced them.

Every figure is computed from the Trajectory's samples with the trapezoidal rule, the same for
every source (:data:`DEFINITIONS` gives each key's meaning and unit). The task's objective is
re-evaluated with :meth:`brachium.tasks.costs.CostTerm.evaluate`; it differs from the
optimiser's reported objective (its own quadrature, e.g. Simpson) by the quadrature error only.

One exception, the objective's running terms of a rollout whose controls are **held** over
each sample interval (a feedback policy's, recorded with ``metadata[HOLD_SUBSTEPS]``, the RK4
substeps per interval it was simulated with): they are integrated along the model from each
recorded state with the held control, by the same RK4 stages as the simulation
(:func:`held_integrals`). A held excitation jumps at every interval, and terms that depend on
the excitation through the activation rate (the reach's jerk) peak at the jump and decay within
the interval, which the trapezoid over the samples overstates (about 2.4× for the jerk of a
policy on 0.2 s reaches). The other figures (effort among them) stay trapezoidal: for held
excitations the trapezoidal effort differs from the exact integral by at most half the sum of
the squared jumps times the interval.

Target tasks have one notion of success, the optimiser's final-state one: **held at the end**
(``success``): inside the target band (within ``target.tolerance`` and slower than
``target.speed_tolerance``) at the final sample, and at every sample of the task's hold window
if it has one. ``reached`` sits beside it: the band was held for :data:`DWELL_S` seconds without
a break at some time (the environments' dwell). A tracking task (a reference, no target)
succeeds when its RMS tracking error is at most :data:`TRACKING_TOLERANCE_M` and the trajectory
is complete.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from brachium.errors import ParameterError
from brachium.models.delay import fill_history
from brachium.tasks.task import Task, replace_instance
from brachium.trajectory import Trajectory

#: how long [s] a target band must be held without a break to count as ``reached`` (the
#: environments' dwell: 10 control steps of their default 10 ms)
DWELL_S = 0.1
#: the metadata key of a rollout whose controls are held over each sample interval: the RK4
#: substeps per interval it was simulated with (:func:`held_integrals`)
HOLD_SUBSTEPS = "hold_substeps"
#: the RMS hand tracking error [m] below which a tracking task succeeds
TRACKING_TOLERANCE_M = 0.01

#: what each metric means (units in brackets); keys with a joint or term name are families
DEFINITIONS: dict[str, str] = {
    "objective": "the task's objective J = Σ weight × term, every term evaluated on the "
                 "samples (trapezoidal rule) with the task's parameters and instance [-]",
    "cost_<term>": "the unweighted value of one cost term of the task",
    "rms_tracking_error_m": "RMS distance of the hand from the task's reference [m]",
    "max_tracking_error_m": "largest distance of the hand from the task's reference [m]",
    "final_angle_error_deg": "joint-angle distance from the target at the final time [deg]",
    "final_hand_error_m": "hand distance from the target at the final time [m]",
    "time_to_target_s": "first time within the target's tolerance [s] (NaN: never)",
    "reached": "1 if the target band (within tolerance, slower than the speed tolerance) was "
               "held for DWELL_S = 0.1 s without a break at some time, else 0",
    "success": "target tasks: 1 if in the target band at the final time (and throughout the "
               "task's hold window, if any), else 0 (held at the end, the optimiser's "
               "final-state notion); tracking tasks: 1 if complete with RMS tracking error "
               "≤ TRACKING_TOLERANCE_M = 1 cm",
    "effort": "∫ Σ u² dt over the muscle excitations [s]",
    "mean_activation": "time average of the mean muscle activation [-]",
    "metabolic_cost_w_per_kg": "time average of the model's Alexander-type metabolic power "
                               "(Ko et al. 2018, Alexander 1997), all muscles, per body "
                               "mass [W/kg]",
    "umberger_cost_w_per_kg": "time average of Umberger et al. (2003) metabolic power, all "
                              "muscles, per body mass [W/kg]",
    "peak_fibre_strain": "largest (l_M − l_opt)/l_opt over muscles and time [-]",
    "mean_fibre_strain": "time average of the mean |l_M − l_opt|/l_opt over muscles [-]",
    "excitation_smoothness": "∫ Σ |du/dt|² dt, from consecutive samples [1/s]",
    "excitation_variation": "total variation Σ_k Σ_m |u_m(t_k+1) − u_m(t_k)| [-]",
    "metabolic_cost_per_muscle_w_per_kg": "metabolic_cost_w_per_kg divided by the number of "
                                          "muscles: the mean over muscles, one reading of "
                                          "Ko et al. 2018's 'averaged across all muscles' [W/kg]",
    "peak_tau_muscle_<joint>_nm": "largest |muscle torque| at a joint [N m]",
    "peak_tau_exo_<joint>_nm": "largest |exoskeleton torque| at a joint [N m]",
    "exo_work_<joint>_j": "net work of the exoskeleton on the arm, ∫ τ_exo ω dt [J] (> 0: "
                          "energy put in)",
    "violation_initial_state": "largest |x(0) − x0| over the task's fixed initial states, "
                               "each divided by its bound scale [-]",
    "violation_final_state": "as above for the fixed final states [-]",
    "violation_periodicity": "largest |x(T) − x(0)| over the periodic states, scaled [-]",
    "violation_hold": "largest departure from the held values inside the hold window, "
                      "scaled [-]",
    "violation_bounds": "largest excursion of a state or control beyond its bounds, scaled [-]",
    "max_constraint_violation": "the largest of the violation_* figures [-]",
}


#: Ipopt's constraint-violation tolerance (``constr_viol_tol``, left at Ipopt's default): a
#: violation below it is a satisfied constraint to the optimiser [-]
CONSTRAINT_TOLERANCE = 1e-4
_VIOLATIONS = ("violation_initial_state", "violation_final_state", "violation_periodicity",
               "violation_hold", "violation_bounds", "max_constraint_violation")

#: the reference scale of each metric that has one: a reference value below it is zero for
#: the task (an optimum's final error or constraint violation of 1e-15 measures round-off),
#: so a ratio against it has no meaning and a comparison states the difference instead
#: (:func:`reference_scales` gives the numbers of a task)
SCALES: dict[str, str] = {
    "final_angle_error_deg": "the target's tolerance [deg]",
    "final_hand_error_m": "the target's tolerance [m]",
    **dict.fromkeys(_VIOLATIONS, "Ipopt's constraint tolerance constr_viol_tol [-]"),
}


def reference_scales(task: Task) -> dict[str, float]:
    """The numbers of :data:`SCALES` for ``task``, in each metric's unit: the target's
    tolerance for the final error of a task with a target, :data:`CONSTRAINT_TOLERANCE` for
    the constraint violations."""
    out = dict.fromkeys(_VIOLATIONS, CONSTRAINT_TOLERANCE)
    if task.target is not None:
        if task.target.kind == "state":
            out["final_angle_error_deg"] = math.degrees(task.target.tolerance)
        else:
            out["final_hand_error_m"] = float(task.target.tolerance)
    return out


def bound_scale(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The nominal magnitude of variables with bounds ``lower``, ``upper``: max(|lb|, |ub|)
    where finite, clipped to [1e-2, 1e3], 1 where both are infinite (the OCP's scaling)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    mag = np.fmax(np.where(np.isfinite(lower), np.abs(lower), 0),
                  np.where(np.isfinite(upper), np.abs(upper), 0))
    mag[mag == 0] = 1.0
    return np.clip(mag, 1e-2, 1e3)


def evaluation_parameters(task: Task, t: np.ndarray, x: np.ndarray, c: np.ndarray | None = None,
                          *, periodic: bool | None = None) -> np.ndarray:
    """The model parameters (len(t), n_params) along samples ``t`` [s], ``x``: the task's
    schedule for instance ``c`` at ``t − t[0]`` and, with an exoskeleton delay, θ(t − δ) from
    the samples themselves. Before the first sample the delayed angle is the first sample's,
    or, with ``periodic`` (default: the task's own periodicity), the cycle wrapped around.
    A rollout of an environment, whose delay line starts at the initial state, passes
    ``periodic=False``."""
    t = np.asarray(t, dtype=float)
    p = task.parameter_values(t - t[0], c)
    if task.exo_delay > 0:
        wrap = bool(task.periodic) if periodic is None else periodic
        period = float(t[-1] - t[0]) if wrap else None
        p = fill_history(task.model, p, t, t, x, task.exo_delay, period=period)
    return p


def check_compatible(task: Task, traj: Trajectory) -> None:
    """Raise ParameterError unless ``traj`` has the task model's states and controls."""
    model = task.model
    if tuple(traj.state_names) != tuple(model.states) or \
            tuple(traj.control_names) != tuple(model.controls):
        raise ParameterError(
            f"the trajectory's states {list(traj.state_names)} and controls "
            f"{list(traj.control_names)} are not those of task {task.name!r}'s model "
            f"{model.name!r} ({list(model.states)}, {list(model.controls)})")
    if len(traj) < 2:
        raise ParameterError(f"a trajectory needs at least 2 samples to be scored, got "
                             f"{len(traj)}")


#: the interval functions of :func:`held_integrals`, per model (dropped with it)
_HELD_STEPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def held_integrals(task: Task, traj: Trajectory, p: np.ndarray, c: np.ndarray,
                   substeps: int) -> dict[str, float]:
    """The running cost terms' integrals (unweighted) of a trajectory whose control is held
    over each sample interval: per interval, ``substeps`` RK4 substeps of the model and the
    integrands together (:func:`brachium.models.integrators.rk4_interval`) from the recorded
    state with the recorded control, summed. ``p`` (np,) or (N, np) parameters (an interval
    takes its start's)."""
    import casadi as ca

    from brachium.models.integrators import rk4_interval

    running = [term for term in task.terms if term.integrand is not None]
    n = len(traj.t)
    if not running or n < 2:
        return {}
    key = (tuple(t.integrand for t in running), int(substeps), len(c), n - 1)
    built = _HELD_STEPS.setdefault(task.model, {})
    if key not in built:  # one function per model, terms, substeps and length, not per call
        built[key] = rk4_interval(task.model.dynamics, list(key[0]), substeps,
                                  extra=ca.SX.sym("c", len(c))).map(n - 1)
    p = np.asarray(p, dtype=float)
    p_cols = np.tile(p, (n - 1, 1)).T if p.ndim == 1 else p[:-1].T
    t = traj.t
    _, q = built[key](traj.x[:-1].T, traj.u[:-1].T, p_cols, t[:-1], np.diff(t),
                           np.tile(c, (n - 1, 1)).T)
    totals = np.asarray(q).reshape(len(running), n - 1).sum(axis=1)
    return {term.name: float(v) for term, v in zip(running, totals, strict=True)}


def objective(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """``objective`` and ``cost_<term>`` for every cost term of the task (plus the final
    time for a free-time task, as in the OCP); the running terms of a rollout with held
    controls (``metadata[HOLD_SUBSTEPS]``) by :func:`held_integrals`."""
    c = instance_of(task, traj, c)
    p = evaluation_parameters(task, traj.t, traj.x, c)
    substeps = traj.metadata.get(HOLD_SUBSTEPS)
    held = held_integrals(task, traj, p, c, int(substeps)) if substeps else {}
    out: dict[str, float] = {}
    total = 0.0
    for term in task.terms:
        value = term.evaluate(traj, p, c, integral=held.get(term.name))
        out[f"cost_{term.name}"] = value
        total += term.weight * value
    if task.free_time:
        total += traj.duration
    return {"objective": total, **out}


def _time_average(traj: Trajectory, values: np.ndarray) -> float:
    return float(np.trapezoid(values, traj.t) / traj.duration)


def muscle_figures(task: Task, traj: Trajectory) -> dict[str, float]:
    """Effort, activation, metabolic cost, fibre strain, smoothness and joint torques."""
    out: dict[str, float] = {}
    t, u = traj.t, traj.u
    muscles = list(task.model.muscle_controls)
    if muscles:
        out["effort"] = float(np.trapezoid(np.sum(u[:, muscles] ** 2, axis=1), t))
    if u.shape[1]:
        du = np.diff(u, axis=0)
        dt = np.diff(t)[:, None]
        out["excitation_smoothness"] = float(np.sum(du**2 / dt))
        out["excitation_variation"] = float(np.sum(np.abs(du)))
    activations = [n for n in traj.output_names if n.startswith("activation_")]
    if activations:
        a = np.column_stack([traj[n] for n in activations])
        out["mean_activation"] = _time_average(traj, a.mean(axis=1))
    for key, name in (("metabolic_cost_w_per_kg", "metabolic_power"),
                      ("umberger_cost_w_per_kg", "umberger_power")):
        if name in traj:
            out[key] = _time_average(traj, traj[name])
    n_muscles = sum(n.startswith("metabolic_power_") for n in traj.output_names)
    if "metabolic_cost_w_per_kg" in out and n_muscles:
        out["metabolic_cost_per_muscle_w_per_kg"] = out["metabolic_cost_w_per_kg"] / n_muscles
    strains = [n for n in traj.output_names if n.startswith("fibre_strain_")]
    if strains:
        eps = np.column_stack([traj[n] for n in strains])
        out["peak_fibre_strain"] = float(np.max(eps))
        out["mean_fibre_strain"] = _time_average(traj, np.abs(eps).mean(axis=1))
    for name in traj.output_names:
        if name.startswith(("tau_muscle_", "tau_exo_")):
            out[f"peak_{name}_nm"] = float(np.max(np.abs(traj[name])))
        if name.startswith("tau_exo_") and f"omega_{name[8:]}" in traj:
            power = traj[name] * traj[f"omega_{name[8:]}"]
            out[f"exo_work_{name[8:]}_j"] = float(np.trapezoid(power, t))
    return out


def constraint_violations(task: Task, traj: Trajectory) -> dict[str, float]:
    """How far ``traj`` is from satisfying the task's OCP constraints (each state divided by
    its bound scale; 0 where satisfied): fixed initial and final states, periodicity, the
    hold window, state and control bounds."""
    model = task.model
    scale = bound_scale(task.lower, task.upper)
    x = traj.x

    def fixed(row: np.ndarray, values: dict[str, float]) -> float:
        return max((abs(row[model.state_index(n)] - v) / scale[model.state_index(n)]
                    for n, v in values.items()), default=0.0)

    out = {"violation_initial_state": fixed(x[0], dict(task.initial_state)),
           "violation_final_state": fixed(x[-1], dict(task.final_state))}
    if task.periodic:
        idx = [model.state_index(n) for n in task.periodic]
        out["violation_periodicity"] = float(np.max(np.abs(x[-1, idx] - x[0, idx])
                                                    / scale[idx]))
    if task.hold is not None:
        hold_time, values = task.hold
        inside = traj.t >= traj.t[-1] - hold_time - 1e-12
        out["violation_hold"] = max((fixed(row, dict(values)) for row in x[inside]),
                                    default=0.0)
    excess_x = np.maximum(np.maximum(task.lower - x, x - task.upper), 0.0) / scale
    u_scale = bound_scale(model.u_lb, model.u_ub)
    excess_u = np.maximum(np.maximum(model.u_lb - traj.u, traj.u - model.u_ub), 0.0) / u_scale
    out["violation_bounds"] = float(max(np.max(excess_x, initial=0.0),
                                        np.max(excess_u, initial=0.0)))
    out["max_constraint_violation"] = max(out.values())
    return out


def ratio(candidate: float, reference: float) -> float:
    """``candidate / reference``; 1 when both are 0, NaN when only the reference is 0 or
    either is NaN."""
    if math.isnan(candidate) or math.isnan(reference):
        return math.nan
    if reference == 0:
        return 1.0 if candidate == 0 else math.nan
    return candidate / reference


def instance_of(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> np.ndarray:
    """The instance vector ``traj`` is scored on: ``c`` if given, else the one the Trajectory
    records (``metadata["instance_vector"]``: rollouts and compare's solutions), else the
    task's own."""
    if c is None:
        c = traj.metadata.get("instance_vector", task.instance)
    return np.asarray(c, dtype=float)


def tracking_errors(task: Task, traj: Trajectory, c: np.ndarray | None = None
                    ) -> dict[str, float]:
    """RMS and maximum hand distance from the task's reference [m] (empty without one)."""
    ref = task.reference_values(traj.t - traj.t[0], instance_of(task, traj, c))
    if ref is None or "hand_x" not in traj:
        return {}
    err = np.hypot(traj["hand_x"] - ref[:, 0], traj["hand_y"] - ref[:, 1])
    return {"rms_tracking_error_m": float(np.sqrt(np.mean(err**2))),
            "max_tracking_error_m": float(np.max(err))}


def final_error(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """Distance from the target at the final time: ``final_angle_error_deg`` for a joint
    target, ``final_hand_error_m`` for a hand target (empty without a target)."""
    distance = target_distance(task, traj, c)
    if distance is None:
        return {}
    if task.target.kind == "state":
        return {"final_angle_error_deg": math.degrees(float(distance[-1]))}
    return {"final_hand_error_m": float(distance[-1])}


def task_metrics(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """The task-specific figures: tracking errors and final error (what the OCP's summary
    reports beside its objective)."""
    return {**tracking_errors(task, traj, c), **final_error(task, traj, c)}


def target_distance(task: Task, traj: Trajectory, c: np.ndarray | None = None
                    ) -> np.ndarray | None:
    """Distance from the target at every sample (rad or m, the target's unit), or None
    without a target."""
    target = task.target
    if target is None:
        return None
    goal = target.values(instance_of(task, traj, c))
    values = np.column_stack([traj[name] for name in target.names])
    return np.linalg.norm(values - goal, axis=1)


def in_target_band(task: Task, traj: Trajectory, c: np.ndarray | None = None
                   ) -> np.ndarray | None:
    """Per sample: within the target's tolerance and with the speeds of
    ``target.speed_names`` (their Euclidean norm) at most ``target.speed_tolerance``; None
    without a target."""
    distance = target_distance(task, traj, c)
    if distance is None:
        return None
    target = task.target
    if target.speed_names:
        speed = np.linalg.norm(np.column_stack([traj[n] for n in target.speed_names]), axis=1)
    else:
        speed = np.zeros_like(distance)
    return (distance <= target.tolerance) & (speed <= target.speed_tolerance)


def longest_dwell(t: np.ndarray, inside: np.ndarray) -> float:
    """The longest time [s] ``inside`` holds without a break on samples ``t``: a run of
    samples k..m lasts ``t[m] − t[k] + h`` (each sample stands for one sampling interval
    ``h``, the median spacing), so 10 samples 10 ms apart last 0.1 s as 10 environment steps
    do."""
    if not inside.any():
        return 0.0
    h = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    edges = np.diff(np.concatenate([[0], np.asarray(inside, dtype=np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return float(np.max(t[ends] - t[starts])) + h


def target_figures(task: Task, traj: Trajectory, c: np.ndarray | None = None
                   ) -> dict[str, float]:
    """``time_to_target_s`` (first time within the tolerance, NaN if never), ``reached`` and
    ``success`` (see the module docstring); for a tracking task ``success`` only. Empty for a
    task with neither a target nor a reference."""
    inside = in_target_band(task, traj, c)
    if inside is None:
        errors = tracking_errors(task, traj, c)
        if not errors:
            return {}
        held = traj.complete and errors["rms_tracking_error_m"] <= TRACKING_TOLERANCE_M
        return {"success": float(held)}
    distance = target_distance(task, traj, c)
    near = np.flatnonzero(distance <= task.target.tolerance)
    first = float(traj.t[near[0]] - traj.t[0]) if near.size else math.nan
    held = bool(inside[-1])
    if task.hold is not None:
        window = traj.t >= traj.t[-1] - task.hold[0] - 1e-12
        held = held and bool(np.all(inside[window]))
    reached = longest_dwell(traj.t, inside) >= DWELL_S - 1e-9
    return {"time_to_target_s": first, "reached": float(reached), "success": float(held)}


def instance_task(task: Task, traj: Trajectory) -> Task:
    """``task`` for the instance ``traj`` records: a rollout of an environment carries its
    instance options (``metadata["instance"]``) and vector; where the vector differs from
    ``task``'s own, the task is rebuilt for those options (its fixed initial and final states
    are the instance's), else ``task`` itself is returned."""
    options = traj.metadata.get("instance")
    vector = traj.metadata.get("instance_vector")
    if not options or vector is None or task.spec is None:
        return task
    if np.shape(vector) == np.shape(task.instance) and np.allclose(vector, task.instance,
                                                                    rtol=0, atol=1e-12):
        return task
    spec = task.spec.replace(**dict(options))
    try:
        hash(spec)
    except TypeError:  # an option that is not hashable: no cache
        return replace_instance(task, **dict(options))
    key = (spec, id(task.model))
    cached = _INSTANCE_TASKS.get(key)
    if cached is None or cached[0] is not task.model:
        cached = _INSTANCE_TASKS[key] = (task.model, replace_instance(task, **dict(options)))
        while len(_INSTANCE_TASKS) > _INSTANCE_TASKS_KEPT:
            _INSTANCE_TASKS.pop(next(iter(_INSTANCE_TASKS)))
    return cached[1]


#: the tasks :func:`instance_task` rebuilt, by their spec and model (a Task is immutable and
#: its build deterministic, so a rollout scored again on the same instance reuses it)
_INSTANCE_TASKS: dict[tuple[Any, int], tuple[Any, Task]] = {}
_INSTANCE_TASKS_KEPT = 256


def trajectory_metrics(task: Task, traj: Trajectory, c: np.ndarray | None = None
                       ) -> dict[str, float]:
    """Every metric of ``traj`` as a solution of ``task`` for instance ``c`` (default: the
    instance the Trajectory records, the task rebuilt for it by :func:`instance_task`, else
    the task's own): the objective and its terms, the task's figures (tracking, final error,
    time to target, reached, success), the muscle figures and the constraint violations (see
    :data:`DEFINITIONS`). The one scoring path."""
    check_compatible(task, traj)
    if c is None:
        task = instance_task(task, traj)
    c = instance_of(task, traj, c)
    out = {**objective(task, traj, c), **task_metrics(task, traj, c),
           **target_figures(task, traj, c), **muscle_figures(task, traj),
           **constraint_violations(task, traj)}
    return {k: float(v) for k, v in out.items()}


__all__ = ["CONSTRAINT_TOLERANCE", "DEFINITIONS", "DWELL_S", "HOLD_SUBSTEPS", "SCALES",
           "TRACKING_TOLERANCE_M", "bound_scale", "check_compatible", "constraint_violations",
           "evaluation_parameters", "final_error", "held_integrals", "in_target_band",
           "instance_of", "instance_task", "longest_dwell", "muscle_figures", "objective",
           "ratio", "reference_scales", "target_distance", "target_figures", "task_metrics",
           "tracking_errors", "trajectory_metrics"]
