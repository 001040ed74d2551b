"""Metrics of a Trajectory on a task: one scoring path for OCP solutions, RL rollouts and
simulations alike.

:func:`trajectory_metrics` returns a flat dict of floats (SI units; the unit is in the key or
in :data:`DEFINITIONS`). Every figure is computed from the Trajectory's samples with the
trapezoidal rule, the same for every source, so two Trajectories of one task instance are
compared on equal terms whatever produced them. The task's objective is re-evaluated here with
:meth:`brachium.tasks.costs.CostTerm.evaluate`; it differs from the optimiser's reported
objective (its own quadrature, e.g. Simpson) by the quadrature error only.
"""

from __future__ import annotations

import math

import numpy as np

from brachium.errors import ParameterError
from brachium.models.delay import fill_history
from brachium.tasks import Task
from brachium.tasks.metrics import task_metrics, time_to_target
from brachium.trajectory import Trajectory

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
    "reached": "1 if within the target's tolerance at some time, else 0",
    "success": "1 if within the target's tolerance at the final time and slower than its "
               "speed tolerance, else 0 (held at the end)",
    "effort": "∫ Σ u² dt over the excitations (controls) [s]",
    "mean_activation": "time average of the mean muscle activation [-]",
    "metabolic_cost_w_per_kg": "time average of the model's Alexander-type metabolic power "
                               "(seed 1, Alexander 1997), all muscles, per body mass [W/kg]",
    "umberger_cost_w_per_kg": "time average of Umberger et al. (2003) metabolic power, all "
                              "muscles, per body mass [W/kg]",
    "peak_fibre_strain": "largest (l_M − l_opt)/l_opt over muscles and time [-]",
    "mean_fibre_strain": "time average of the mean |l_M − l_opt|/l_opt over muscles [-]",
    "excitation_smoothness": "∫ Σ |du/dt|² dt, from consecutive samples [1/s]",
    "excitation_variation": "total variation Σ_k Σ_m |u_m(t_k+1) − u_m(t_k)| [-]",
    "metabolic_cost_per_muscle_w_per_kg": "metabolic_cost_w_per_kg divided by the number of "
                                          "muscles: the mean over muscles, one reading of "
                                          "seed 1's 'averaged across all muscles' [W/kg]",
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


def bound_scale(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The nominal magnitude of variables with bounds ``lower``, ``upper``: max(|lb|, |ub|)
    where finite, clipped to [1e-2, 1e3], 1 where both are infinite (the OCP's scaling)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    mag = np.fmax(np.where(np.isfinite(lower), np.abs(lower), 0),
                  np.where(np.isfinite(upper), np.abs(upper), 0))
    mag[mag == 0] = 1.0
    return np.clip(mag, 1e-2, 1e3)


def evaluation_parameters(task: Task, traj: Trajectory, c: np.ndarray | None = None
                          ) -> np.ndarray:
    """The model parameters (len(traj), np) along ``traj``: the task's schedule for instance
    ``c`` and, with an exoskeleton delay, θ(t − δ) from the trajectory itself (wrapped around
    the cycle for a periodic task, the first sample before t = 0 otherwise)."""
    p = task.parameter_values(traj.t - traj.t[0], c)
    if task.exo_delay > 0:
        period = traj.duration if task.periodic else None
        p = fill_history(task.model, p, traj.t, traj.t, traj.x, task.exo_delay, period=period)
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


def objective(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """``objective`` and ``cost_<term>`` for every cost term of the task (plus the final
    time for a free-time task, as in the OCP)."""
    c = task.instance if c is None else np.asarray(c, dtype=float)
    p = evaluation_parameters(task, traj, c)
    out: dict[str, float] = {}
    total = 0.0
    for term in task.terms:
        value = term.evaluate(traj, p, c)
        out[f"cost_{term.name}"] = value
        total += term.weight * value
    if task.free_time:
        total += traj.duration
    return {"objective": total, **out}


def _time_average(traj: Trajectory, values: np.ndarray) -> float:
    return float(np.trapezoid(values, traj.t) / traj.duration)


def muscle_figures(traj: Trajectory) -> dict[str, float]:
    """Effort, activation, metabolic cost, fibre strain, smoothness and joint torques."""
    out: dict[str, float] = {}
    t, u = traj.t, traj.u
    if u.shape[1]:
        out["effort"] = float(np.trapezoid(np.sum(u**2, axis=1), t))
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


def trajectory_metrics(task: Task, traj: Trajectory, c: np.ndarray | None = None
                       ) -> dict[str, float]:
    """Every metric of ``traj`` as a solution of ``task`` for instance ``c`` (default: the
    task's own): the objective and its terms, the task's figures (tracking, final error, time
    to target), the muscle figures and the constraint violations (see :data:`DEFINITIONS`)."""
    check_compatible(task, traj)
    out = {**objective(task, traj, c), **task_metrics(task, traj, c),
           **time_to_target(task, traj, c), **muscle_figures(traj),
           **constraint_violations(task, traj)}
    return {k: float(v) for k, v in out.items()}


def ratio(candidate: float, reference: float) -> float:
    """``candidate / reference``; 1 when both are 0, NaN when only the reference is 0 or
    either is NaN."""
    if math.isnan(candidate) or math.isnan(reference):
        return math.nan
    if reference == 0:
        return 1.0 if candidate == 0 else math.nan
    return candidate / reference


__all__ = ["DEFINITIONS", "bound_scale", "check_compatible", "constraint_violations",
           "evaluation_parameters", "muscle_figures", "objective", "ratio",
           "trajectory_metrics"]
