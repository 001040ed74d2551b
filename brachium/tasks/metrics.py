"""Figures of merit of a Trajectory on a task: one scoring path for OCP solutions, RL rollouts
and simulations alike.

Every function takes the task and a Trajectory (and, where it matters, the task instance ``c``;
default: the task's own) and returns plain floats in SI units (angles in degrees where the key
says ``_deg``).
"""

from __future__ import annotations

import math

import numpy as np

from brachium.tasks.task import Task
from brachium.trajectory import Trajectory


def tracking_errors(task: Task, traj: Trajectory, c: np.ndarray | None = None
                    ) -> dict[str, float]:
    """RMS and maximum hand distance from the task's reference [m] (empty without one)."""
    ref = task.reference_values(traj.t, c)
    if ref is None or "hand_x" not in traj:
        return {}
    err = np.hypot(traj["hand_x"] - ref[:, 0], traj["hand_y"] - ref[:, 1])
    return {"rms_tracking_error_m": float(np.sqrt(np.mean(err**2))),
            "max_tracking_error_m": float(np.max(err))}


def final_error(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """Distance from the target at the final time: ``final_angle_error_deg`` for a joint
    target, ``final_hand_error_m`` for a hand target (empty without a target)."""
    target = task.target
    if target is None:
        return {}
    goal = target.values(task.instance if c is None else c)
    reached = np.array([traj[name][-1] for name in target.names])
    error = float(np.linalg.norm(reached - goal))
    if target.kind == "state":
        return {"final_angle_error_deg": math.degrees(error)}
    return {"final_hand_error_m": error}


def task_metrics(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """The task-specific figures: tracking errors and final error."""
    return {**tracking_errors(task, traj, c), **final_error(task, traj, c)}


def target_distance(task: Task, traj: Trajectory, c: np.ndarray | None = None
                    ) -> np.ndarray | None:
    """Distance from the target at every sample (rad or m, the target's unit), or None
    without a target."""
    target = task.target
    if target is None:
        return None
    goal = target.values(task.instance if c is None else c)
    values = np.column_stack([traj[name] for name in target.names])
    return np.linalg.norm(values - goal, axis=1)


def time_to_target(task: Task, traj: Trajectory, c: np.ndarray | None = None
                   ) -> dict[str, float]:
    """``time_to_target_s``: the first time [s] the trajectory is within the target's
    tolerance (NaN if never); ``reached``: 1.0 if it is within the tolerance at some sample;
    ``success``: 1.0 if it is within the tolerance at the final time with every speed in
    ``target.speed_names`` below ``target.speed_tolerance``, else 0.0. Empty without a
    target."""
    distance = target_distance(task, traj, c)
    if distance is None:
        return {}
    target = task.target
    inside = np.flatnonzero(distance <= target.tolerance)
    first = float(traj.t[inside[0]] - traj.t[0]) if inside.size else math.nan
    slow = all(abs(float(traj[name][-1])) <= target.speed_tolerance
               for name in target.speed_names)
    reached = bool(distance[-1] <= target.tolerance and slow)
    return {"time_to_target_s": first, "reached": 1.0 if inside.size else 0.0,
            "success": 1.0 if reached else 0.0}
